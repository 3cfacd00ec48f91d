//! `replay bench`: ingest rates over both transports with 1 and 8 publishers, sampling speed
//! from a full table, and peak memory, as one JSON line of medians.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use serde_json::json;
use tgpo_proto::pb::Phase;
use tgpo_proto::shm::ShmTransition;

use crate::replay::{Replay, Transport};
use crate::shm::ShmIngest;
use tgpo_proto::config::ReplayConfig;
use tgpo_proto::writer::GrpcWriter;
use tgpo_proto::writer::ShmWriter;

#[derive(Debug, Clone, Copy)]
pub struct BenchOptions {
    /// Repetitions; figures are medians.
    pub runs: usize,
    /// Seconds each ingest measurement sends for.
    pub seconds: f64,
    /// Rows per batch (one shared-memory sample or one gRPC request).
    pub batch: usize,
}

/// Valid rows of both phases, as an actor would send them.
pub fn synthetic_rows(n: usize, actor_id: u32) -> Vec<ShmTransition> {
    (0..n)
        .map(|i| {
            let mut r = ShmTransition {
                phase: if i % 3 == 0 { Phase::FlightLanding } else { Phase::TakeOff } as u32,
                reward: -0.1 * (i % 7) as f32,
                terminal: (i % 50 == 49) as u8,
                actor_id,
                step: i as u32,
                episode_id: (i / 50) as u64,
                ..Default::default()
            };
            for (k, v) in r.obs.iter_mut().chain(r.next_obs.iter_mut()).enumerate() {
                *v = ((i + k) % 13) as f32 * 0.1 - 0.6;
            }
            r.action.iter_mut().enumerate().for_each(|(k, a)| *a = ((i * 7 + k) % 11) as f32 / 5.5 - 1.0);
            r
        })
        .collect()
}

fn bench_config() -> ReplayConfig {
    ReplayConfig { min_size_to_sample: 0, samples_per_insert: 0.0, ..ReplayConfig::default() }
}

/// Rows per second stored over iceoryx2 by `publishers` threads, each with its own node.
pub fn shm_rate(publishers: usize, opts: &BenchOptions, run: usize) -> anyhow::Result<f64> {
    let replay = Arc::new(Replay::new(bench_config())?);
    let service = format!("tgpo/bench/{}/{run}/{publishers}", std::process::id());
    let ingest = ShmIngest::spawn(replay.clone(), &service)?;
    let sent = Arc::new(AtomicU64::new(0));
    let barrier = Arc::new(Barrier::new(publishers + 1));
    let threads: Vec<_> = (0..publishers)
        .map(|p| {
            let (service, sent, barrier, opts) = (service.clone(), sent.clone(), barrier.clone(), *opts);
            std::thread::spawn(move || -> anyhow::Result<()> {
                let rows = synthetic_rows(opts.batch, p as u32);
                let mut w = ShmWriter::connect(&service, p as u32)?;
                barrier.wait();
                let end = Instant::now() + Duration::from_secs_f64(opts.seconds);
                while Instant::now() < end {
                    w.send(&rows)?;
                }
                // Counted when answered: the rate is of rows in the tables, not rows sent.
                sent.fetch_add(w.flush()?.accepted, Ordering::Relaxed);
                Ok(())
            })
        })
        .collect();
    barrier.wait();
    let t0 = Instant::now();
    for t in threads {
        t.join().map_err(|_| anyhow::anyhow!("publisher panicked"))??;
    }
    let total = sent.load(Ordering::Relaxed);
    let rate = total as f64 / t0.elapsed().as_secs_f64();
    anyhow::ensure!(replay.inserted_by(Transport::Shm) == total, "answered rows must all be stored");
    ingest.stop()?;
    Ok(rate)
}

/// Rows per second stored over gRPC on loopback by `clients` streams, each on its own connection;
/// with `identity`, each stream carries an actor credential the server checks, and every row
/// against it (docs/SECURITY.md "Identity"), as actors' inserts are.
pub fn grpc_rate(clients: usize, opts: &BenchOptions, identity: bool) -> anyhow::Result<f64> {
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async {
        let replay = Arc::new(Replay::new(bench_config())?);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let key = tgpo_proto::identity::IdentityKey::from_bytes(&[7; 32]);
        let mut sec = tgpo_proto::net::ServerSecurity::open();
        if identity {
            sec.guard = sec.guard.clone().with_identity(key.clone());
        }
        let server = tokio::spawn(crate::grpc::serve(replay.clone(), sec, listener, async {
            let _ = stop_rx.await;
        }));
        let max = replay.config().max_message_bytes;
        let mut writers = Vec::new();
        for c in 0..clients {
            let credential = key.issue(1, c as u32, tgpo_proto::identity::ActorRole::Train);
            let creds = tgpo_proto::net::ClientCreds::none().with_actor(&credential);
            writers.push(GrpcWriter::connect(&url, &creds, max).await?);
        }
        let t0 = Instant::now();
        let end = t0 + Duration::from_secs_f64(opts.seconds);
        let tasks: Vec<_> = writers
            .into_iter()
            .enumerate()
            .map(|(c, mut w)| {
                let batch: Vec<_> =
                    synthetic_rows(opts.batch, c as u32).iter().map(ShmTransition::to_pb).collect();
                tokio::spawn(async move {
                    // Sixteen batches in flight per stream.
                    let (mut stored, mut in_flight) = (0u64, 0);
                    while Instant::now() < end {
                        w.send_pb(batch.clone()).await?;
                        in_flight += 1;
                        if in_flight == 16 {
                            stored += w.ack().await?.accepted as u64;
                            in_flight -= 1;
                        }
                    }
                    for _ in 0..in_flight {
                        stored += w.ack().await?.accepted as u64;
                    }
                    Ok::<u64, tonic::Status>(stored)
                })
            })
            .collect();
        let mut total = 0;
        for t in tasks {
            total += t.await??;
        }
        let rate = total as f64 / t0.elapsed().as_secs_f64();
        anyhow::ensure!(replay.inserted_by(Transport::Grpc) == total, "acknowledged rows must all be stored");
        let _ = stop_tx.send(());
        server.await??;
        Ok(rate)
    })
}

