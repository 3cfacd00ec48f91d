//! Security between processes (docs/SECURITY.md): tokens and roles, the loopback rule, TLS and
//! mutual TLS, a misbehaving client that holds connections and waits, the learner's rate and
//! admin checks, the Python client with token and TLS, weights of another run.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tgpo_proto::net::{self, AuthChannel, ClientCreds};
use tgpo_proto::pb::{self, learner_client::LearnerClient, replay_client::ReplayClient};
use tgpo_proto::shm::ShmTransition;
use tgpo_proto::writer::GrpcWriter;
use tgpo_tests::{bin, Proc};
use tonic::Code;

const TOKEN: &str = "cluster-token-for-tests-0123456789";
const ADMIN: &str = "admin-token-for-tests-9876543210ab";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// `deploy/make-certs.sh DIR`: a CA, certificates, tokens.
fn make_certs(dir: &Path) -> PathBuf {
    let out =
        Command::new(root().join("deploy/make-certs.sh")).arg(dir).output().expect("running make-certs.sh");
    assert!(out.status.success(), "make-certs.sh: {}", String::from_utf8_lossy(&out.stderr));
    dir.to_path_buf()
}

/// `replay serve` with `config` and `env`; its address from the first line of stdout.
fn start_replay(config: &Path, env: &[(&str, &str)], extra: &[&str], log: &Path) -> (Proc, String) {
    let mut cmd = Command::new(bin("replay"));
    cmd.args(["serve", "--no-shm", "--config", config.to_str().unwrap()])
        .args(if extra.contains(&"--addr") { &[][..] } else { &["--addr", "127.0.0.1:0"][..] })
        .args(extra)
        .env_remove("TGPO_TOKEN")
        .env_remove("TGPO_ADMIN_TOKEN")
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log).unwrap());
    let mut p = Proc::spawn("replay", &mut cmd);
    let mut line = String::new();
    BufReader::new(p.child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    assert!(line.starts_with("replay listening on "), "{line:?}; see {}", log.display());
    (p, line.split_whitespace().nth(3).unwrap().to_string())
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap()
}

fn creds(token: Option<&str>) -> ClientCreds {
    ClientCreds {
        token: token.map(|t| tgpo_proto::auth::Token::new(t, "test").unwrap()),
        ..Default::default()
    }
}

async fn replay_client(url: &str, c: &ClientCreds) -> Result<ReplayClient<AuthChannel>, tonic::Status> {
    Ok(ReplayClient::new(net::connect(url, c).await?))
}

/// Take-off rows of `actor_id` (the flight-landing table stays empty).
fn rows(n: usize, actor_id: u32) -> Vec<ShmTransition> {
    let mut r = tgpo_replay::bench::synthetic_rows(n, actor_id);
    r.iter_mut().for_each(|r| r.phase = pb::Phase::TakeOff as u32);
    r
}

fn insert_request(rows: &[ShmTransition]) -> pb::InsertRequest {
    pb::InsertRequest {
        layout: Some(tgpo_proto::layout()),
        seq: 0,
        transitions: rows.iter().map(ShmTransition::to_pb).collect(),
    }
}

/// A legitimate actor: one insert stream, batch after batch, acknowledged rows counted.
struct Inserter {
    acked: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    handle: Option<tokio::task::JoinHandle<()>>,
}

impl Inserter {
    fn start(rt: &tokio::runtime::Runtime, url: &str, c: ClientCreds, actor_id: u32) -> Self {
        let (acked, stop) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicBool::new(false)));
        let (a, s, url) = (acked.clone(), stop.clone(), url.to_string());
        let handle = rt.spawn(async move {
            let mut w = match GrpcWriter::connect(&url, &c, 64 << 20).await {
                Ok(w) => w,
                Err(e) => panic!("the legitimate actor connects: {e}"),
            };
            let batch = rows(256, actor_id);
            while !s.load(Ordering::Relaxed) {
                w.send(&batch).await.expect("send");
                let ack = w.ack().await.unwrap_or_else(|e| panic!("ack: {e}"));
                a.fetch_add(ack.accepted as u64, Ordering::Relaxed);
            }
        });
        Self { acked, stop, handle: Some(handle) }
    }

    /// Rows acknowledged per second over `d`.
    fn rate(&self, d: Duration) -> f64 {
        let (t0, n0) = (Instant::now(), self.acked.load(Ordering::Relaxed));
        std::thread::sleep(d);
        (self.acked.load(Ordering::Relaxed) - n0) as f64 / t0.elapsed().as_secs_f64()
    }

    fn finish(mut self, rt: &tokio::runtime::Runtime) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            rt.block_on(h).expect("the legitimate actor's task");
        }
        self.acked.load(Ordering::Relaxed)
    }
}

