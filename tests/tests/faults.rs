//! Faults between processes on this host, as a cluster meets them (docs/DESIGN.md, "Faults"):
//! a learner killed with SIGKILL and resumed while its actors run on, and a network partition
//! between an actor and the learner (a proxy that stops forwarding).

use std::path::Path;
use std::time::{Duration, Instant};

use tgpo_proto::run_paths::RunPaths;
use tgpo_tests::{actor, free_port, start_learner, wait_until, write_config, Client, StallProxy};

/// `learner` arguments with a fixed address (a restarted learner comes back on it).
fn args_at<'a>(cfg: &'a Path, run: &'a Path, addr: &'a str) -> Vec<&'a str> {
    vec!["--config", cfg.to_str().unwrap(), "--run-dir", run.to_str().unwrap(), "--addr", addr]
}

/// The updates recorded in each complete checkpoint set of a run, newest first.
fn set_updates(run: &RunPaths) -> Vec<u64> {
    run.sets()
        .iter()
        .filter_map(|(_, s)| tgpo_learner::service::checkpoint_set::verify(s).ok())
        .map(|m| m.updates)
        .collect()
}

#[test]
fn a_killed_learner_resumes_from_its_newest_complete_set_and_running_actors_take_its_weights() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "kill-learner");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("checkpoint_every_s = 0.0", "checkpoint_every_s = 1.0");
    std::fs::write(&cfg, text + "validate_every_s = 0.0\n").unwrap();
    let run_root = dir.path().join("run");
    let run = RunPaths::new(&run_root);
    let addr = format!("127.0.0.1:{}", free_port());
    let args = args_at(&cfg, &run_root, &addr);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner-1.log"));
    let mut actors = [
        actor(&url, "grpc", &dir.path().join("actor-grpc.log")),
        actor(&url, "shm", &dir.path().join("actor-shm.log")),
    ];
    let mut c = Client::connect(&url);

    // Run until three sets are kept and both actors act with weights newer than the newest
    // set: resumed from the oldest, the learner's weights have a lower version than the actors
    // hold, by two sets' worth of updates (an actor switches weights between episodes only,
    // and episodes last over a second with the settle window: a narrower gap could pass
    // within one episode).
    let mut acting = 0;
    wait_until("three checkpoint sets and actors ahead of them", Duration::from_secs(180), || {
        let s = c.status();
        let sets = set_updates(&run);
        acting = s.actors.iter().map(|a| a.acting_version).min().unwrap_or(0);
        s.actors.len() == 2 && sets.len() >= 3 && acting > sets.iter().max().copied().unwrap_or(0) + 20
    });
    let ids: Vec<u32> = c.status().actors.iter().map(|a| a.actor_id).collect();
    learner.child.kill().unwrap(); // SIGKILL: no final checkpoint
    learner.wait(Duration::from_secs(10));

    // Every set but the oldest is torn (a disk that lost writes): resuming skips them.
    let sets = run.sets();
    assert!(sets.len() >= 3, "{sets:?}");
    for (_, s) in &sets[..sets.len() - 1] {
        std::fs::write(s.agent(), b"torn").unwrap();
    }
    let resumed_at = tgpo_learner::service::checkpoint_set::verify(&sets[sets.len() - 1].1).unwrap().updates;
    assert!(resumed_at < acting, "the actors hold version {acting}, the resumed set {resumed_at}");

    let mut args = args.clone();
    args.push("--resume");
    let t0 = Instant::now();
    let (mut learner, _, _) = start_learner(&args, &dir.path().join("learner-2.log"));
    let mut c = Client::connect(&url);
    let log = std::fs::read_to_string(dir.path().join("learner-2.log")).unwrap();
    assert!(log.contains("torn, skipped"), "{log}");
    // The actors never stopped: they reconnect and act with the resumed learner's weights,
    // whose version is below what they held. Each is seen doing so in some report: the resumed
    // learner may train past `acting` within a second or two, so the two need not be caught in
    // the same status.
    let mut seen = std::collections::BTreeSet::new();
    wait_until("the actors on the resumed learner's weights", Duration::from_secs(120), || {
        let s = c.status();
        if s.incarnation == 2 {
            seen.extend(
                s.actors
                    .iter()
                    .filter(|a| ids.contains(&a.actor_id))
                    .filter(|a| a.acting_version < acting && a.acting_version >= resumed_at)
                    .map(|a| a.actor_id),
            );
        }
        seen.len() == ids.len()
    });
    let s = c.status();
    wait_until("training again", Duration::from_secs(120), || c.status().updates >= s.updates + 30);
    eprintln!("learner SIGKILL → updates again: {:.1} s after the restart", t0.elapsed().as_secs_f64());
    for a in actors.iter_mut() {
        assert!(a.child.try_wait().unwrap().is_none(), "{} exited", a.name);
    }
    // No actor id is handed out twice: a new registration gets an id above every earlier one.
    let hello = c.hello().unwrap();
    assert!(ids.iter().all(|&id| hello.actor_id > id), "{} after {ids:?}", hello.actor_id);
    assert_eq!(hello.incarnation, 2);

    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
    for a in actors.iter_mut() {
        assert!(a.wait(Duration::from_secs(30)).success());
    }
    assert!(set_updates(&run).len() <= 3, "old sets removed");
}

