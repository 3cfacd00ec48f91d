//! Helpers for the cross-process tests: the workspace's binaries, processes that are killed
//! when a test ends, and waiting on conditions with a deadline.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A binary of this workspace, built by the same `cargo test` (next to the test executable).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>/deps");
    let p = dir.join(name);
    assert!(p.exists(), "{} not built: run `cargo test --workspace` (or build -p tgpo-{name})", p.display());
    p
}

/// A child process that is killed when dropped.
pub struct Proc {
    pub child: Child,
    pub name: String,
}

impl Proc {
    pub fn spawn(name: &str, cmd: &mut Command) -> Self {
        let child = cmd.spawn().unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Self { child, name: name.into() }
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
    }
}

/// Starts `learner` and returns it with the address and metrics address from its first line.
pub fn start_learner(args: &[&str], stderr: &Path) -> (Proc, String, String) {
    let log = std::fs::File::create(stderr).expect("log file");
    let mut p =
        Proc::spawn("learner", Command::new(bin("learner")).args(args).stdout(Stdio::piped()).stderr(log));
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
    // "learner listening on ADDR (metrics ADDR, run dir DIR)"
    let words: Vec<&str> = line.split_whitespace().collect();
    assert!(
        words.len() > 5 && words[1] == "listening",
        "unexpected first line {line:?}; see {}",
        stderr.display()
    );
    let addr = words[3].to_string();
    let metrics = words[5].trim_end_matches(',').to_string();
    (p, format!("http://{addr}"), metrics)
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
