//! Writes the seed inputs of the fuzz targets into `fuzz/corpus/TARGET/seed-*` (valid inputs
//! for the fuzzer to mutate): `cargo run --release -p tgpo-tests --example fuzz_seeds`.

use std::path::Path;

use prost::Message;
use tgpo_proto::pb;
use tgpo_proto::shm::{ShmHeader, ShmTransition};

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
    let write = |target: &str, name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        let dir = root.join(target);
        std::fs::create_dir_all(&dir)?;
        std::fs::write(dir.join(format!("seed-{name}")), bytes)?;
        Ok(())
    };
    let mut rows = tgpo_replay::bench::synthetic_rows(3, 7);
    rows[2].obs[4] = f32::NAN;
    let req = pb::InsertRequest {
        layout: Some(tgpo_proto::layout()),
        seq: 1,
        transitions: rows.iter().map(ShmTransition::to_pb).collect(),
    };
    write("wire", "insert", &[[0u8].as_slice(), &req.encode_to_vec()].concat())?;
    let report = pb::ReportRequest {
        actor_id: 3,
        hostname: "host".into(),
        episodes: vec![pb::EpisodeReport::default(); 2],
        ..Default::default()
    };
    write("wire", "report", &[[1u8].as_slice(), &report.encode_to_vec()].concat())?;
    let hello =
        pb::HelloRequest { layout: Some(tgpo_proto::layout()), hostname: "h".into(), ..Default::default() };
    write("wire", "hello", &[[3u8].as_slice(), &hello.encode_to_vec()].concat())?;

    let header = ShmHeader::new(7, 1);
    let mut shm = Vec::new();
    shm.extend(header.layout_version.to_le_bytes());
    shm.extend(header.actor_id.to_le_bytes());
    shm.extend(header.seq.to_le_bytes());
    for r in &rows {
        shm.extend(bytemuck::bytes_of(r));
    }
    write("shm_record", "three-rows", &shm)?;

    let cfg = tgpo_proto::config::Config::default();
    let mut small = cfg.clone();
    small.sac.hidden = vec![4];
    small.icm.hidden = vec![4];
    let agent = tgpo_learner::algo::agent::Agent::new(&small, 0)?;
    write(
        "policy_blob",
        "hidden-4",
        &tgpo_learner::algo::checkpoint::policy_blob(&agent, 5, 2, "00000000000000aa")?,
    )?;

    let replay = tgpo_replay::Replay::new(tgpo_replay::ReplayConfig { capacity: 8, ..Default::default() })?;
    replay.insert(&rows[..2], tgpo_replay::Transport::Grpc, None)?;
    let tmp = std::env::temp_dir().join(format!("tgpo-seed-{}.ckpt", std::process::id()));
    tgpo_replay::checkpoint::save(&replay, &tmp)?;
    write("replay_checkpoint", "two-rows", &std::fs::read(&tmp)?)?;
    std::fs::remove_file(&tmp)?;

    // An agent of other shapes: a well-formed file the default agent must refuse.
    let mut other = tgpo_learner::algo::agent::Agent::new(&small, 0)?;
    write("agent_checkpoint", "hidden-4", &tgpo_learner::algo::checkpoint::agent_bytes(&mut other)?)?;

    for name in ["default", "paper"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../assets/configs/{name}.toml"));
        write("config", name, &std::fs::read(p)?)?;
    }
    println!("seeds written to {}", root.display());
    Ok(())
}
