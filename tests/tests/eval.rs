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

/// Mean column of the trunk's bluish pixels (timeline excluded) in an RGBA frame.
fn trunk_column(rgba: &[u8], width: usize, height: usize) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..height - 20 {
        for x in 0..width {
            let p = &rgba[4 * (y * width + x)..4 * (y * width + x) + 3];
            let (r, b) = (p[0] as i32, p[2] as i32);
            if b > r + 20 && r < 120 {
                sum += x as f64;
                n += 1;
            }
        }
    }
    assert!(n > 500, "the trunk is drawn: {n} pixels");
    sum / n as f64
}

#[test]
fn eval_gif_animates_the_jump_forward() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let o = Command::new(bin("actor"))
        .args(["eval", "--checkpoint"])
        .arg(root.join("assets/policies/default.safetensors"))
        .args(["--jumps", "1", "--gif", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(std::fs::File::open(dir.path().join("jump.gif")).unwrap()).unwrap();
    let (w, h) = (dec.width() as usize, dec.height() as usize);
    let mut frames = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        assert_eq!((f.width as usize, f.height as usize), (w, h), "whole frames");
        frames.push(f.buffer.to_vec());
    }
    assert!(frames.len() >= 30, "{} frames", frames.len());
    // The shipped policy jumps ~0.44 m forward: the trunk moves right across the picture
    // (0.876 px of screen x per m of forward motion, at 230 px/m: ~90 px).
    let (first, last) = (trunk_column(&frames[0], w, h), trunk_column(&frames[frames.len() - 1], w, h));
    assert!(last > first + 60.0, "trunk at column {first:.0}, then {last:.0}");
    let png = std::fs::read(dir.path().join("jump.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}
