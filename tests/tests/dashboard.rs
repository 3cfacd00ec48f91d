//! The live dashboard (`[training] web_addr`) in a real browser: headless Chromium loads the
//! page against a training learner, and the rendered page shows live figures that change and a
//! player with the jump's frames (`tests/python/browser_check.py`). Its data needs the token
//! when the services do.

use std::io::{Read, Write};
use std::process::Command;
use std::time::Duration;

use tgpo_tests::{launch_learner, write_config};

/// The status code and body of `GET path` from `addr` (host:port).
fn get(addr: &str, path: &str) -> (u16, String) {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    let code = out.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = out.split_once("\r\n\r\n").map_or(String::new(), |(_, b)| b.to_string());
    (code, body)
}

fn start(dir: &std::path::Path, env: &[(&str, &str)]) -> (tgpo_tests::Proc, String) {
    let cfg = write_config(dir, "dashboard");
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    // The evaluator validates every second, with few jumps: it sends the player's jump.
    text.push_str(
        "web_addr = \"127.0.0.1:0\"\nvalidate_every_s = 1.0\nvalidate_jumps = 2\nvalidate_perturbed_jumps = 0\n",
    );
    std::fs::write(&cfg, text).unwrap();
    let run = dir.join("run");
    let mut args = tgpo_tests::run_args(&cfg, &run);
    args.extend(["--local-actors", "1"]);
    let s = launch_learner(&args, env, &dir.join("learner.log"));
    assert_ne!(s.dashboard, "off", "the learner serves its dashboard");
    (s.proc, s.dashboard)
}

#[test]
#[ignore = "slow tier: needs Chromium and Python's websocket-client (tests/setup.sh)"]
fn chromium_shows_live_figures_and_the_jump() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let check = Command::new("python3").args(["-c", "import websocket"]).output();
    assert!(
        check.is_ok_and(|o| o.status.success()),
        "this test needs Python's websocket-client: python3 -m pip install -r tests/python/requirements.txt"
    );
    assert!(
        Command::new("sh").args(["-c", "command -v chromium"]).output().is_ok_and(|o| o.status.success()),
        "this test needs Chromium: apt-get install chromium (.ci/run installs it)"
    );
    let dir = tempfile::tempdir().unwrap();
    let (_learner, addr) = start(dir.path(), &[]);
    let (code, body) = get(&addr, "/api/status");
    assert_eq!(code, 200, "{body}");
    let s: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert!(s["updates"].is_u64() && s["jumps"]["lift_off_rate"].is_number(), "{s}");

    let shot = dir.path().join("dashboard.png");
    let out = Command::new("python3")
        .arg(root.join("tests/python/browser_check.py"))
        .arg(format!("http://{addr}/"))
        .arg(&shot)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{r}");
    assert_eq!(r["errors"], serde_json::json!([]), "the page's script failed: {r}");
    let (first, second) = (&r["first"], &r["second"]);
    assert!(first["frames"].as_u64().unwrap() > 20, "the player has a jump's frames: {r}");
    assert_ne!(first["updates"], second["updates"], "live figures change: {r}");
    assert_ne!(first["frame"], second["frame"], "the player plays: {r}");
    assert!(second["actors"].as_u64().unwrap() >= 1, "the actors table: {r}");
    assert_eq!(second["conn"], "live", "{r}");
    let png = std::fs::read(&shot).unwrap();
    assert!(png.len() > 10_000 && &png[1..4] == b"PNG", "a screenshot");
}

#[test]
fn the_dashboards_data_needs_the_token_when_the_services_do() {
    let dir = tempfile::tempdir().unwrap();
    let token = "dashboard-test-token-0123456789abcdef";
    let (_learner, addr) = start(dir.path(), &[("TGPO_TOKEN", token)]);
    assert_eq!(get(&addr, "/").0, 200, "the page itself is open");
    let (code, body) = get(&addr, "/api/status");
    assert_eq!(code, 401, "{body}");
    assert_eq!(get(&addr, "/api/status?token=wrong").0, 401);
    let (code, body) = get(&addr, &format!("/api/status?token={token}"));
    assert_eq!(code, 200, "{body}");
    assert!(body.contains("\"updates\""), "{body}");
}