#[test]
fn a_partitioned_actor_buffers_never_hangs_and_reconnects() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "partition");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let proxy = StallProxy::start(addr.parse().unwrap());
    // The actor reaches the learner and its embedded replay through the proxy only.
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "[training]\n",
        &format!(
            "[training]\nadvertise_url = \"http://{}\"\nactor_buffer_episodes = 8\nvalidate_every_s = 0.0\n",
            proxy.addr
        ),
    );
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let (mut learner, url, _) = start_learner(&args_at(&cfg, &run, &addr), &dir.path().join("learner.log"));
    let mut far = actor(&format!("http://{}", proxy.addr), "grpc", &dir.path().join("actor-far.log"));
    // The near actor is on the learner's host: shared memory, untouched by the partition.
    let mut near = actor(&url, "shm", &dir.path().join("actor-near.log"));
    let mut c = Client::connect(&url);
    let far_pid = far.pid();
    wait_until("both actors delivering", Duration::from_secs(120), || {
        let s = c.status();
        s.actors.len() == 2 && s.actors.iter().all(|a| a.transitions_acked > 0) && s.updates >= 30
    });
    let far_of = |s: &tgpo_proto::pb::LearnerStatus| s.actors.iter().find(|a| a.pid == far_pid).cloned();
    let before = far_of(&c.status()).unwrap();

    // 30 s of partition: the far actor is not heard from; the run goes on with the other.
    proxy.stall(true);
    let stall_started = Instant::now();
    let stalled_at = c.status().updates;
    wait_until("the far actor silent", Duration::from_secs(30), || {
        far_of(&c.status()).is_some_and(|a| a.seconds_since_heartbeat.is_some_and(|t| t > 5.0))
    });
    wait_until("training on without it", Duration::from_secs(60), || c.status().updates >= stalled_at + 30);
    // The fault's duration, not a wait for anything.
    std::thread::sleep(Duration::from_secs(30).saturating_sub(stall_started.elapsed()));
    proxy.stall(false);
    let healed = Instant::now();

    // Healed: the actor reports again within its call deadline and reconnection backoff,
    // delivers what it kept, and counts what its bounded buffer dropped.
    // 30 s of episodes cannot fit a buffer of 8: the rest are dropped, counted.
    let mut acked = 0;
    wait_until("the far actor back, delivering, and counting its drops", Duration::from_secs(60), || {
        far_of(&c.status()).is_some_and(|a| {
            let delivering = acked > 0 && a.transitions_acked > acked;
            acked = a.transitions_acked.max(acked);
            a.transitions_dropped > 0 && a.transitions_buffered == 0 && delivering
        })
    });
    eprintln!("partition healed → far actor delivering: {:.1} s", healed.elapsed().as_secs_f64());
    // Back after its heartbeat timeout, the actor is a new entry: the episodes it reports count
    // as its transitions stored from now on back them (docs/SECURITY.md "Identity").
    wait_until("the far actor's episodes counted again", Duration::from_secs(60), || {
        far_of(&c.status()).is_some_and(|a| a.episodes > 8)
    });
    let a = far_of(&c.status()).unwrap();
    assert!(a.acting_version > before.acting_version, "new weights after the partition: {a:?}");
    assert!(far.child.try_wait().unwrap().is_none() && near.child.try_wait().unwrap().is_none());
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
    assert!(far.wait(Duration::from_secs(40)).success());
    assert!(near.wait(Duration::from_secs(30)).success());
}
