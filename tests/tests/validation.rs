//! The evaluator's cadence: with `training.validate_every_episodes` it validates each time the
//! run has trained that many more episodes, not by the wall-clock (docs/METHOD.md §7).

use std::time::Duration;

use tgpo_tests::{launch_learner, run_args, write_config};

#[test]
fn the_evaluator_validates_by_training_episodes_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "cadence");
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    // By the clock (every 10⁶ s) the run would be validated once, when it ends; by episodes,
    // once per 100 and the last one.
    text.push_str(
        "validate_every_s = 1e6\nvalidate_every_episodes = 100\nvalidate_jumps = 2\nvalidate_perturbed_jumps = 0\n",
    );
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let mut args = run_args(&cfg, &run);
    args.extend(["--local-actors", "2", "--max-episodes", "300"]);
    let mut s = launch_learner(&args, &[], &dir.path().join("learner.log"));
    assert!(s.proc.wait(Duration::from_secs(300)).success(), "the run ends at its budget");

    let text = std::fs::read_to_string(run.join("validation.csv")).unwrap();
    let col = |name: &str| text.lines().next().unwrap().split(',').position(|c| c == name).unwrap();
    let e = col("episodes");
    let rows: Vec<u64> =
        text.lines().skip(1).map(|l| l.split(',').nth(e).unwrap().parse().unwrap()).collect();
    assert!((3..=4).contains(&rows.len()), "one validation per 100 episodes and the last: {rows:?}");
    assert!(rows[0] >= 100, "none before the run's 100th episode: {rows:?}");
    // The last validation, when the run ends, may come at the count of the one before it.
    assert!(rows.windows(2).all(|w| w[0] <= w[1]), "{rows:?}");
    assert!(
        rows[..rows.len() - 1].windows(2).all(|w| w[1] >= w[0] + 50),
        "about 100 episodes apart: {rows:?}"
    );
}
