//! Tables, rate limiter and checkpoints, without transports.

use std::sync::Arc;
use std::time::Duration;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tgpo_proto::pb::Phase;
use tgpo_proto::shm::ShmTransition;
use tgpo_replay::checkpoint;
use tgpo_replay::rate_limiter::RateLimiter;
use tgpo_replay::{Replay, ReplayConfig, ReplayError, Table, Transport};

fn row(phase: Phase, k: u64) -> ShmTransition {
    let mut r =
        ShmTransition { phase: phase as u32, episode_id: k, reward: k as f32 * 0.5, ..Default::default() };
    r.obs[0] = k as f32;
    r
}

fn rows(phase: Phase, range: std::ops::Range<u64>) -> Vec<ShmTransition> {
    range.map(|k| row(phase, k)).collect()
}

#[test]
fn fifo_eviction_keeps_the_newest_rows_in_order() {
    let t = Table::new("t", 100, RateLimiter::min_size(1));
    for chunk in rows(Phase::TakeOff, 0..250).chunks(7) {
        t.insert(chunk, None).unwrap();
    }
    let (snap, c) = t.snapshot();
    assert_eq!(snap.len(), 100);
    assert_eq!((c.inserted, c.evicted), (250, 150));
    let ids: Vec<u64> = snap.iter().map(|r| r.episode_id).collect();
    assert_eq!(ids, (150..250).collect::<Vec<_>>(), "oldest first, nothing but the newest 100");
    // Memory stays bounded by the capacity, not by what went through.
    assert!(t.bytes() <= 100 * std::mem::size_of::<tgpo_proto::shm::ShmTransition>(), "{} bytes", t.bytes());
}

#[test]
fn sampling_is_uniform_over_the_table() {
    let t = Table::new("t", 50, RateLimiter::min_size(1));
    t.insert(&rows(Phase::TakeOff, 0..80), None).unwrap(); // holds 30..80
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut hits = [0u32; 80];
    let mut out = Vec::new();
    for _ in 0..200 {
        t.sample(500, None, &mut rng, &mut out).unwrap();
        for r in &out {
            hits[r.episode_id as usize] += 1;
        }
    }
    assert!(hits[..30].iter().all(|h| *h == 0), "evicted rows are never sampled");
    // 100,000 draws over 50 rows: 2,000 each, σ ≈ 44; allow 5σ.
    let (lo, hi) = (hits[30..].iter().min().unwrap(), hits[30..].iter().max().unwrap());
    assert!(*lo > 1780 && *hi < 2220, "min {lo} max {hi}");
}

/// A fast side against a slow one: at every moment `inserted · spi − sampled` stays inside the
/// band, neither side deadlocks, and `close` wakes the side left waiting.
fn hold_ratio(fast_sampler: bool) {
    let (spi, min_size, eb, batch) = (4.0, 64u64, 256.0, 32usize);
    let l = RateLimiter::sample_to_insert_ratio(spi, min_size, eb).unwrap();
    let t = Arc::new(Table::new("t", 10_000, l));
    let total = 3_000u64;
    // The slow side does extra work per call (a busy loop), the fast side none.
    let spin = |n: u32| {
        let mut x = 0u64;
        for i in 0..n * 1000 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i as u64));
        }
    };
    let inserter = {
        let t = t.clone();
        std::thread::spawn(move || {
            for k in 0..total / 8 {
                t.insert(&rows(Phase::TakeOff, k * 8..k * 8 + 8), None).unwrap();
                if fast_sampler {
                    spin(50);
                }
            }
        })
    };
    let sampler = {
        let t = t.clone();
        std::thread::spawn(move || {
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            let mut out = Vec::new();
            let mut samples = 0u64;
            loop {
                match t.sample(batch, None, &mut rng, &mut out) {
                    Ok(()) => samples += 1,
                    Err(ReplayError::Closed { .. }) => return samples,
                    Err(e) => panic!("{e}"),
                }
                if !fast_sampler {
                    spin(50);
                }
            }
        })
    };
    // Observe the band while both run.
    let mut seen = 0;
    while !inserter.is_finished() {
        let c = t.counts();
        assert!(c.diff <= l.max_diff(), "diff {} above {}", c.diff, l.max_diff());
        if c.sampled > 0 {
            assert!(c.diff >= l.min_diff(), "diff {} below {}", c.diff, l.min_diff());
        }
        seen += 1;
    }
    inserter.join().unwrap();
    // The sampler is now waiting, or soon will be, for inserts that will not come: close wakes it.
    t.close();
    let batches = sampler.join().unwrap();
    let c = t.counts();
    assert_eq!(c.inserted, total);
    assert_eq!(c.sampled, batches * batch as u64);
    let offset = spi * min_size as f64;
    let err = (c.inserted as f64 * spi - c.sampled as f64) - offset;
    assert!(err.abs() <= eb, "final ratio off by {err} sampled rows (tolerance {eb})");
    let blocked = if fast_sampler { c.samples_blocked } else { c.inserts_blocked };
    assert!(blocked > 0, "the fast side must have waited");
    assert!(seen > 10);
}

