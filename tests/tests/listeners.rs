//! The listeners against a client that is not ours (raw sockets): silent connections are
//! closed at the handshake deadline and counted, the dashboard serves past idle sockets and
//! rates its heavy endpoints, WatchPolicy streams are bounded per address, concurrent big
//! Samples wait for room in the reply budget, and connection limits must fit RLIMIT_NOFILE
//! (docs/SECURITY.md "Bounds on what a peer controls").

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tgpo_proto::net::{self, ClientCreds};
use tgpo_proto::pb::{self, learner_client::LearnerClient, replay_client::ReplayClient};
use tgpo_tests::{bin, wait_until, Proc};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap()
}

/// A learner with no actors, `security` added to its `[security]`, the dashboard on loopback.
fn start_learner(dir: &Path, security: &str) -> tgpo_tests::Started {
    let cfg = dir.join("run.toml");
    let service =
        format!("tgpo/test/{}/listeners-{}", std::process::id(), dir.file_name().unwrap().to_string_lossy());
    let text = format!(
        "[replay]\nshm_service = \"{service}\"\n[training]\nmetrics_addr = \"\"\nweb_addr = \"127.0.0.1:0\"\n\
         validate_every_s = 0\n[security]\n{security}"
    );
    std::fs::write(&cfg, text).unwrap();
    let run = dir.join("run");
    let args = tgpo_tests::run_args(&cfg, &run);
    tgpo_tests::launch_learner(&args, &[], &dir.join("learner.log"))
}

fn learner_status(rt: &tokio::runtime::Runtime, url: &str) -> Result<pb::LearnerStatus, tonic::Status> {
    rt.block_on(async {
        let ch = net::connect(url, &ClientCreds::none()).await?;
        net::call(LearnerClient::new(ch).status(pb::LearnerStatusRequest {})).await
    })
}

fn addr_of(url: &str) -> SocketAddr {
    url.trim_start_matches("http://").parse().unwrap()
}

/// Whether the peer closed `s` (end of stream or reset) within 10 s.
fn closed_by_peer(s: &mut TcpStream) -> bool {
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut b = [0u8; 256];
    loop {
        match s.read(&mut b) {
            Ok(0) => return true,
            Ok(_) => continue, // an HTTP/2 server's SETTINGS
            Err(e) => {
                return !matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut)
            }
        }
    }
}

#[test]
fn silent_sockets_are_closed_at_the_handshake_deadline_and_learner_status_answers() {
    let dir = tempfile::tempdir().unwrap();
    let l = start_learner(dir.path(), "handshake_timeout_s = 1\n");
    let rt = rt();
    // As many silent sockets as one address may hold: every place of 127.0.0.1 is taken.
    let mut silent: Vec<TcpStream> = (0..128).map(|_| TcpStream::connect(addr_of(&l.url)).unwrap()).collect();
    let t0 = Instant::now();
    let out =
        || Command::new(bin("learner")).args(["status", "--addr", &l.url]).env_remove("TGPO_TOKEN").output();
    wait_until("`learner status` to answer", Duration::from_secs(15), || {
        out().is_ok_and(|o| o.status.success())
    });
    eprintln!("learner status answered {:?} after 128 silent sockets", t0.elapsed());
    assert!(silent.iter_mut().all(closed_by_peer), "every silent socket closed by the learner");
    let s = learner_status(&rt, &l.url).unwrap();
    let auth = s.auth.unwrap();
    assert!(auth.handshake_timeouts >= 128, "counted: {auth:?}");
    // A client that speaks gRPC is not cut: its connection outlives the deadline.
    rt.block_on(async {
        let ch = net::connect(&l.url, &ClientCreds::none()).await.unwrap();
        let mut c = LearnerClient::new(ch);
        net::call(c.status(pb::LearnerStatusRequest {})).await.unwrap();
        let before = net::call(c.status(pb::LearnerStatusRequest {})).await.unwrap().auth.unwrap();
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let after = net::call(c.status(pb::LearnerStatusRequest {})).await.unwrap().auth.unwrap();
        assert_eq!(before.handshake_timeouts, after.handshake_timeouts);
    });
}