fn status(rt: &tokio::runtime::Runtime, url: &str, c: &ClientCreds) -> pb::ReplayStatus {
    rt.block_on(async { replay_client(url, c).await?.status(pb::StatusRequest {}).await })
        .expect("status with the cluster token")
        .into_inner()
}

#[test]
fn tokens_refuse_strangers_and_admin_calls_while_the_cluster_inserts() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("replay.toml");
    let ck = dir.path().join("replay.ckpt");
    std::fs::write(&cfg, format!("[replay]\ncheckpoint = {:?}\n", ck.to_str().unwrap())).unwrap();
    let env = [("TGPO_TOKEN", TOKEN), ("TGPO_ADMIN_TOKEN", ADMIN)];
    let (_replay, addr) = start_replay(&cfg, &env, &[], &dir.path().join("replay.log"));
    let url = format!("http://{addr}");
    let rt = rt();
    // With an admin token the replay checks inserts against actor credentials issued under the
    // key derived from it (docs/SECURITY.md "Identity"): the legitimate actor has one.
    let key = tgpo_proto::identity::IdentityKey::derived_from(ADMIN);
    let own = key.issue(7, 1, tgpo_proto::identity::ActorRole::Train);
    let legit = Inserter::start(&rt, &url, creds(Some(TOKEN)).with_actor(&own), 1);
    tgpo_tests::wait_until("the first acknowledgements", Duration::from_secs(20), || {
        legit.acked.load(Ordering::Relaxed) > 0
    });

    let stranger = rows(8, 666);
    let code = |token: Option<&'static str>| {
        let req = insert_request(&stranger);
        let u = url.clone();
        rt.block_on(async move { replay_client(&u, &creds(token)).await?.insert_batch(req).await })
            .expect_err("a stranger's insert")
            .code()
    };
    assert_eq!(code(None), Code::Unauthenticated);
    assert_eq!(code(Some("not-the-token-not-the-token")), Code::Unauthenticated);
    // A cluster token may insert, sample and ask status, not checkpoint.
    let checkpoint = |token: &'static str| {
        rt.block_on(async {
            replay_client(&url, &creds(Some(token))).await?.checkpoint(pb::CheckpointRequest {}).await
        })
    };
    assert_eq!(
        checkpoint(TOKEN).expect_err("checkpoint with the cluster token").code(),
        Code::PermissionDenied
    );
    assert!(!ck.exists(), "nothing was written");
    checkpoint(ADMIN).expect("checkpoint with the admin token");
    assert!(ck.exists());
    // Health stays open for probes; reflection needs a token.
    rt.block_on(net::check_health(&url, "tgpo.v1.Replay", &ClientCreds::none()))
        .expect("health without a token");
    let refl = rt.block_on(async {
        use tonic_reflection::pb::v1::{
            server_reflection_client::ServerReflectionClient, server_reflection_request::MessageRequest,
            ServerReflectionRequest,
        };
        let ch = net::connect(&url, &ClientCreds::none()).await?;
        let req = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        ServerReflectionClient::new(ch).server_reflection_info(tokio_stream::iter([req])).await.map(|_| ())
    });
    assert_eq!(refl.expect_err("reflection without a token").code(), Code::Unauthenticated);

    let before = legit.acked.load(Ordering::Relaxed);
    let rate = legit.rate(Duration::from_millis(500));
    assert!(legit.acked.load(Ordering::Relaxed) > before && rate > 0.0, "the legitimate inserts went on");
    let acked = legit.finish(&rt);
    let s = status(&rt, &url, &creds(Some(TOKEN)));
    let auth = s.auth.expect("auth refusals in status");
    assert_eq!((auth.missing_token, auth.wrong_token, auth.not_admin), (2, 1, 1), "{auth:?}");
    assert!(
        s.actors.iter().all(|a| a.actor_id != 666),
        "nothing of the stranger's was stored: {:?}",
        s.actors
    );
    let stored: u64 = s.tables.iter().map(|t| t.inserted).sum();
    assert_eq!(stored, acked, "every acknowledged row, and only those, stored");
    eprintln!("security: refusals {auth:?}; legitimate rows stored {stored}");
}

