//! `actor export-onnx` writes graphs that another runtime computes as tgpo does: onnxruntime
//! (Python, `tests/python/onnx_check.py`) on 1,000 observations per phase matches the Rust
//! policy's mean action within 1e-5, and `jump.json` replays the Rust jump.

use std::process::Command;

use rand::{Rng, SeedableRng};
use tgpo_proto::policy::PolicySet;
use tgpo_proto::spaces::{Observation, Phase};
use tgpo_tests::bin;

#[test]
#[ignore = "slow tier: needs Python's onnxruntime (tests/setup.sh)"]
fn onnxruntime_matches_the_rust_policy_on_a_thousand_observations() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let check = Command::new("python3").args(["-c", "import onnxruntime, numpy"]).output();
    assert!(
        check.is_ok_and(|o| o.status.success()),
        "this test needs Python's onnxruntime: python3 -m pip install -r tests/python/requirements.txt"
    );
    let dir = tempfile::tempdir().unwrap();
    let policy = root.join("assets/policies/default.safetensors");
    let out = dir.path().join("onnx");
    let run = Command::new(bin("actor"))
        .arg("export-onnx")
        .arg("--checkpoint")
        .arg(&policy)
        .arg("--config")
        .arg(root.join("assets/configs/default.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let policies = PolicySet::from_blob(&std::fs::read(&policy).unwrap()).unwrap();

    // Observations spread over what a jump sees: the shipped jump's own, and random ones
    // around them up to twice their spread.
    let jump: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(out.join("jump.json")).unwrap()).unwrap();
    assert!(jump.len() > 50, "a whole jump: {} steps", jump.len());
    let row = |v: &serde_json::Value| -> [f32; 17] {
        std::array::from_fn(|i| v["obs"][i].as_f64().unwrap() as f32)
    };
    let seen: Vec<[f32; 17]> = jump.iter().map(row).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut cases = serde_json::Map::new();
    for phase in Phase::ALL {
        let net = policies.get(phase);
        let (mut obs, mut act) = (Vec::new(), Vec::new());
        for k in 0..1000 {
            let base = seen[k % seen.len()];
            let o: [f32; 17] = std::array::from_fn(|i| {
                let spread = 2.0 / Observation::SCALE[i];
                base[i] + if k < seen.len() { 0.0 } else { rng.random_range(-spread..spread) * 0.5 }
            });
            let scaled: [f32; 17] = std::array::from_fn(|i| o[i] * Observation::SCALE[i]);
            act.push(net.mean_action(&scaled).to_vec());
            obs.push(o.to_vec());
        }
        cases.insert(phase.name().into(), serde_json::json!({ "obs": obs, "action": act }));
    }
    let cases_path = dir.path().join("cases.json");
    std::fs::write(&cases_path, serde_json::Value::Object(cases).to_string()).unwrap();
    let py = Command::new("python3")
        .arg(root.join("tests/python/onnx_check.py"))
        .arg(&out)
        .arg(&cases_path)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let r: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    eprintln!("{r}");
    for phase in Phase::ALL {
        let p = &r[phase.name()];
        assert_eq!(p["shape"], serde_json::json!([1000, 12]), "{r}");
        let diff = p["max_abs_diff"].as_f64().unwrap();
        assert!(diff <= 1e-5, "{}: onnxruntime differs by {diff:e}", phase.name());
    }

    // jump.json is the Rust policy's jump: its actions are the mean actions of its observations,
    // and both phases act in it.
    for s in &jump {
        let phase = if s["phase"] == "take_off" { Phase::TakeOff } else { Phase::FlightLanding };
        let o = row(s);
        let scaled: [f32; 17] = std::array::from_fn(|i| o[i] * Observation::SCALE[i]);
        let a = policies.get(phase).mean_action(&scaled);
        for (i, ai) in a.iter().enumerate() {
            assert_eq!(*ai as f64, s["action"][i].as_f64().unwrap() as f32 as f64);
        }
    }
    assert!(jump.iter().any(|s| s["phase"] == "flight_landing") && jump[0]["phase"] == "take_off");
    let iface: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("policy.json")).unwrap()).unwrap();
    assert_eq!(iface["action"]["mapping"], "stance", "{iface}");
    assert_eq!(iface["observation"]["names"][4], "pitch");
}