/// One HTTP/1 GET on a new connection: the status line and body, or "" if it was closed.
fn http_get(addr: SocketAddr, path: &str) -> String {
    let Ok(mut s) = TcpStream::connect(addr) else { return String::new() };
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let _ = write!(s, "GET {path} HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n");
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out
}

#[test]
fn the_dashboard_serves_past_idle_sockets_rates_heavy_calls_and_stays_on_loopback() {
    let dir = tempfile::tempdir().unwrap();
    let l = start_learner(dir.path(), "handshake_timeout_s = 1\n");
    let web: SocketAddr = l.dashboard.parse().unwrap();
    // More idle sockets than the dashboard has places.
    let mut idle: Vec<TcpStream> = (0..64).map(|_| TcpStream::connect(web).unwrap()).collect();
    let t0 = Instant::now();
    wait_until("the dashboard to answer", Duration::from_secs(15), || {
        http_get(web, "/api/status").starts_with("HTTP/1.1 200")
    });
    eprintln!("dashboard answered {:?} after 64 idle sockets", t0.elapsed());
    assert!(idle.iter_mut().all(closed_by_peer), "every idle socket closed");
    // The jump (heavy) is rated per address: a burst past it gets 429, the status does not.
    let codes: Vec<String> =
        (0..30).map(|_| http_get(web, "/api/jump").get(..12).unwrap_or("").to_string()).collect();
    assert!(codes.iter().any(|c| c == "HTTP/1.1 429"), "{codes:?}");
    assert!(codes.iter().take(5).all(|c| c != "HTTP/1.1 429"), "within the burst: {codes:?}");
    assert!(http_get(web, "/api/status").starts_with("HTTP/1.1 200"));
    let auth = learner_status(&rt(), &l.url).unwrap().auth.unwrap();
    // 16 of the 64 took places (one address's share) and were cut at the deadline.
    assert!(
        auth.rate_limited >= 1 && auth.handshake_timeouts >= 16 && auth.connections_refused >= 48,
        "{auth:?}"
    );
    drop(l);

    // Plain HTTP off loopback is refused at start, naming the key.
    let cfg = dir.path().join("run.toml");
    let run = dir.path().join("run2");
    let mut args = tgpo_tests::run_args(&cfg, &run);
    args.extend(["--web-addr", "0.0.0.0:0"]);
    let out = Command::new(bin("learner")).args(&args).env_remove("TGPO_TOKEN").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("training.web_addr") && err.contains("--insecure"),
        "{err}"
    );
}