#[test]
fn rate_limiter_holds_a_fast_sampler_to_a_slow_inserter() {
    hold_ratio(true);
}

#[test]
fn rate_limiter_holds_a_fast_inserter_to_a_slow_sampler() {
    hold_ratio(false);
}

#[test]
fn waits_time_out_and_oversized_samples_are_refused() {
    let l = RateLimiter::sample_to_insert_ratio(1.0, 10, 20.0).unwrap();
    let t = Table::new("t", 100, l);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut out = Vec::new();
    let e = t.sample(5, Some(Duration::from_millis(20)), &mut rng, &mut out).unwrap_err();
    assert!(matches!(e, ReplayError::SampleTimeout { .. }), "{e}");
    assert!(matches!(t.sample(21, None, &mut rng, &mut out), Err(ReplayError::BatchTooLarge { .. })));
    // Band [-10, 30]: without samples inserts stop at 30 rows; admitted in chunks of
    // ⌊error_buffer / spi⌋ = 20, the second chunk (rows 20..40) would pass 30 and waits.
    let e = t.insert(&rows(Phase::TakeOff, 0..40), Some(Duration::from_millis(20))).unwrap_err();
    assert!(matches!(e, ReplayError::InsertTimeout { stored: 20, .. }), "{e}");
    assert_eq!(t.len(), 20);
    t.insert(&rows(Phase::TakeOff, 20..30), Some(Duration::from_millis(20))).unwrap();
    assert!(t.insert(&rows(Phase::TakeOff, 30..31), Some(Duration::from_millis(20))).is_err());
}

#[test]
fn replay_refuses_bad_rows_and_stores_the_rest_by_phase() {
    let replay = Replay::new(ReplayConfig { min_size_to_sample: 1, ..Default::default() }).unwrap();
    let mut batch = rows(Phase::TakeOff, 0..6);
    batch.extend(rows(Phase::FlightLanding, 6..10));
    batch[2].obs[4] = f32::NAN;
    batch[7].phase = 0;
    batch[8].truncated = 5;
    let out = replay.insert(&batch, Transport::Local, None).unwrap();
    assert_eq!(out.accepted, 7);
    let refused: Vec<(usize, String)> = out.refused.iter().map(|(i, e)| (*i, e.field.clone())).collect();
    assert_eq!(refused, [(2, "obs[4]".to_string()), (7, "phase".into()), (8, "truncated".into())]);
    let [a, b] = replay.counts();
    assert_eq!((a.size, b.size), (5, 2));
    let s = replay.status();
    let r = s.refused.unwrap();
    assert_eq!((r.not_finite, r.unknown_phase, r.bad_flag), (1, 1, 1));
}

fn filled_replay(capacity: usize) -> Replay {
    let replay = Replay::new(ReplayConfig { capacity, min_size_to_sample: 1, ..Default::default() }).unwrap();
    let mut batch = rows(Phase::TakeOff, 0..150);
    batch.extend(rows(Phase::FlightLanding, 1000..1060));
    replay.insert(&batch, Transport::Local, None).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    replay.table(Phase::TakeOff).unwrap().sample(40, None, &mut rng, &mut Vec::new()).unwrap();
    replay
}

