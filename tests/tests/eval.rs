//! `actor eval` on a policy file: Table 3 (Markdown and JSON) and the figures, deterministic
//! for a seed. (Whether a trained policy jumps is checked with the shipped policy, issue 6.)

use std::process::Command;

use tgpo_tests::bin;

#[test]
fn eval_writes_table_3_and_figures_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tgpo_proto::config::Config::default();
    let agent = tgpo_learner::agent::Agent::new(&cfg, 5).unwrap();
    let policy = dir.path().join("policy.safetensors");
    std::fs::write(&policy, tgpo_learner::checkpoint::policy_blob(&agent, 7, 0, "").unwrap()).unwrap();
    let run = |out: &str| {
        let o = Command::new(bin("actor"))
            .args(["eval", "--checkpoint", policy.to_str().unwrap(), "--jumps", "3", "--seed", "11", "--out"])
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let line: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(line["jumps"], 3);
        assert_eq!(line["policy_version"], 7);
        std::fs::read_to_string(dir.path().join(out).join("table.json")).unwrap()
    };
    let a = run("a");
    let t: serde_json::Value = serde_json::from_str(&a).unwrap();
    for k in ["mean_displacement_m", "mean_height_m", "success_rate"] {
        assert!(t[k].is_number(), "{k} in {t}");
    }
    assert_eq!(t["jumps"].as_array().unwrap().len(), 3);
    assert_eq!(t["jumps"][1]["seed"], 12);
    for f in ["table.md", "com.svg", "pitch.svg", "frames.svg"] {
        let text = std::fs::read_to_string(dir.path().join("a").join(f)).unwrap();
        assert!(text.len() > 200, "{f}");
    }
    let md = std::fs::read_to_string(dir.path().join("a/table.md")).unwrap();
    assert!(
        md.contains("| jump | seed | displacement x_i (m) | height z_i (m)") && md.contains("mean ± sd"),
        "{md}"
    );
    assert_eq!(run("b"), a, "same policy, same seeds: same jumps");
    // A file that is not a policy is an error naming it.
    std::fs::write(dir.path().join("junk.safetensors"), b"junk").unwrap();
    let o = Command::new(bin("actor"))
        .args(["eval", "--checkpoint"])
        .arg(dir.path().join("junk.safetensors"))
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("junk.safetensors"));
}
