//! A status query from a client that is not ours: Python grpcio with stubs generated from the
//! `.proto` files at test time (`tests/python/status.py`, as README.md documents it).

use std::process::Command;
use std::time::Duration;

use tgpo_tests::start_learner;

#[test]
#[ignore = "slow tier: needs Python's grpcio (tests/setup.sh)"]
fn python_grpcio_reads_status_and_health() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let check = Command::new("python3").args(["-c", "import grpc, grpc_tools, grpc_health"]).output();
    assert!(
        check.is_ok_and(|o| o.status.success()),
        "this test needs Python's grpcio: python3 -m pip install -r tests/python/requirements.txt"
    );
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("run.toml");
    let service = format!("tgpo/test/{}/python", std::process::id());
    std::fs::write(&cfg, format!("[replay]\nshm_service = \"{service}\"\n[training]\nmetrics_addr = \"\"\n"))
        .unwrap();
    let run = dir.path().join("run");
    let args = tgpo_tests::run_args(&cfg, &run);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let addr = url.trim_start_matches("http://");
    let out = Command::new("python3").arg(root.join("tests/python/status.py")).arg(addr).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["health"]["tgpo.v1.Learner"], "SERVING", "{v}");
    assert_eq!(v["health"]["tgpo.v1.Replay"], "SERVING", "{v}");
    assert_eq!(v["status"]["runDir"], run.to_str().unwrap(), "{v}");
    let tables = v["status"]["replay"]["tables"].as_array().unwrap();
    let names: Vec<&str> = tables.iter().map(|t| t["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["take_off", "flight_landing"]);
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
}
