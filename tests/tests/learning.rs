//! Learning, not only running: a short training run of the shipped default config (fixed seed,
//! the README's main command with a budget) must make the take-off reward and the jump height
//! clearly better than the untrained policy's, so that a change that breaks learning fails CI.
//!
//! The untrained policy is version 0 (uniform random actions: the actors' warm-up), whose
//! episodes open every run; the trained one is the run's best window of 100 episodes and the
//! best validated policy the learner kept (`checkpoints/best_policy.safetensors`), evaluated with mean
//! actions (`actor eval`) against the initial networks' policy. (The best, not the last: the
//! default config's learning is not monotone, docs/RESULTS.md.)

use std::process::Command;
use std::time::Duration;

use tgpo_learner::tools::plots::Log;
use tgpo_tests::{bin, start_learner};

/// Training episodes of the run (~2 minutes on 2 cores; the default config jumps after ~1,500).
const EPISODES: u64 = 2500;

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len().max(1) as f32
}

fn eval(policy: &std::path::Path, cfg: &std::path::Path, out: &std::path::Path) -> serde_json::Value {
    let o = Command::new(bin("actor"))
        .args(["eval", "--jumps", "20", "--checkpoint"])
        .arg(policy)
        .arg("--config")
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap()
}

#[test]
#[ignore = "slow tier (2,500 training episodes, ~2 min): cargo test --release --workspace -- --include-ignored"]
fn a_short_run_of_the_default_config_learns_to_jump() {
    let dir = tempfile::tempdir().unwrap();
    let default = tgpo_actor::config::resolve_asset(std::path::Path::new("assets/configs/default.toml"));
    let text = tgpo_learner::tools::ablate::variant_config(
        &std::fs::read_to_string(&default).unwrap(),
        &[
            ("replay", "shm_service", &format!("\"tgpo/test/{}/learning\"", std::process::id())),
            ("training", "metrics_addr", "\"127.0.0.1:0\""),
            ("training", "checkpoint_every_s", "0.0"),
        ],
        &default,
    )
    .unwrap();
    let cfg = dir.path().join("run.toml");
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let episodes = EPISODES.to_string();
    let mut args = tgpo_tests::run_args(&cfg, &run);
    args.extend(["--local-actors", "2", "--max-episodes", &episodes]);
    let (mut learner, _, _) = start_learner(&args, &dir.path().join("learner.log"));
    let status = learner.wait(Duration::from_secs(1200));
    assert!(status.success(), "learner: {status}; see {}", dir.path().join("learner.log").display());

    let e = Log::read(&run.join("episodes.csv")).unwrap();
    let (version, ret, z) =
        (e.col("policy_version").unwrap(), e.col("return_take_off").unwrap(), e.col("z_i").unwrap());
    let untrained: Vec<usize> = (0..e.rows).filter(|&i| version[i] == 0.0).collect();
    assert!(untrained.len() >= 20, "{} warm-up episodes", untrained.len());
    let pick = |v: &[f32], idx: &[usize]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let (r0, z0) = (mean(&pick(ret, &untrained)), mean(&pick(z, &untrained)));
    // The best window of 100 trained episodes.
    let best = |v: &[f32]| {
        let first = untrained.len();
        (first..e.rows.saturating_sub(100)).map(|i| mean(&v[i..i + 100])).fold(f32::MIN, f32::max)
    };
    let (r1, z1) = (best(ret), best(z));
    eprintln!("take-off return {r0:.2} -> {r1:.2}, jump height {z0:.3} -> {z1:.3} m (best 100 episodes)");
    assert!(r1 > r0 + 10.0, "take-off return: untrained {r0:.2}, best 100 trained episodes {r1:.2}");
    assert!(z1 > z0 + 0.08, "jump height: untrained {z0:.3} m, best 100 trained episodes {z1:.3} m");

    // The validation judge ran during training and kept the validated weights that its rule
    // ranks first over the whole log.
    let lcfg = tgpo_proto::config::Config::load(&cfg).unwrap();
    let v = Log::read(&run.join("validation.csv")).unwrap();
    assert!(v.rows >= 10, "{} validations", v.rows);
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoints/best.json")).unwrap()).unwrap();
    let pick = tgpo_learner::tools::validations::pick_from_log(
        &lcfg,
        &run.join("validation.csv"),
        lcfg.training.judge,
    )
    .unwrap()
    .expect("a validation to keep");
    assert_eq!(
        record["policy_version"].as_u64(),
        Some(pick.policy_version),
        "kept {record}, judge's pick {pick:?}"
    );
    let t = &lcfg.training;
    let jumps = (t.validate_jumps + t.validate_perturbed_jumps) as u64;
    assert!(record["validation"]["jumps"].as_u64() == Some(jumps), "{jumps} jumps: {record}");
    let apart = |kind: &str| record["validation"][kind]["jumps"].as_u64();
    let (n, d) = (t.validate_jumps as u64, t.validate_perturbed_jumps as u64);
    assert_eq!((apart("nominal"), apart("drawn")), (Some(n), (d > 0).then_some(d)), "{record}");

    // The best policy's mean actions against the initial networks' (what `actor eval` judges).
    let agent = tgpo_learner::algo::agent::Agent::new(&lcfg, 0).unwrap();
    let initial = dir.path().join("initial.safetensors");
    std::fs::write(&initial, tgpo_learner::algo::checkpoint::policy_blob(&agent, 0, 0, "").unwrap()).unwrap();
    let before = eval(&initial, &cfg, &dir.path().join("eval-initial"));
    let after =
        eval(&run.join("checkpoints/best_policy.safetensors"), &cfg, &dir.path().join("eval-trained"));
    let h = |v: &serde_json::Value| v["mean_height_m"].as_f64().unwrap();
    eprintln!("eval height {:.3} -> {:.3} m", h(&before), h(&after));
    assert!(
        h(&after) > h(&before) + 0.08,
        "eval height: initial {:.3} m, trained {:.3} m",
        h(&before),
        h(&after)
    );
}