#[test]
fn watch_policy_streams_are_bounded_per_address_and_a_dropped_one_gives_its_place_back() {
    let dir = tempfile::tempdir().unwrap();
    let l = start_learner(dir.path(), "max_watch_streams_per_ip = 2\n");
    let rt = rt();
    rt.block_on(async {
        // Streams are watched as a registered actor (its credential from Hello).
        let ch = net::connect(&l.url, &ClientCreds::none()).await.unwrap();
        let hello = pb::HelloRequest {
            layout: Some(tgpo_proto::layout()),
            hostname: "t".into(),
            ..Default::default()
        };
        let h = LearnerClient::new(ch).hello(hello).await.unwrap().into_inner();
        let creds = ClientCreds::none().with_actor(&h.actor_credential);
        let ch = net::connect(&l.url, &creds).await.unwrap();
        let req = || pb::WatchPolicyRequest {
            actor_id: h.actor_id,
            have_version: u64::MAX,
            have_incarnation: u32::MAX,
        };
        let mut c = LearnerClient::new(ch);
        let a = c.watch_policy(req()).await.unwrap();
        let _b = c.watch_policy(req()).await.unwrap();
        let e = c.watch_policy(req()).await.unwrap_err();
        assert_eq!(e.code(), tonic::Code::ResourceExhausted, "{e:?}");
        assert!(e.message().contains("max_watch_streams_per_ip"), "{}", e.message());
        drop(a);
        let end = Instant::now() + Duration::from_secs(10);
        while c.watch_policy(req()).await.is_err() {
            assert!(Instant::now() < end, "the dropped stream's place never came back");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let s = learner_status(&rt, &l.url).unwrap();
    assert!(
        s.watch_streams_refused >= 1 && s.watch_streams <= 2,
        "{} {}",
        s.watch_streams,
        s.watch_streams_refused
    );
}

/// `replay serve` with `config` under `shell` (e.g. `ulimit -n 512 &&`); its address.
fn start_replay(dir: &Path, config: &str, shell: &str) -> Result<(Proc, String), String> {
    let cfg = dir.join("replay.toml");
    std::fs::write(&cfg, config).unwrap();
    let log = dir.join("replay.log");
    let line =
        format!("{shell} exec {:?} serve --no-shm --addr 127.0.0.1:0 --config {:?}", bin("replay"), cfg);
    let mut cmd = Command::new("sh");
    cmd.args(["-c", &line]).env_remove("TGPO_TOKEN").stdout(Stdio::piped());
    cmd.stderr(std::fs::File::create(&log).unwrap());
    let mut p = Proc::spawn("replay", &mut cmd).logging_to(&log);
    let mut first = String::new();
    BufReader::new(p.child.stdout.take().unwrap()).read_line(&mut first).unwrap();
    if !first.starts_with("replay listening on ") {
        let _ = p.wait(Duration::from_secs(10));
        return Err(std::fs::read_to_string(&log).unwrap());
    }
    Ok((p, first.split_whitespace().nth(3).unwrap().to_string()))
}

#[test]
fn connection_limits_must_fit_rlimit_nofile_and_a_default_one_is_lowered_to_fit() {
    let dir = tempfile::tempdir().unwrap();
    let Err(err) = start_replay(dir.path(), "[security]\nmax_connections = 1000\n", "ulimit -n 512 &&")
    else {
        panic!("a replay started with max_connections = 1000 in 512 descriptors")
    };
    assert!(
        err.contains("security.max_connections = 1000") && err.contains("RLIMIT_NOFILE allows 512"),
        "{err}"
    );
    let (_p, _addr) = start_replay(dir.path(), "", "ulimit -n 512 &&").unwrap();
    let log = std::fs::read_to_string(dir.path().join("replay.log")).unwrap();
    assert!(log.contains("lowered from its default"), "{log}");
}

#[test]
fn concurrent_big_samples_wait_for_room_in_the_reply_budget() {
    let dir = tempfile::tempdir().unwrap();
    let budget = 8u64 << 20;
    let config = format!(
        "[replay]\ncapacity = 20000\nmin_size_to_sample = 1\n[security]\nmax_reply_bytes_in_flight = {budget}\n"
    );
    let (_p, addr) = start_replay(dir.path(), &config, "").unwrap();
    let url = format!("http://{addr}");
    let rt = rt();
    let mut rows = tgpo_replay::bench::synthetic_rows(16384, 1);
    rows.iter_mut().for_each(|r| r.phase = pb::Phase::TakeOff as u32);
    let transitions = rows.iter().map(tgpo_proto::shm::ShmTransition::to_pb).collect();
    let req = pb::InsertRequest { seq: 1, layout: Some(tgpo_proto::layout()), transitions };
    let status = rt.block_on(async {
        let ch = net::connect(&url, &ClientCreds::none()).await.unwrap();
        ReplayClient::new(ch.clone()).insert_batch(req).await.unwrap();
        // Eight replies of ~3.4 MB at once, in a budget of 8 MiB: they take turns.
        let calls: Vec<_> = (0..8)
            .map(|_| {
                let mut c = ReplayClient::new(ch.clone());
                let r = pb::SampleRequest {
                    phase: pb::Phase::TakeOff as i32,
                    batch_size: 8192,
                    timeout_ms: 30_000,
                };
                tokio::spawn(async move { c.sample(r).await.map(|r| r.into_inner().batch_size) })
            })
            .collect();
        for c in calls {
            assert_eq!(c.await.unwrap().unwrap(), 8192);
        }
        ReplayClient::new(ch).status(pb::StatusRequest {}).await.unwrap().into_inner()
    });
    eprintln!(
        "reply budget {budget}: peak {} bytes, {} waited, {} refused",
        status.reply_bytes_peak, status.samples_waited_for_memory, status.samples_refused_for_memory
    );
    assert!(status.reply_bytes_peak <= budget && status.reply_bytes_peak > 0, "{}", status.reply_bytes_peak);
    assert!(status.samples_waited_for_memory >= 1 && status.samples_refused_for_memory == 0);
    assert_eq!(status.reply_bytes_in_flight, 0);
}
