//! The run folder on an operator's bad day: a second learner on a folder in use, a start that
//! fails (an address in use, a bad token), a resume that cannot load its checkpoint or has lost
//! its run.json. Each is refused in one line and leaves the folder as it was.

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use tgpo_proto::run_paths::RunPaths;
use tgpo_tests::{bin, run_args, start_learner, write_config, Client};

/// The learner with `args` (no dashboard unless they name one): whether it succeeded, its log.
fn learner(args: &[&str], env: &[(&str, &str)]) -> (bool, String) {
    let web: &[&str] = if args.contains(&"--web-addr") { &[] } else { &["--web-addr", ""] };
    let out: Output =
        Command::new(bin("learner")).args(args).args(web).envs(env.iter().copied()).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Every file of a folder with its bytes (the lock file aside).
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_file() && e.file_name() != "learner.lock")
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect();
    out.sort();
    out
}

#[test]
fn a_second_learner_on_a_folder_in_use_is_refused_and_the_first_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "locked");
    let run = dir.path().join("run");
    let mut args = run_args(&cfg, &run);
    args.extend(["--web-addr", ""]);
    let (mut first, url, _) = start_learner(&args, &dir.path().join("first.log"));
    let held = format!("run folder {} is in use: another learner (pid {})", run.display(), first.pid());
    for mode in [None, Some("--resume"), Some("--resume-or-start")] {
        let mut a = run_args(&cfg, &run);
        a.extend(mode);
        let (ok, err) = learner(&a, &[]);
        assert!(!ok && err.contains(&held), "{mode:?}: {err}");
    }
    assert!(first.child.try_wait().unwrap().is_none(), "the first learner goes on");
    assert_eq!(Client::connect(&url).status().incarnation, 1);
    first.signal("-TERM");
    assert!(first.wait(Duration::from_secs(60)).success());
}

#[test]
fn a_start_that_fails_before_serving_leaves_the_folder_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "failed");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().to_string();
    // A new folder: removed again.
    let run = dir.path().join("new");
    let mut a = run_args(&cfg, &run);
    a.extend(["--metrics-addr", &port]);
    let (ok, err) = learner(&a, &[]);
    assert!(!ok && err.contains("metrics_addr"), "{err}");
    assert!(!run.exists(), "the folder this start made is gone");
    // A folder that was there, empty: still empty, so that a new run takes it.
    let run = dir.path().join("empty");
    std::fs::create_dir_all(&run).unwrap();
    let mut a = run_args(&cfg, &run);
    a[5] = &port; // --addr
    let (ok, err) = learner(&a, &[]);
    assert!(!ok && err.contains("binding [training] addr"), "{err}");
    let (ok, err) = learner(&run_args(&cfg, &run), &[("TGPO_TOKEN", "short")]);
    assert!(!ok && err.contains("token"), "{err}");
    // A dashboard off loopback without --insecure (bound only after the servers start).
    let mut a = run_args(&cfg, &run);
    a.extend(["--web-addr", "0.0.0.0:0"]);
    let (ok, err) = learner(&a, &[]);
    assert!(!ok && err.contains("training.web_addr"), "{err}");
    assert_eq!(RunPaths::new(&run).first_entry(), None, "nothing written");
}

#[test]
fn a_resume_writes_nothing_before_its_checkpoint_loads_and_needs_its_run_json() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "resume");
    let run = dir.path().join("run");
    let mut args = run_args(&cfg, &run);
    args.extend(["--web-addr", ""]);
    let (mut l, _, _) = start_learner(&args, &dir.path().join("first.log"));
    l.signal("-TERM");
    assert!(l.wait(Duration::from_secs(60)).success(), "a checkpoint set at the end");
    let before = contents(&run);
    // Other network shapes: the checkpoint is refused, config.toml and run.json untouched.
    let other = dir.path().join("other.toml");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("hidden = [64, 64]\nbatch", "hidden = [32, 32]\nbatch");
    std::fs::write(&other, text).unwrap();
    let mut a = run_args(&other, &run);
    a.push("--resume");
    let (ok, err) = learner(&a, &[]);
    assert!(!ok && err.contains("shape"), "{err}");
    assert_eq!(contents(&run), before, "nothing rewritten");
    // run.json lost: refused unless asked for a new run id.
    std::fs::remove_file(RunPaths::new(&run).run_record()).unwrap();
    let before = contents(&run);
    let mut a = run_args(&cfg, &run);
    a.push("--resume");
    let (ok, err) = learner(&a, &[]);
    assert!(!ok && err.contains("run.json is missing") && err.contains("--new-run-id"), "{err}");
    assert_eq!(contents(&run), before, "nothing written");
    a.extend(["--new-run-id", "--web-addr", ""]);
    let (mut l, url, _) = start_learner(&a, &dir.path().join("second.log"));
    assert_eq!(Client::connect(&url).status().incarnation, 1, "a new run id's first start");
    l.signal("-TERM");
    assert!(l.wait(Duration::from_secs(60)).success());
}