#[test]
fn a_server_off_loopback_needs_a_token_or_insecure() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("replay.toml");
    std::fs::write(&cfg, "").unwrap();
    let out = Command::new(bin("replay"))
        .args(["serve", "--no-shm", "--addr", "0.0.0.0:0", "--config", cfg.to_str().unwrap()])
        .env_remove("TGPO_TOKEN")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("not a loopback address") && err.contains("--insecure"),
        "{err}"
    );
    // The learner too.
    let out = Command::new(bin("learner"))
        .args(["--config", cfg.to_str().unwrap(), "--run-dir", dir.path().join("run").to_str().unwrap()])
        .args(["--addr", "0.0.0.0:0"])
        .env_remove("TGPO_TOKEN")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("not a loopback address"), "{err}");
    // With --insecure it serves (and says so).
    let (mut p, _) =
        start_replay(&cfg, &[], &["--addr", "0.0.0.0:0", "--insecure"], &dir.path().join("r.log"));
    p.signal("-TERM");
    assert!(p.wait(Duration::from_secs(20)).success());
    let log = std::fs::read_to_string(dir.path().join("r.log")).unwrap();
    assert!(log.contains("--insecure"), "{log}");
}

#[test]
fn tls_needs_the_ca_and_mutual_tls_a_client_certificate() {
    let dir = tempfile::tempdir().unwrap();
    let certs = make_certs(&dir.path().join("certs"));
    let other = make_certs(&dir.path().join("other"));
    let p = |f: &str| certs.join(f).to_str().unwrap().to_string();
    let rt = rt();
    let tls = |ca: &Path, cert: Option<&Path>| ClientCreds {
        token: None,
        actor: None,
        tls: tgpo_proto::tls::client_config(
            Some(ca),
            cert.map(|c| c.join("actor.pem")).as_deref(),
            cert.map(|c| c.join("actor.key")).as_deref(),
            None,
        )
        .unwrap(),
    };
    for mutual in [false, true] {
        let cfg = dir.path().join(format!("replay-{mutual}.toml"));
        let client_ca = if mutual { format!("tls_client_ca = {:?}\n", p("ca.pem")) } else { String::new() };
        std::fs::write(
            &cfg,
            format!(
                "[security]\ntls_cert = {:?}\ntls_key = {:?}\n{client_ca}",
                p("replay.pem"),
                p("replay.key")
            ),
        )
        .unwrap();
        let (_replay, addr) = start_replay(&cfg, &[], &[], &dir.path().join(format!("replay-{mutual}.log")));
        let url = format!("https://{addr}");
        let call = |c: &ClientCreds| {
            rt.block_on(async { replay_client(&url, c).await?.status(pb::StatusRequest {}).await })
        };
        // No CA: the client refuses an https URL it cannot check.
        let e = call(&ClientCreds::none()).expect_err("https without a CA");
        assert!(e.message().contains("CA"), "{e}");
        // Another CA: the server's certificate does not check out.
        let e = call(&tls(&other.join("ca.pem"), None)).expect_err("a server certificate from another CA");
        eprintln!("another CA: {}", e.message());
        // Plaintext to a TLS port fails too.
        let plain = rt.block_on(async {
            replay_client(&format!("http://{addr}"), &ClientCreds::none())
                .await?
                .status(pb::StatusRequest {})
                .await
        });
        assert!(plain.is_err(), "plaintext to a TLS port");
        let right = call(&tls(&certs.join("ca.pem"), None));
        if mutual {
            let e = right.expect_err("mutual TLS without a client certificate");
            eprintln!("no client certificate: {}", e.message());
            assert!(
                call(&tls(&certs.join("ca.pem"), Some(&other))).is_err(),
                "a client certificate of another CA"
            );
            call(&tls(&certs.join("ca.pem"), Some(&certs)))
                .expect("mutual TLS with the cluster's certificate");
        } else {
            right.expect("TLS with the cluster's CA");
            // The health command, as container checks run it.
            let ok = Command::new(bin("replay"))
                .args(["health", "--addr", &url])
                .env("TGPO_TLS_CA", certs.join("ca.pem"))
                .output()
                .unwrap();
            assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
        }
    }
}

