//! The fuzz targets' bodies (docs/SECURITY.md): each takes arbitrary bytes to where a peer or a
//! file hands them to tgpo, and must return (an error is fine) without panicking, hanging or
//! allocating without bound. `fuzz/` runs them under libFuzzer (`cargo fuzz run NAME`); the
//! test `fuzz_corpus` replays every input kept in `fuzz/corpus/NAME/` on stable Rust.

use std::path::Path;
use std::sync::{Arc, OnceLock};

use prost::Message;
use tgpo_proto::convert::check_layout;
use tgpo_proto::pb;
use tgpo_proto::shm::{ShmAck, ShmHeader, ShmTransition};
use tgpo_proto::sync::lock;
use tgpo_replay::{Replay, ReplayConfig};

/// A target's body.
pub type Target = fn(&[u8]);

/// Every target, by name (the folder names under `fuzz/corpus/`).
pub const TARGETS: [(&str, Target); 6] = [
    ("wire", wire),
    ("shm_record", shm_record),
    ("policy_blob", policy_blob),
    ("replay_checkpoint", replay_checkpoint),
    ("agent_checkpoint", agent_checkpoint),
    ("config", config),
];

/// A gRPC request body as the servers decode it: the first byte picks the message (each one a
/// service accepts from peers), the rest is its protobuf encoding; then the checks and
/// conversions the handlers apply.
pub fn wire(data: &[u8]) {
    let Some((&kind, body)) = data.split_first() else { return };
    match kind % 5 {
        0 => {
            if let Ok(req) = pb::InsertRequest::decode(body) {
                if let Some(l) = &req.layout {
                    let _ = check_layout(l);
                }
                for t in &req.transitions {
                    if let Ok(row) = ShmTransition::from_pb(t, 1e6) {
                        assert_eq!(ShmTransition::from_pb(&row.to_pb(), 1e6).ok(), Some(row), "round trip");
                    }
                }
            }
        }
        1 => {
            if let Ok(r) = pb::ReportRequest::decode(body) {
                let _ = (r.hostname.len(), r.episodes.len());
            }
        }
        2 => {
            if let Ok(v) = pb::ValidationReport::decode(body) {
                let _ = tgpo_proto::policy::PolicySet::from_blob(&v.policy_blob);
            }
        }
        3 => {
            if let Ok(h) = pb::HelloRequest::decode(body) {
                if let Some(l) = &h.layout {
                    let _ = check_layout(l);
                }
            }
        }
        _ => {
            let _ = pb::SampleRequest::decode(body);
            let _ = pb::WatchPolicyRequest::decode(body);
        }
    }
}

/// One shared-memory sample as the replay's ingest reads it: a header, then rows, into a
/// small replay's tables (checked as every insert is), and the acknowledgement built.
pub fn shm_record(data: &[u8]) {
    static REPLAY: OnceLock<Arc<Replay>> = OnceLock::new();
    let replay = REPLAY.get_or_init(|| {
        let cfg = ReplayConfig { capacity: 1024, min_size_to_sample: 0, ..Default::default() };
        Arc::new(Replay::new(cfg).expect("a small replay"))
    });
    const HEADER: usize = std::mem::size_of::<ShmHeader>();
    if data.len() < HEADER {
        return;
    }
    let layout_version = u32::from_le_bytes(data[0..4].try_into().expect("4 bytes"));
    let seq = u64::from_le_bytes(data[8..16].try_into().expect("8 bytes"));
    let rows: Vec<ShmTransition> = data[HEADER..]
        .chunks_exact(std::mem::size_of::<ShmTransition>())
        .map(bytemuck::pod_read_unaligned)
        .collect();
    if layout_version != tgpo_proto::LAYOUT_VERSION {
        return;
    }
    let out =
        replay.insert(&rows, tgpo_replay::replay::Transport::Shm, None).expect("an insert that never waits");
    let first = out.refused.first().map(|(i, e)| (*i as u32, e.field.as_str()));
    let ack = ShmAck::new(seq, out.accepted as u32, out.refused.len() as u32, first);
    let _ = ack.first_field();
    assert_eq!(out.accepted + out.refused.len(), rows.len());
}

/// A weights blob, as actors read one from the learner or the shared-memory channel.
pub fn policy_blob(data: &[u8]) {
    if let Ok(p) = tgpo_proto::policy::PolicySet::from_blob(data) {
        let obs = [0.1f32; tgpo_proto::OBS_DIM];
        for phase in [tgpo_proto::spaces::Phase::TakeOff, tgpo_proto::spaces::Phase::FlightLanding] {
            let a = p.get(phase).mean_action(&obs);
            assert!(a.iter().all(|v| v.is_finite()), "a checked policy acts finitely");
        }
    }
}

/// A replay checkpoint file.
pub fn replay_checkpoint(data: &[u8]) {
    let _ = tgpo_replay::checkpoint::load_bytes(data, Path::new("<fuzz>"));
}

/// An agent checkpoint file, into the default agent.
pub fn agent_checkpoint(data: &[u8]) {
    use std::sync::Mutex;
    static AGENT: OnceLock<Mutex<tgpo_learner::algo::agent::Agent>> = OnceLock::new();
    let agent = AGENT.get_or_init(|| {
        let cfg = tgpo_proto::config::Config::default();
        Mutex::new(tgpo_learner::algo::agent::Agent::new(&cfg, 0).expect("the default agent"))
    });
    let mut a = lock(agent);
    let _ = tgpo_learner::algo::checkpoint::load_bytes(&mut a, data, Path::new("<fuzz>"));
}

/// A config file.
pub fn config(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(c) = tgpo_proto::config::Config::from_toml(text, Path::new("<fuzz>")) {
            // What parses and validates also serializes and reads back the same.
            let again = toml::to_string(&c).expect("a valid config serializes");
            let back = tgpo_proto::config::Config::from_toml(&again, Path::new("<again>"))
                .expect("a serialized valid config reads back");
            assert_eq!(back, c);
        }
    }
}