/// Batches of 1024 sampled per second from a full table of `capacity` rows, and the median
/// microseconds per batch.
pub fn sample_rate(capacity: usize) -> anyhow::Result<(f64, f64)> {
    let cfg = ReplayConfig { capacity, ..bench_config() };
    let replay = Replay::new(cfg)?;
    let rows: Vec<_> = synthetic_rows(4096, 0).into_iter().map(|r| ShmTransition { phase: 1, ..r }).collect();
    let table = replay.table(Phase::TakeOff).expect("take-off table");
    while table.len() < capacity {
        table.insert(&rows, None)?;
    }
    let mut rng = rand::rng();
    let mut out = Vec::new();
    let mut times = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) || times.len() < 100 {
        let t = Instant::now();
        table.sample(1024, None, &mut rng, &mut out)?;
        times.push(t.elapsed().as_secs_f64());
    }
    let per_s = times.len() as f64 / t0.elapsed().as_secs_f64();
    Ok((per_s, median(&mut times) * 1e6))
}

/// Baselines measured in the same run, one thread each: rows copied per second by a plain copy
/// into a ring (what any ingest must at least do), and rows per second through protobuf encode,
/// decode and conversion without a network (what gRPC ingest must at least do).
pub fn baselines(batch: usize) -> (f64, f64) {
    let rows = synthetic_rows(batch, 0);
    let mut ring = vec![ShmTransition::default(); 1 << 20];
    let t0 = Instant::now();
    let (mut n, mut at) = (0u64, 0usize);
    while t0.elapsed() < Duration::from_millis(500) {
        for _ in 0..64 {
            if at + rows.len() > ring.len() {
                at = 0;
            }
            ring[at..at + rows.len()].copy_from_slice(std::hint::black_box(&rows));
            at += rows.len();
            n += rows.len() as u64;
        }
    }
    let copy = n as f64 / t0.elapsed().as_secs_f64();
    let req = tgpo_proto::pb::InsertRequest {
        layout: Some(tgpo_proto::layout()),
        seq: 0,
        transitions: rows.iter().map(ShmTransition::to_pb).collect(),
    };
    let t0 = Instant::now();
    let mut n = 0u64;
    while t0.elapsed() < Duration::from_millis(500) {
        let bytes = prost::Message::encode_to_vec(std::hint::black_box(&req));
        let back: tgpo_proto::pb::InsertRequest =
            prost::Message::decode(bytes.as_slice()).expect("own encoding");
        for t in &back.transitions {
            std::hint::black_box(ShmTransition::from_pb(t, 1e6).expect("valid rows"));
        }
        n += back.transitions.len() as u64;
    }
    (copy, n as f64 / t0.elapsed().as_secs_f64())
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn run(opts: &BenchOptions) -> anyhow::Result<serde_json::Value> {
    let mut figs: [Vec<f64>; 10] = Default::default();
    for run in 0..opts.runs {
        figs[0].push(shm_rate(1, opts, run)?);
        figs[1].push(shm_rate(8, opts, run)?);
        // With and without identity checks, alternating (their cost on the insert path).
        figs[2].push(grpc_rate(1, opts, true)?);
        figs[8].push(grpc_rate(1, opts, false)?);
        figs[3].push(grpc_rate(8, opts, true)?);
        figs[9].push(grpc_rate(8, opts, false)?);
        let (per_s, us) = sample_rate(1_000_000)?;
        figs[4].push(per_s);
        figs[5].push(us);
        let (copy, proto) = baselines(opts.batch);
        figs[6].push(copy);
        figs[7].push(proto);
    }
    let [a, b, c, d, e, f, g, h, c0, d0] = figs.map(|mut v| median(&mut v));
    Ok(json!({
        "bench": "replay",
        "runs": opts.runs,
        "seconds": opts.seconds,
        "batch": opts.batch,
        "shm_transitions_per_s_1": a.round(),
        "shm_transitions_per_s_8": b.round(),
        "grpc_transitions_per_s_1": c.round(),
        "grpc_transitions_per_s_8": d.round(),
        "grpc_no_identity_transitions_per_s_1": c0.round(),
        "grpc_no_identity_transitions_per_s_8": d0.round(),
        "grpc_identity_vs_none_1": (c / c0 * 1000.0).round() / 1000.0,
        "grpc_identity_vs_none_8": (d / d0 * 1000.0).round() / 1000.0,
        "sample_1024_per_s": e.round(),
        "sample_1024_us_median": (f * 10.0).round() / 10.0,
        "baseline_copy_transitions_per_s": g.round(),
        "baseline_protobuf_transitions_per_s": h.round(),
        "shm_1_vs_copy": (a / g * 1000.0).round() / 1000.0,
        "grpc_1_vs_protobuf": (c / h * 1000.0).round() / 1000.0,
        "table_capacity": 1_000_000,
        "row_bytes": std::mem::size_of::<ShmTransition>(),
        "peak_rss_bytes": tgpo_proto::host::peak_rss_bytes(),
    }))
}