#[test]
fn checkpoint_restores_the_same_contents_and_counters() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("replay.ckpt");
    let a = filled_replay(100);
    let info = checkpoint::save(&a, &path).unwrap();
    assert!(!path.with_file_name("replay.ckpt.tmp").exists(), "the temporary file is renamed");
    let file = std::fs::read(&path).unwrap();
    assert_eq!(
        (info.bytes, info.file_crc32),
        (file.len() as u64, crc32fast::hash(&file)),
        "what a manifest lists"
    );
    let b = Replay::new(a.config().clone()).unwrap();
    let digest = checkpoint::restore(&b, &path).unwrap();
    assert_eq!(digest, info.digest);
    for (ta, tb) in a.tables().iter().zip(b.tables()) {
        let ((ra, ca), (rb, cb)) = (ta.snapshot(), tb.snapshot());
        assert_eq!(ra, rb, "rows of {}", ta.name());
        assert_eq!(ca, cb, "counters of {}", ta.name());
    }
    // Saving the restored tables gives the same file.
    assert_eq!(checkpoint::save(&b, &dir.path().join("again.ckpt")).unwrap().digest, info.digest);
    // Going on after restore: FIFO continues from the oldest restored row.
    b.insert(&rows(Phase::TakeOff, 500..510), Transport::Local, None).unwrap();
    let (r, c) = b.table(Phase::TakeOff).unwrap().snapshot();
    assert_eq!(r.first().unwrap().episode_id, 60);
    assert_eq!(r.last().unwrap().episode_id, 509);
    assert_eq!((c.inserted, c.evicted), (160, 60));
}

#[test]
fn a_bad_checkpoint_is_an_error_and_restores_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("replay.ckpt");
    checkpoint::save(&filled_replay(100), &path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let fresh = || Replay::new(ReplayConfig::default()).unwrap();
    let check = |bytes: &[u8], expect: &str| {
        std::fs::write(&path, bytes).unwrap();
        let r = fresh();
        let e = checkpoint::restore(&r, &path).unwrap_err().to_string();
        assert!(e.contains(expect) && e.contains("replay.ckpt"), "{e}");
        assert_eq!(r.counts().map(|c| c.size), [0, 0], "nothing restored");
    };
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x40;
    check(&flipped, "checksum mismatch");
    check(&good[..good.len() - 1000], "checksum mismatch");
    check(b"hello", "bad magic");
    // A file of another layout, with a valid checksum.
    let mut other = good[..good.len() - 4].to_vec();
    other[16..20].copy_from_slice(&18u32.to_le_bytes()); // obs_dim
    let crc = crc32fast::hash(&other);
    other.extend_from_slice(&crc.to_le_bytes());
    check(&other, &format!("obs_dim is 18, this build has {}", tgpo_proto::OBS_DIM));
    let missing = dir.path().join("nope.ckpt");
    assert!(checkpoint::restore(&fresh(), &missing).unwrap_err().to_string().contains("nope.ckpt"));
}

#[test]
fn shipped_configs_have_valid_replay_tables() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/configs");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let cfg = tgpo_proto::config::Config::load(&path).unwrap_or_else(|e| panic!("{e}")).replay;
            tgpo_replay::rate_limiter::RateLimiter::from_config(&cfg).unwrap();
            n += 1;
        }
    }
    assert!(n >= 2, "default.toml and paper.toml at least");
    let d = tgpo_proto::config::Config::load(&dir.join("default.toml")).unwrap().replay;
    // The library's default has no ratio (embedders choose); the service's default paces the
    // learner at a quarter update (a batch of 128) per row inserted into each table.
    let paced = ReplayConfig {
        samples_per_insert: 32.0,
        error_buffer: 64_000.0,
        min_size_to_sample: 2_000,
        ..ReplayConfig::default()
    };
    assert_eq!(d, paced, "default.toml writes out the defaults");
}

#[test]
fn snapshots_samples_and_inserts_run_together() {
    // Snapshots (checkpoints) and timed-out samples take both of a table's locks; with inserts
    // and samples going on they must neither deadlock nor see rows and counters disagree.
    let t = Arc::new(Table::new("t", 5_000, RateLimiter::sample_to_insert_ratio(1.0, 100, 2_000.0).unwrap()));
    let writers: Vec<_> = (0..2)
        .map(|w| {
            let t = t.clone();
            std::thread::spawn(move || {
                for k in 0..400u64 {
                    let base = w * 1_000_000 + k * 10;
                    let _ = t.insert(&rows(Phase::TakeOff, base..base + 10), Some(Duration::from_millis(1)));
                }
            })
        })
        .collect();
    let sampler = {
        let t = t.clone();
        std::thread::spawn(move || {
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            let mut out = Vec::new();
            for _ in 0..2_000 {
                let _ = t.sample(16, Some(Duration::from_micros(100)), &mut rng, &mut out);
            }
        })
    };
    for _ in 0..300 {
        let (r, c) = t.snapshot();
        assert_eq!(r.len(), c.size);
        assert_eq!(c.inserted, r.len() as u64 + c.evicted, "rows and counters agree");
    }
    for w in writers {
        w.join().unwrap();
    }
    sampler.join().unwrap();
}
