//! `actor eval` on a policy file: Table 3 (Markdown and JSON) and the figures, deterministic
//! for a seed. (Whether a trained policy jumps is checked with the shipped policy, issue 6.)

use std::process::Command;

use tgpo_tests::bin;

#[test]
fn eval_writes_table_3_and_figures_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tgpo_proto::config::Config::default();
    let agent = tgpo_learner::algo::agent::Agent::new(&cfg, 5).unwrap();
    let policy = dir.path().join("policy.safetensors");
    std::fs::write(&policy, tgpo_learner::algo::checkpoint::policy_blob(&agent, 7, 0, "").unwrap()).unwrap();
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
    // The shipped policy jumps ~0.56 m forward: the trunk moves right across the picture
    // (0.876 px of screen x per m of forward motion, at 230 px/m: ~110 px).
    let (first, last) = (trunk_column(&frames[0], w, h), trunk_column(&frames[frames.len() - 1], w, h));
    assert!(last > first + 60.0, "trunk at column {first:.0}, then {last:.0}");
    let png = std::fs::read(dir.path().join("jump.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn eval_commands_a_target_or_a_grid_of_them() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let targets = root.join("assets/configs/targets.toml");
    let cfg = tgpo_proto::config::Config::load(&targets).unwrap();
    let agent = tgpo_learner::algo::agent::Agent::new(&cfg, 5).unwrap();
    let policy = dir.path().join("policy.safetensors");
    std::fs::write(&policy, tgpo_learner::algo::checkpoint::policy_blob(&agent, 3, 0, "").unwrap()).unwrap();
    let eval = |args: &[&str]| {
        let o = Command::new(bin("actor"))
            .args(["eval", "--checkpoint", policy.to_str().unwrap(), "--config", targets.to_str().unwrap()])
            .args(args)
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        (o.status.success(), serde_json::from_slice::<serde_json::Value>(&o.stdout).ok(), o.stderr)
    };
    // One target: every jump is aimed at it.
    let out = dir.path().join("one");
    let (ok, _, err) = eval(&["--target", "0.25,0.3", "--jumps", "2", "--out", out.to_str().unwrap()]);
    assert!(ok, "{}", String::from_utf8_lossy(&err));
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    for j in t["jumps"].as_array().unwrap() {
        let p: Vec<f64> = j["target"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!((p[0] - 0.25).abs() < 1e-6 && (p[1] - 0.3).abs() < 1e-6, "{j}");
    }
    // A 2 × 2 grid: the corners of the configured range, one jump each.
    let out = dir.path().join("grid");
    let (ok, line, err) = eval(&["--grid", "2", "--jumps", "1", "--out", out.to_str().unwrap()]);
    assert!(ok, "{}", String::from_utf8_lossy(&err));
    let line = line.expect("a JSON line");
    assert_eq!(line["targets"], 4);
    let g: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("grid.json")).unwrap()).unwrap();
    assert_eq!(g["target_conditioned"], true);
    let cells = g["targets"].as_array().unwrap();
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let corners: Vec<(f64, f64)> = cells.iter().map(|c| (f(&c["x_d"]), f(&c["z_d"]))).collect();
    for want in [(0.10, 0.15), (0.10, 0.40), (0.50, 0.15), (0.50, 0.40)] {
        assert!(
            corners.iter().any(|c| (c.0 - want.0).abs() < 1e-6 && (c.1 - want.1).abs() < 1e-6),
            "{corners:?}"
        );
    }
    let mut sum = (0.0, 0.0);
    for c in cells {
        // One jump per target: its error is |x_i − x_d|, |z_i − z_d|.
        assert!((f(&c["mean_abs_error_x_m"]) - (f(&c["mean_x_i"]) - f(&c["x_d"])).abs()).abs() < 1e-5, "{c}");
        assert!((f(&c["mean_abs_error_z_m"]) - (f(&c["mean_z_i"]) - f(&c["z_d"])).abs()).abs() < 1e-5, "{c}");
        sum = (sum.0 + f(&c["mean_abs_error_x_m"]), sum.1 + f(&c["mean_abs_error_z_m"]));
    }
    assert!((f(&g["mean_abs_error_x_m"]) - sum.0 / 4.0).abs() < 1e-5);
    assert!((f(&line["mean_abs_error_z_m"]) - sum.1 / 4.0).abs() < 1e-5);
    for file in ["grid.md", "grid.svg"] {
        assert!(std::fs::read_to_string(out.join(file)).unwrap().len() > 300, "{file}");
    }
    // A target outside the bounds, or a range where one point is wanted, is refused by name.
    let (ok, _, err) = eval(&["--target", "3.0,0.3", "--jumps", "1"]);
    assert!(!ok && String::from_utf8_lossy(&err).contains("task.x_d"), "{}", String::from_utf8_lossy(&err));
    let (ok, _, err) = eval(&["--target", "0.1:0.3,0.3"]);
    assert!(
        !ok && String::from_utf8_lossy(&err).contains("not a range"),
        "{}",
        String::from_utf8_lossy(&err)
    );
}