#[test]
fn the_dashboard_serves_the_evaluators_jump_of_the_newest_and_the_best_policy() {
    let dir = tempfile::tempdir().unwrap();
    let (_learner, addr) = start(dir.path(), &[]);
    let status = || -> serde_json::Value { serde_json::from_str(&get(&addr, "/api/status").1).unwrap() };
    tgpo_tests::wait_until("a validated jump", Duration::from_secs(120), || {
        status()["jump_version"].as_u64().is_some_and(|v| v > 0)
    });
    let version = status()["jump_version"].as_u64().unwrap();
    let (code, body) = get(&addr, "/api/jump?policy=newest");
    assert_eq!(code, 200, "{body}");
    let j: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert!(j["version"].as_u64().unwrap() >= version, "the newest validated version: {}", j["version"]);
    assert_eq!(j["solids"].as_array().unwrap().len(), 17, "the robot's colliders");
    assert!(j["frames"].as_array().unwrap().len() > 20, "a jump's frames");
    // The first validation is the best so far: its jump lands in the run folder.
    tgpo_tests::wait_until("the best policy's jump", Duration::from_secs(60), || {
        dir.path().join("run/checkpoints/best_jump.json").exists()
    });
    // The best policy's own jump (a newer best may land between the two reads: read again).
    tgpo_tests::wait_until("the best jump of the best policy", Duration::from_secs(60), || {
        let (code, body) = get(&addr, "/api/jump?policy=best");
        let best: serde_json::Value = serde_json::from_str(&body).unwrap_or_default();
        code == 200 && best["version"] == status()["best"]["policy_version"]
    });
}

#[test]
fn actor_view_serves_the_player_for_a_saved_policy() {
    use std::io::BufRead;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let mut p = tgpo_tests::Proc::spawn(
        "actor",
        Command::new(tgpo_tests::bin("actor"))
            .args(["view", "--addr", "127.0.0.1:0", "--checkpoint"])
            .arg(root.join("assets/policies/default.safetensors"))
            .stdout(std::process::Stdio::piped()),
    );
    let mut line = String::new();
    std::io::BufReader::new(p.child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    // "actor view on http://HOST:PORT/ (CHECKPOINT)"
    let addr = line
        .split_whitespace()
        .nth(3)
        .unwrap()
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_string();
    let (code, page) = get(&addr, "/");
    assert!(code == 200 && page.contains("id=\"player\""), "{code} {page}");
    let (code, body) = get(&addr, "/api/status");
    assert_eq!(code, 200);
    assert!(body.contains("\"mode\":\"view\""), "{body}");
    let (code, body) = get(&addr, "/api/jump?seed=1000001");
    assert_eq!(code, 200, "{body}");
    let j: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(j["seed"], 1_000_001);
    assert_eq!(j["solids"].as_array().unwrap().len(), 17, "the robot's colliders");
    let frames = j["frames"].as_array().unwrap();
    assert!(frames.len() > 50, "{} frames", frames.len());
    // The trunk moves forward through the jump (the shipped policy jumps ~0.56 m).
    let trunk = j["solids"].as_array().unwrap().iter().position(|s| s["part"] == "trunk").unwrap();
    let x = |f: &serde_json::Value| f["poses"][trunk][0].as_f64().unwrap();
    assert!(
        x(&frames[frames.len() - 1]) - x(&frames[0]) > 0.25,
        "{} → {}",
        x(&frames[0]),
        x(&frames[frames.len() - 1])
    );
    assert!(j["jump"]["success"].is_boolean(), "{}", j["jump"]);
}
