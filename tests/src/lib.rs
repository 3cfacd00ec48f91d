//! Helpers for the cross-process tests: the workspace's binaries, processes that are killed
//! when a test ends, and waiting on conditions with a deadline.

pub mod fuzz;

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use tgpo_proto::pb::{self, learner_client::LearnerClient};
use tonic::transport::Channel;

/// A binary of this workspace, built by the same `cargo test` (next to the test executable).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>/deps");
    let p = dir.join(name);
    assert!(p.exists(), "{} not built: run `cargo test --workspace` (or build -p tgpo-{name})", p.display());
    p
}

/// A child process that is killed when dropped. If the test is failing then, the tail of its
/// log (see [`Proc::logging_to`]) goes to the test's output: the temporary folder holding it is
/// removed with the test.
pub struct Proc {
    pub child: Child,
    pub name: String,
    log: Option<PathBuf>,
}

/// Lines of a process's log shown when a test fails.
const LOG_TAIL: usize = 60;

impl Proc {
    pub fn spawn(name: &str, cmd: &mut Command) -> Self {
        let child = cmd.spawn().unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Self { child, name: name.into(), log: None }
    }

    /// Names the file its stderr goes to, shown if the test fails.
    pub fn logging_to(mut self, log: &Path) -> Self {
        self.log = Some(log.to_path_buf());
        self
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn signal(&self, sig: &str) {
        let ok = Command::new("kill").args([sig, &self.pid().to_string()]).status().expect("kill");
        assert!(ok.success(), "kill {sig} {}", self.name);
    }

    /// Waits for the exit, at most `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                return s;
            }
            assert!(Instant::now() < end, "{} did not exit within {timeout:?}", self.name);
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        if let (true, Some(log)) = (std::thread::panicking(), &self.log) {
            let text = std::fs::read_to_string(log).unwrap_or_else(|e| format!("({e})"));
            let lines: Vec<&str> = text.lines().collect();
            let tail = lines[lines.len().saturating_sub(LOG_TAIL)..].join("\n");
            eprintln!("---- {} ({}), last {LOG_TAIL} lines ----\n{tail}", self.name, log.display());
        }
    }
}

/// Starts `learner` and returns it with the address and metrics address from its first line.
pub fn start_learner(args: &[&str], stderr: &Path) -> (Proc, String, String) {
    start_learner_env(args, &[], stderr)
}

/// [`start_learner`] with environment variables added (tokens).
pub fn start_learner_env(args: &[&str], env: &[(&str, &str)], stderr: &Path) -> (Proc, String, String) {
    let s = launch_learner(args, env, stderr);
    (s.proc, s.url, s.metrics)
}

/// A started learner and what its first line says.
pub struct Started {
    pub proc: Proc,
    /// `http://ADDR` of its gRPC services.
    pub url: String,
    pub metrics: String,
    /// host:port of its dashboard, or "off".
    pub dashboard: String,
}

/// Starts `learner` (with `env` added) and reads its first line.
pub fn launch_learner(args: &[&str], env: &[(&str, &str)], stderr: &Path) -> Started {
    let log = std::fs::File::create(stderr).expect("log file");
    let mut p = Proc::spawn(
        "learner",
        Command::new(bin("learner")).args(args).envs(env.iter().copied()).stdout(Stdio::piped()).stderr(log),
    )
    .logging_to(stderr);
    let mut line = String::new();
    let mut out = BufReader::new(p.child.stdout.take().expect("stdout"));
    out.read_line(&mut line).expect("first line");
    // The rest (the final summary line) goes to a file next to the log; a closed pipe would
    // make the learner's last print fail.
    let rest = stderr.with_extension("out");
    std::thread::spawn(move || {
        if let Ok(mut f) = std::fs::File::create(rest) {
            let _ = std::io::copy(&mut out, &mut f);
        }
    });
    // "learner listening on ADDR (metrics ADDR, dashboard URL, run dir DIR)"
    let words: Vec<&str> = line.split_whitespace().collect();
    assert!(
        words.len() > 7 && words[1] == "listening" && words[6] == "dashboard",
        "unexpected first line {line:?}; see {}",
        stderr.display()
    );
    let addr = words[3].to_string();
    let metrics = words[5].trim_end_matches(',').to_string();
    let dashboard =
        words[7].trim_end_matches(',').trim_start_matches("http://").trim_end_matches('/').to_string();
    Started { proc: p, url: format!("http://{addr}"), metrics, dashboard }
}

