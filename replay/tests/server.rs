//! The `replay serve` binary: checkpoint, SIGKILL, restart from the checkpoint; health and
//! reflection for grpcurl; SIGTERM writes a final checkpoint; bad configs fail at start.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use tgpo_proto::pb::{self, replay_client::ReplayClient, Phase};
use tgpo_proto::writer::GrpcWriter;
use tgpo_replay::bench::synthetic_rows;
use tonic::transport::Channel;

const BIN: &str = env!("CARGO_BIN_EXE_replay");

/// Starts `replay serve` on a free port; returns the child and its URL (read from its stdout).
fn spawn_server(ckpt: &Path, name: &str) -> (Child, String) {
    let mut child = Command::new(BIN)
        .args(["serve", "--addr", "127.0.0.1:0", "--checkpoint"])
        .arg(ckpt)
        .args(["--shm-service", &format!("tgpo/test/{}/{name}", std::process::id())])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.split_whitespace().nth(3).unwrap_or_else(|| panic!("unexpected first line {line:?}"));
    (child, format!("http://{addr}"))
}

async fn client(url: &str) -> ReplayClient<Channel> {
    ReplayClient::connect(url.to_string()).await.unwrap()
}

fn sizes(s: &pb::ReplayStatus) -> Vec<(u64, u64, u64)> {
    s.tables.iter().map(|t| (t.size, t.inserted, t.sampled)).collect()
}

#[test]
fn checkpoint_kill_restart_gives_the_same_contents() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("replay.ckpt");
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();

    let (mut a, url) = spawn_server(&ckpt, "kill-a");
    let (before, digest) = rt.block_on(async {
        let mut w = GrpcWriter::connect(&url, &tgpo_proto::net::ClientCreds::none(), 64 << 20).await.unwrap();
        for b in 0..5u64 {
            let mut rows = synthetic_rows(400, 7);
            rows.iter_mut().for_each(|r| r.episode_id += 100 * b);
            w.send(&rows).await.unwrap();
            assert_eq!(w.ack().await.unwrap().accepted, 400);
        }
        let mut c = client(&url).await;
        for _ in 0..3 {
            let req = pb::SampleRequest { phase: Phase::TakeOff as i32, batch_size: 64, timeout_ms: 0 };
            let s = c.sample(req).await.unwrap().into_inner();
            assert_eq!((s.batch_size, s.obs.len(), s.action.len()), (64, 64 * tgpo_proto::OBS_DIM, 64 * 12));
        }
        let before = c.status(pb::StatusRequest {}).await.unwrap().into_inner();
        let d = c.checkpoint(pb::CheckpointRequest {}).await.unwrap().into_inner();
        // Work after the last checkpoint is what a crash may cost.
        w.send(&synthetic_rows(50, 8)).await.unwrap();
        w.ack().await.unwrap();
        (before, d.digest)
    });
    assert_eq!(sizes(&before).iter().map(|s| s.0).sum::<u64>(), 2000);
    a.kill().unwrap(); // SIGKILL: no chance to save anything more
    a.wait().unwrap();

    let (mut b, url) = spawn_server(&ckpt, "kill-b");
    rt.block_on(async {
        let mut c = client(&url).await;
        let after = c.status(pb::StatusRequest {}).await.unwrap().into_inner();
        assert_eq!(sizes(&after), sizes(&before), "sizes and counters as at the checkpoint");
        let again = c.checkpoint(pb::CheckpointRequest {}).await.unwrap().into_inner();
        assert_eq!(again.digest, digest, "same rows, same counters");

        // grpcurl's view: health and reflection.
        let channel = Channel::from_shared(url.clone()).unwrap().connect().await.unwrap();
        let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
        for service in ["", "tgpo.v1.Replay"] {
            let r = health
                .check(tonic_health::pb::HealthCheckRequest { service: service.into() })
                .await
                .unwrap()
                .into_inner();
            assert_eq!(
                r.status(),
                tonic_health::pb::health_check_response::ServingStatus::Serving,
                "{service:?}"
            );
        }
        let services = list_services(channel).await;
        for s in ["tgpo.v1.Replay", "grpc.health.v1.Health", "grpc.reflection.v1.ServerReflection"] {
            assert!(services.iter().any(|x| x == s), "{s} not in {services:?}");
        }
    });

    // SIGTERM: a clean stop that writes a final checkpoint.
    let t0 = std::fs::metadata(&ckpt).unwrap().modified().unwrap();
    let ok = Command::new("kill").args(["-TERM", &b.id().to_string()]).status().unwrap();
    assert!(ok.success());
    assert!(b.wait().unwrap().success());
    assert!(std::fs::metadata(&ckpt).unwrap().modified().unwrap() >= t0);
    assert!(!ckpt.with_file_name("replay.ckpt.tmp").exists());
}

async fn list_services(channel: Channel) -> Vec<String> {
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    let mut r = ServerReflectionClient::new(channel);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = r.server_reflection_info(tokio_stream::iter(vec![req])).await.unwrap().into_inner();
    let resp = stream.message().await.unwrap().unwrap();
    match resp.message_response {
        Some(MessageResponse::ListServicesResponse(l)) => l.service.into_iter().map(|s| s.name).collect(),
        other => panic!("unexpected reflection answer {other:?}"),
    }
}

#[test]
fn a_bad_config_fails_at_start_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    for (text, key) in [
        ("[replay]\ncapacity = 0\n", "capacity"),
        ("[replay]\nmin_size = 3\n", "min_size"),
        ("[replay]\naddr = \"nowhere\"\n", "addr"),
        ("[replay]\nsamples_per_insert = \"x\"\n", "samples_per_insert"),
    ] {
        std::fs::write(&cfg, text).unwrap();
        let out = Command::new(BIN)
            .args(["serve", "--config"])
            .arg(&cfg)
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("bad.toml") && err.contains(key), "{text:?}: {err}");
    }
}