#[test]
fn a_misbehaving_client_does_not_stop_a_legitimate_actor() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("replay.toml");
    // The flight-landing table stays empty: every Sample of it waits as long as it may.
    std::fs::write(
        &cfg,
        "[replay]\ncapacity = 200000\nmin_size_to_sample = 1000\n[security]\nmax_wait_s = 30\n",
    )
    .unwrap();
    let env = [("TGPO_TOKEN", TOKEN)];
    let (replay, addr) = start_replay(&cfg, &env, &[], &dir.path().join("replay.log"));
    let url = format!("http://{addr}");
    let rt = rt();
    let legit = Inserter::start(&rt, &url, creds(Some(TOKEN)), 1);
    tgpo_tests::wait_until("the first acknowledgements", Duration::from_secs(20), || {
        legit.acked.load(Ordering::Relaxed) > 0
    });
    let undisturbed = legit.rate(Duration::from_secs(3));

    // 1,000 idle connections from another address (127.0.0.2), held open.
    let target: std::net::SocketAddr = addr.parse().unwrap();
    let mut idle = Vec::new();
    for _ in 0..1000 {
        let s = socket2_bind_connect(target);
        idle.push(s);
    }
    // 400 Samples with the cluster token and the longest timeout, over 8 connections.
    let shed = Arc::new(AtomicU64::new(0));
    let mut waits = Vec::new();
    for _ in 0..8 {
        let ch = rt.block_on(net::connect(&url, &creds(Some(TOKEN)))).unwrap();
        for _ in 0..50 {
            let (mut c, shed) = (ReplayClient::new(ch.clone()), shed.clone());
            waits.push(rt.spawn(async move {
                let req = pb::SampleRequest {
                    phase: pb::Phase::FlightLanding as i32,
                    batch_size: 256,
                    timeout_ms: u32::MAX,
                };
                if let Err(s) = c.sample(req).await {
                    if s.code() == Code::ResourceExhausted {
                        shed.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }));
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let disturbed = legit.rate(Duration::from_secs(3));
    // A new legitimate connection still gets in.
    let s = status(&rt, &url, &creds(Some(TOKEN)));
    let auth = s.auth.unwrap();
    let rss = s.peak_rss_bytes;
    drop(idle);
    let ratio = disturbed / undisturbed;
    eprintln!(
        "misbehaving client: legitimate inserts {undisturbed:.0} rows/s undisturbed, {disturbed:.0} rows/s \
         during (ratio {ratio:.2}); connections refused {}, samples shed {} (server) / {} (client); replay peak RSS {:.1} MiB",
        auth.connections_refused,
        s.samples_shed,
        shed.load(Ordering::Relaxed),
        rss as f64 / (1 << 20) as f64
    );
    assert!(ratio >= 0.5, "the legitimate actor's insert rate fell to {ratio:.2} of undisturbed");
    assert!(auth.connections_refused >= 1000 - 128, "per-address limit: {auth:?}");
    assert!(s.samples_shed >= 400 - 64, "pending samples bounded: {}", s.samples_shed);
    assert!(rss < 1 << 30, "replay peak RSS {rss} bytes");
    legit.finish(&rt);
    for w in waits {
        w.abort();
    }
    drop(replay);
}

/// A TCP connection from 127.0.0.2 to `target`, left idle.
fn socket2_bind_connect(target: std::net::SocketAddr) -> std::net::TcpStream {
    let s = tokio::net::TcpSocket::new_v4().unwrap();
    s.bind("127.0.0.2:0".parse().unwrap()).unwrap();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let stream = rt.block_on(s.connect(target)).unwrap();
    stream.into_std().unwrap()
}

/// A learner serving TLS with a cluster and an admin token, one local actor: the learner, its
/// https:// URL, the certificates' folder and its log.
fn start_tls_learner(dir: &Path) -> (Proc, String, PathBuf, PathBuf) {
    let certs = make_certs(&dir.join("certs"));
    let p = |f: &str| certs.join(f).to_str().unwrap().to_string();
    let cfg = dir.join("run.toml");
    let service =
        format!("tgpo/test/{}/security-{}", std::process::id(), dir.file_name().unwrap().to_string_lossy());
    std::fs::write(
        &cfg,
        format!(
            "[replay]\nshm_service = \"{service}\"\n[training]\nmetrics_addr = \"\"\nvalidate_every_s = 0\n\
             [security]\ntls_cert = {:?}\ntls_key = {:?}\ntls_ca = {:?}\nreports_per_s = 2\n",
            p("learner.pem"),
            p("learner.key"),
            p("ca.pem")
        ),
    )
    .unwrap();
    let run = dir.join("run");
    let mut args = tgpo_tests::run_args(&cfg, &run);
    args.extend(["--local-actors", "1"]);
    let log = dir.join("learner.log");
    let env = [("TGPO_TOKEN", TOKEN), ("TGPO_ADMIN_TOKEN", ADMIN)];
    let (learner, url, _) = tgpo_tests::start_learner_env(&args, &env, &log);
    (learner, url.replace("http://", "https://"), certs, log)
}

#[test]
fn the_learner_checks_tokens_report_rates_and_admin_stop_over_tls() {
    let dir = tempfile::tempdir().unwrap();
    let (mut learner, url, certs, log) = start_tls_learner(dir.path());
    let rt = rt();
    let tls = tgpo_proto::tls::client_config(Some(&certs.join("ca.pem")), None, None, None).unwrap();
    let with = |t: Option<&str>| ClientCreds { tls: tls.clone(), ..creds(t) };
    let client = |c: ClientCreds| {
        let url = url.clone();
        rt.block_on(async move { Ok::<_, tonic::Status>(LearnerClient::new(net::connect(&url, &c).await?)) })
            .unwrap()
    };
    let hello =
        pb::HelloRequest { layout: Some(tgpo_proto::layout()), hostname: "t".into(), ..Default::default() };
    let e = rt.block_on(client(with(None)).hello(hello.clone())).expect_err("hello without a token");
    assert_eq!(e.code(), Code::Unauthenticated);
    // The local actor got the token and the CA from the learner and trains over TLS.
    let mut c = client(with(Some(TOKEN)));
    tgpo_tests::wait_until("episodes from the local actor over TLS", Duration::from_secs(90), || {
        rt.block_on(c.status(pb::LearnerStatusRequest {})).unwrap().into_inner().episodes > 0
    });
    let h = rt.block_on(c.hello(hello)).unwrap().into_inner();
    assert_eq!(h.run_id.len(), 16, "a run id: {:?}", h.run_id);
    assert!(!h.config_toml.contains(TOKEN), "no secret in the config handed out");
    // Reports faster than security.reports_per_s = 2 (bursts of 8) are refused, not counted;
    // they are made as the registered actor (its credential from Hello).
    let mut as_actor = client(with(Some(TOKEN)).with_actor(&h.actor_credential));
    let mut refused = 0;
    for _ in 0..20 {
        let r = pb::ReportRequest {
            actor_id: h.actor_id,
            episodes: vec![pb::EpisodeReport {
                steps: 2,
                take_off_steps: 1,
                flight_landing_steps: 1,
                ..Default::default()
            }],
            ..Default::default()
        };
        if let Err(s) = rt.block_on(as_actor.report(r)) {
            assert_eq!(s.code(), Code::ResourceExhausted, "{s}");
            refused += 1;
        }
    }
    let st = rt.block_on(c.status(pb::LearnerStatusRequest {})).unwrap().into_inner();
    assert!(
        refused >= 10 && st.reports_refused >= refused,
        "refused {refused}, status {}",
        st.reports_refused
    );
    let mine = st.actors.iter().find(|a| a.actor_id == h.actor_id).expect("the test's actor in status");
    // No transition of this actor backs its episodes: none counts, the accepted ones wait.
    assert_eq!(mine.episodes, 0, "episodes without transitions did not count");
    assert!(st.episodes_pending >= 20 - refused, "{} pending", st.episodes_pending);
    // Stop is an admin call.
    let e = rt.block_on(c.stop(pb::StopRequest {})).expect_err("stop with the cluster token");
    assert_eq!(e.code(), Code::PermissionDenied);
    let r = rt.block_on(client(with(Some(ADMIN))).stop(pb::StopRequest {})).unwrap().into_inner();
    assert!(!r.already);
    assert!(learner.wait(Duration::from_secs(60)).success(), "the learner ends its run on Stop");
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!text.contains(TOKEN) && !text.contains(ADMIN), "no token in the log");
}

#[test]
#[ignore = "slow tier: needs Python's grpcio (tests/setup.sh)"]
fn python_grpcio_reads_status_over_tls_with_the_token_only() {
    let check = Command::new("python3").args(["-c", "import grpc, grpc_tools, grpc_health"]).output();
    assert!(check.is_ok_and(|o| o.status.success()), "this test needs Python's grpcio: tests/setup.sh");
    let dir = tempfile::tempdir().unwrap();
    let (_learner, url, certs, _log) = start_tls_learner(dir.path());
    // The Python grpcio client, with token and TLS.
    let addr = url.trim_start_matches("https://");
    let py = |token: Option<&str>| {
        let mut cmd = Command::new("python3");
        cmd.arg(root().join("tests/python/status.py")).arg(addr).env("TGPO_TLS_CA", certs.join("ca.pem"));
        cmd.env_remove("TGPO_TOKEN");
        if let Some(t) = token {
            cmd.env("TGPO_TOKEN", t);
        }
        cmd.output().unwrap()
    };
    let out = py(None);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("UNAUTHENTICATED"));
    let out = py(Some(TOKEN));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["health"]["tgpo.v1.Learner"], "SERVING", "{v}");
    assert!(v["status"]["auth"]["missingToken"].as_str().is_some_and(|n| n != "0"), "{v}");
}

#[test]
fn actors_take_weights_of_their_own_run_only() {
    use tgpo_actor::role::weights::{Policies, WeightSource};
    let cfg = tgpo_proto::config::Config::default();
    let agent = tgpo_learner::algo::agent::Agent::new(&cfg, 0).unwrap();
    let blob = |v: u64, run: &str| tgpo_learner::algo::checkpoint::policy_blob(&agent, v, 1, run).unwrap();
    struct Queue(Vec<(u64, Vec<u8>)>);
    impl WeightSource for Queue {
        fn latest(&mut self) -> Option<(u64, Vec<u8>)> {
            self.0.pop()
        }
    }
    let first = tgpo_proto::policy::PolicySet::from_blob(&blob(1, "00000000000000aa")).unwrap();
    // Newest last: a foreign run's weights with a huge version, then this run's version 2.
    let q = Queue(vec![(2, blob(2, "00000000000000aa")), (u64::MAX, blob(u64::MAX, "00000000000000bb"))]);
    let mut p = Policies::new(first, Box::new(q), "00000000000000aa");
    p.refresh();
    assert_eq!((p.version(), p.foreign), (1, 1), "another run's weights are refused");
    p.refresh();
    assert_eq!(p.version(), 2, "this run's newer weights are taken");
}