/// Polls `cond` until it holds, at most `timeout` (the deadline, not a sleep, decides).
pub fn wait_until(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) {
    let end = Instant::now() + timeout;
    while !cond() {
        assert!(Instant::now() < end, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// `learner` arguments of a test run: its config, its run folder, a free port.
pub fn run_args<'a>(cfg: &'a Path, run: &'a Path) -> Vec<&'a str> {
    let s = |p: &'a Path| p.to_str().expect("a UTF-8 temporary path");
    vec!["--config", s(cfg), "--run-dir", s(run), "--addr", "127.0.0.1:0"]
}

/// A TCP proxy on loopback that can be made to stop forwarding, as a network partition does:
/// while stalled, connections stay open and bytes wait (nothing is refused, nothing reset),
/// and new connections are accepted but go nowhere; when it heals, what waited goes through.
pub struct StallProxy {
    pub addr: std::net::SocketAddr,
    stalled: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl StallProxy {
    /// Forwards every connection to `target`.
    pub fn start(target: std::net::SocketAddr) -> Self {
        use std::sync::atomic::AtomicBool;
        use std::sync::Arc;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("proxy port");
        let addr = listener.local_addr().expect("proxy address");
        let stalled = Arc::new(AtomicBool::new(false));
        let s = stalled.clone();
        std::thread::spawn(move || {
            for client in listener.incoming().flatten() {
                let Ok(server) = std::net::TcpStream::connect(target) else { continue };
                for (from, to) in [(&client, &server), (&server, &client)] {
                    let (mut from, mut to, s) =
                        (from.try_clone().expect("clone"), to.try_clone().expect("clone"), s.clone());
                    std::thread::spawn(move || forward(&mut from, &mut to, &s));
                }
            }
        });
        Self { addr, stalled }
    }

    /// Stops (true) or resumes (false) forwarding.
    pub fn stall(&self, on: bool) {
        self.stalled.store(on, std::sync::atomic::Ordering::SeqCst);
    }
}

/// Copies `from` to `to`, holding each chunk while the proxy is stalled.
fn forward(
    from: &mut std::net::TcpStream,
    to: &mut std::net::TcpStream,
    stalled: &std::sync::atomic::AtomicBool,
) {
    use std::io::{Read, Write};
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        // The proxy's own pacing, not a test's synchronization: a stalled link holds data.
        while stalled.load(std::sync::atomic::Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(10));
        }
        if to.write_all(&buf[..n]).is_err() {
            break;
        }
    }
    let _ = to.shutdown(std::net::Shutdown::Write);
}

/// A small, fast test config (64-unit networks, no scheduled checkpoints) in `dir`, with a
/// shared-memory service name of its own (`name`).
pub fn write_config(dir: &Path, name: &str) -> std::path::PathBuf {
    let cfg = dir.join("run.toml");
    std::fs::write(
        &cfg,
        format!(
            r#"
[sac]
hidden = [64, 64]
batch_size = 64
[icm]
hidden = [64, 64]
[replay]
capacity = 200000
min_size_to_sample = 400
shm_service = "tgpo/test/{}/{name}"
[training]
weights_every = 10
metrics_addr = "127.0.0.1:0"
checkpoint_every_s = 0.0
"#,
            std::process::id()
        ),
    )
    .unwrap();
    cfg
}

/// An actor process (`--transport` `transport`) logging to `log`.
pub fn actor(url: &str, transport: &str, log: &Path) -> Proc {
    let f = std::fs::File::create(log).unwrap();
    Proc::spawn(
        "actor",
        Command::new(bin("actor"))
            .args(["--learner-addr", url, "--transport", transport])
            .stdout(Stdio::null())
            .stderr(f),
    )
    .logging_to(log)
}

/// A gRPC client of the learner.
pub struct Client {
    pub rt: tokio::runtime::Runtime,
    pub learner: LearnerClient<Channel>,
    pub channel: Channel,
}

impl Client {
    pub fn connect(url: &str) -> Self {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
        let channel = rt.block_on(Channel::from_shared(url.to_string()).unwrap().connect()).unwrap();
        let learner = LearnerClient::new(channel.clone()).max_decoding_message_size(1 << 30);
        Self { rt, learner, channel }
    }

    pub fn status(&mut self) -> pb::LearnerStatus {
        self.rt.block_on(self.learner.status(pb::LearnerStatusRequest {})).unwrap().into_inner()
    }

    pub fn hello(&mut self) -> Result<pb::HelloReply, tonic::Status> {
        let req = pb::HelloRequest {
            layout: Some(tgpo_proto::layout()),
            hostname: "test".into(),
            ..Default::default()
        };
        self.rt.block_on(self.learner.hello(req)).map(|r| r.into_inner())
    }
}

/// The body of `GET /metrics` from `addr`.
pub fn http_get(addr: &str) -> String {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    out
}

/// A free loopback port (bound and released: a restarted server must come back on it).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}
