//! A learner and actor processes on loopback: both transports, weights reaching every actor,
//! status, health, reflection and metrics, a killed actor and a new one, stop and resume.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use tgpo_proto::pb;
use tgpo_tests::{
    actor, bin, free_port, http_get, run_args, start_learner, wait_until, write_config, Client, Proc,
};

#[test]
fn learner_and_actors_train_survive_a_killed_actor_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "run");
    let run = dir.path().join("run");
    let args = run_args(&cfg, &run);
    let (mut learner, url, metrics) = start_learner(&args, &dir.path().join("learner.log"));
    let mut c = Client::connect(&url);
    let mut actors: Vec<Proc> = ["shm", "shm", "grpc"]
        .iter()
        .enumerate()
        .map(|(i, t)| actor(&url, t, &dir.path().join(format!("actor-{i}.log"))))
        .collect();

    // Training goes, transitions arrive over both transports, and every actor acts with
    // weights the learner published (acting version > 0).
    wait_until("training with three actors on new weights", Duration::from_secs(120), || {
        let s = c.status();
        let r = s.replay.clone().unwrap_or_default();
        s.updates >= 100
            && r.shm_inserted > 0
            && r.grpc_inserted > 0
            && s.actors.len() == 3
            && s.actors.iter().all(|a| a.acting_version > 0)
    });
    let s = c.status();
    assert!(s.episodes > 0 && s.env_steps > 0 && s.env_steps_per_s > 0.0, "{s:?}");
    let mut transports: Vec<&str> = s.actors.iter().map(|a| a.transport.as_str()).collect();
    transports.sort();
    assert_eq!(transports, ["grpc", "shm", "shm"]);

    // Health, reflection (what grpcurl uses) and Prometheus metrics.
    c.rt.block_on(async {
        let mut h = tonic_health::pb::health_client::HealthClient::new(c.channel.clone());
        for svc in ["", "tgpo.v1.Learner", "tgpo.v1.Replay"] {
            let r = h
                .check(tonic_health::pb::HealthCheckRequest { service: svc.into() })
                .await
                .unwrap()
                .into_inner();
            assert_eq!(r.status, 1, "{svc:?} serving");
        }
    });
    let services = list_services(&c);
    for svc in ["tgpo.v1.Learner", "tgpo.v1.Replay", "grpc.health.v1.Health"] {
        assert!(services.iter().any(|s| s == svc), "{svc} not in {services:?}");
    }
    let text = http_get(&metrics);
    assert!(text.contains("200 OK") && text.contains("# TYPE tgpo_updates counter"), "{text}");
    assert!(text.contains("\ntgpo_updates_total ") && text.contains("tgpo_build_info{version=\""), "{text}");
    assert!(text.contains("tgpo_replay_rows{table=\"take_off\"}"), "{text}");
    // `learner status` for people.
    let out = Command::new(bin("learner")).args(["status", "--addr", &url]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("updates") && text.contains("actor 2"), "{text}");

    // An actor dies: the run goes on; a new one joins and gets the current weights.
    actors[0].child.kill().unwrap(); // SIGKILL
    actors[0].wait(Duration::from_secs(5));
    let before = c.status().updates;
    actors.push(actor(&url, "grpc", &dir.path().join("actor-3.log")));
    wait_until("the run going on and the new actor acting", Duration::from_secs(120), || {
        let s = c.status();
        s.updates >= before + 50
            && s.actors.iter().any(|a| a.actor_id == 3 && a.acting_version > 0 && a.episodes > 0)
    });

    // SIGTERM: the learner tells actors to stop, checkpoints and exits.
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
    for a in actors.iter_mut().skip(1) {
        assert!(a.wait(Duration::from_secs(30)).success(), "actors end when the learner says so");
    }
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoints/latest/state.json")).unwrap())
            .unwrap();
    let updates = state["updates"].as_u64().unwrap();
    assert!(updates >= before + 50);
    for f in [
        "config.toml",
        "episodes.csv",
        "losses.csv",
        "checkpoints/latest/agent.safetensors",
        "checkpoints/latest/replay.ckpt",
    ] {
        assert!(run.join(f).exists(), "{f}");
    }
    let episodes_csv = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    assert!(episodes_csv.lines().count() > 10);

    // Resume: the step count, the weights and the replay contents are those of the checkpoint.
    // With `--max-updates` at the saved count the resumed learner trains no further: it loads,
    // serves, and saves again, so what it saves must be what it loaded.
    let saved = saved_rows(&run.join("checkpoints/latest/replay.ckpt"));
    let old = dir.path().join("agent-before.safetensors");
    std::fs::copy(run.join("checkpoints/latest/agent.safetensors"), &old).unwrap();
    let n = updates.to_string();
    let mut args = args.to_vec();
    args.extend(["--resume", "--max-updates", &n]);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner-2.log"));
    let mut c = Client::connect(&url);
    if let Ok(hello) = c.hello() {
        // Still up: actor ids go on from the saved counter.
        assert!(hello.actor_id >= 4, "actor ids are not reused after a resume: {}", hello.actor_id);
    }
    assert!(learner.wait(Duration::from_secs(60)).success());
    let summary: serde_json::Value =
        serde_json::from_str(std::fs::read_to_string(dir.path().join("learner-2.out")).unwrap().trim())
            .unwrap();
    assert_eq!(summary["updates"].as_u64(), Some(updates), "step count kept");
    assert_eq!(summary["policy_version"].as_u64(), Some(updates));
    let rows: Vec<u64> =
        summary["replay_rows"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(rows, saved, "replay contents restored");
    assert_eq!(saved_rows(&run.join("checkpoints/latest/replay.ckpt")), saved);
    let before = policy_from_checkpoint(&cfg, &old);
    assert_eq!(before.version, updates);
    assert_eq!(
        policy_from_checkpoint(&cfg, &run.join("checkpoints/latest/agent.safetensors")),
        before,
        "weights restored"
    );
}

fn list_services(c: &Client) -> Vec<String> {
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    c.rt.block_on(async {
        let mut r = ServerReflectionClient::new(c.channel.clone());
        let req = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut stream = r.server_reflection_info(tokio_stream::iter(vec![req])).await.unwrap().into_inner();
        match stream.message().await.unwrap().unwrap().message_response {
            Some(MessageResponse::ListServicesResponse(l)) => l.service.into_iter().map(|s| s.name).collect(),
            other => panic!("{other:?}"),
        }
    })
}

/// Row counts of the tables in a replay checkpoint.
fn saved_rows(path: &Path) -> Vec<u64> {
    let (tables, _) = tgpo_replay::checkpoint::load(path).unwrap();
    tables.iter().map(|t| t.rows.len() as u64).collect()
}

fn policy_from_checkpoint(cfg: &Path, path: &Path) -> tgpo_proto::policy::PolicySet {
    let lcfg = tgpo_proto::config::Config::load(cfg).unwrap();
    let mut agent = tgpo_learner::algo::agent::Agent::new(&lcfg, 0).unwrap();
    tgpo_learner::algo::checkpoint::load(&mut agent, path).unwrap();
    let blob = tgpo_learner::algo::checkpoint::policy_blob(&agent, agent.updates, 0, "").unwrap();
    tgpo_proto::policy::PolicySet::from_blob(&blob).unwrap()
}

#[test]
fn bad_configs_and_other_layouts_are_refused_at_start() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    for (text, key) in [
        ("[training]\nweights_evry = 3\n", "weights_evry"),
        ("[sac]\nbatch_size = \"big\"\n", "batch_size"),
        ("[training]\naddr = \"nowhere\"\n", "training.addr"),
        ("[reward]\nlambda = \"sometimes\"\n", "lambda"),
        ("[replay]\ncapacity = 0\n", "capacity"),
    ] {
        std::fs::write(&cfg, text).unwrap();
        let out = Command::new(bin("learner"))
            .args(["--config", cfg.to_str().unwrap()])
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        assert!(!out.status.success(), "{text:?} must fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("bad.toml") && err.contains(key), "{text:?}: {err}");
    }

    // An actor of another observation layout is refused when it says hello.
    let cfg = write_config(dir.path(), "layout");
    let run = dir.path().join("run");
    let args = run_args(&cfg, &run);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let mut c = Client::connect(&url);
    let mut layout = tgpo_proto::layout();
    layout.obs_dim = 18;
    let req = pb::HelloRequest { layout: Some(layout), ..Default::default() };
    let e = c.rt.block_on(c.learner.hello(req)).unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument);
    assert!(e.message().contains("layout.obs_dim"), "{}", e.message());
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
}

#[test]
fn a_learner_trains_from_a_standalone_replay_server() {
    let dir = tempfile::tempdir().unwrap();
    let log = std::fs::File::create(dir.path().join("replay.log")).unwrap();
    let mut replay = Proc::spawn(
        "replay",
        Command::new(bin("replay"))
            .args(["serve", "--addr", "127.0.0.1:0", "--no-shm", "--checkpoint"])
            .arg(dir.path().join("replay.ckpt"))
            .stdout(Stdio::piped())
            .stderr(log),
    );
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(replay.child.stdout.take().unwrap()), &mut line)
        .unwrap();
    let replay_url = format!("http://{}", line.split_whitespace().nth(3).unwrap());
    let cfg = write_config(dir.path(), "standalone");
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text = text.replace("[training]\n", &format!("[training]\nreplay_url = \"{replay_url}\"\n"));
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let args = run_args(&cfg, &run);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let _actor = actor(&url, "auto", &dir.path().join("actor.log"));
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let mut rc = rt.block_on(pb::replay_client::ReplayClient::connect(replay_url.clone())).unwrap();
    let mut c = Client::connect(&url);
    wait_until("updates from the standalone replay", Duration::from_secs(120), || c.status().updates >= 50);
    // Each phase's table is sampled once it holds the replay's own min_size_to_sample (its
    // defaults: this replay has no config file); the phases' tables fill at different rates.
    let mut st = pb::ReplayStatus::default();
    wait_until("the learner sampling both tables of the standalone replay", Duration::from_secs(120), || {
        st = rt.block_on(rc.status(pb::StatusRequest {})).unwrap().into_inner();
        st.tables.len() == 2 && st.tables.iter().all(|t| t.sampled > 0)
    });
    assert!(st.grpc_inserted > 0, "the actor wrote to the standalone server");
    assert_eq!(c.status().replay, None, "no embedded tables");
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
    replay.signal("-TERM");
    assert!(replay.wait(Duration::from_secs(30)).success());
}

#[test]
fn an_evaluator_actor_validates_new_policies_and_actors_stop_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "eval");
    let text = std::fs::read_to_string(&cfg).unwrap() + "validate_every_s = 1.0\nvalidate_jumps = 2\n";
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let args = run_args(&cfg, &run);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let mut c = Client::connect(&url);
    let mut trainer = actor(&url, "shm", &dir.path().join("actor.log"));
    let log = std::fs::File::create(dir.path().join("evaluator.log")).unwrap();
    let mut evaluator = Proc::spawn(
        "evaluator",
        Command::new(bin("actor"))
            .args(["--learner-addr", &url, "--evaluator"])
            .stdout(Stdio::null())
            .stderr(log),
    );

    // The evaluator validates trained versions as they come: each is a line of validation.csv,
    // and the learner lists it by role.
    let validations =
        || std::fs::read_to_string(run.join("validation.csv")).map_or(0, |t| t.lines().count() - 1);
    wait_until("two validations", Duration::from_secs(120), || validations() >= 2);
    let s = c.status();
    let roles: Vec<&str> = s.actors.iter().map(|a| a.role.as_str()).collect();
    assert!(roles.contains(&"evaluate") && roles.contains(&"train"), "{roles:?}");
    let text = std::fs::read_to_string(run.join("validation.csv")).unwrap();
    let k = text.lines().next().unwrap().split(',').position(|c| c == "policy_version").unwrap();
    let versions: Vec<u64> =
        text.lines().skip(1).map(|l| l.split(',').nth(k).unwrap().parse().unwrap()).collect();
    assert!(versions.iter().all(|v| *v > 0), "only trained versions are validated: {versions:?}");
    assert!(versions.windows(2).all(|w| w[0] < w[1]), "each version once, newest first: {versions:?}");

    // Weights the learner did not publish are refused, and nothing is logged or kept.
    let before = validations();
    let hello =
        pb::HelloRequest { layout: Some(tgpo_proto::layout()), evaluator: true, ..Default::default() };
    let me = c.rt.block_on(c.learner.hello(hello)).unwrap().into_inner();
    let forged = pb::ValidationReport {
        actor_id: me.actor_id,
        policy_version: 10,
        score: 1.0,
        jumps: 10,
        policy_blob: vec![1, 2, 3],
        ..Default::default()
    };
    let mut req = tonic::Request::new(forged.clone());
    req.metadata_mut().insert(tgpo_proto::auth::ACTOR_HEADER, me.actor_credential.parse().unwrap());
    let e = c.rt.block_on(c.learner.report_validation(req)).unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e:?}");
    // Without the credential the call does not reach the check at all.
    let e = c.rt.block_on(c.learner.report_validation(forged)).unwrap_err();
    assert_eq!(e.code(), tonic::Code::Unauthenticated, "{e:?}");
    assert!(validations() <= before + 1, "at most the evaluator's own next line");

    // SIGTERM: an actor finishes its episode, reports and exits cleanly; so does the evaluator.
    trainer.signal("-TERM");
    assert!(trainer.wait(Duration::from_secs(30)).success(), "the actor exits 0 on SIGTERM");
    let log = std::fs::read_to_string(dir.path().join("actor.log")).unwrap();
    assert!(log.contains("stopping after this episode") && log.contains("actor done"), "{log}");
    evaluator.signal("-TERM");
    assert!(evaluator.wait(Duration::from_secs(30)).success(), "the evaluator exits 0 on SIGTERM");
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
}

#[test]
fn a_new_run_refuses_a_used_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "used");
    let run = dir.path().join("run");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("episodes.csv"), "old run\n").unwrap();
    let out = Command::new(bin("learner")).args(run_args(&cfg, &run)).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("not empty") && err.contains("--resume"), "{err}");
    assert_eq!(std::fs::read_to_string(run.join("episodes.csv")).unwrap(), "old run\n", "nothing touched");
}

fn start_replay(addr: &str, ckpt: &Path, log: &Path) -> Proc {
    let file = std::fs::File::create(log).unwrap();
    let mut p = Proc::spawn(
        "replay",
        Command::new(bin("replay"))
            .args(["serve", "--addr", addr, "--no-shm", "--checkpoint"])
            .arg(ckpt)
            .stdout(Stdio::piped())
            .stderr(file),
    )
    .logging_to(log);
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(p.child.stdout.take().unwrap()), &mut line)
        .unwrap();
    assert!(line.contains("listening"), "replay: {line:?}");
    p
}

#[test]
fn a_replay_restart_pauses_training_and_loses_no_buffered_episode() {
    let dir = tempfile::tempdir().unwrap();
    let addr = format!("127.0.0.1:{}", free_port());
    let ckpt = dir.path().join("replay.ckpt");
    let mut replay = start_replay(&addr, &ckpt, &dir.path().join("replay-1.log"));
    let cfg = write_config(dir.path(), "restart");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replace(
            "[training]\n",
            &format!("[training]\nreplay_url = \"http://{addr}\"\nactor_buffer_episodes = 2048\n"),
        ),
    )
    .unwrap();
    let run = dir.path().join("run");
    let (mut learner, url, _) = start_learner(&run_args(&cfg, &run), &dir.path().join("learner.log"));
    // The default transport of a local actor is shared memory; with a standalone replay the
    // actor is told to use gRPC (here started by hand, as `auto`).
    let mut actor = actor(&url, "auto", &dir.path().join("actor.log"));
    let mut c = Client::connect(&url);
    wait_until("updates from the standalone replay", Duration::from_secs(120), || c.status().updates >= 50);

    // The replay goes away (SIGTERM: it checkpoints and exits). The learner waits and says so;
    // the actor keeps its finished episodes.
    replay.signal("-TERM");
    assert!(replay.wait(Duration::from_secs(30)).success());
    wait_until("the learner to see the replay away", Duration::from_secs(30), || c.status().replay_away);
    // An actor started while the replay is away joins and buffers its episodes.
    let mut late = tgpo_tests::actor(&url, "auto", &dir.path().join("actor-late.log"));
    wait_until("episodes buffered in both actors", Duration::from_secs(60), || {
        let s = c.status();
        s.actors.len() == 2 && s.actors.iter().all(|a| a.transitions_buffered > 0)
    });
    let away = c.status();
    assert!(away.replay_outages >= 1, "{away:?}");
    let text = Command::new(bin("learner")).args(["status", "--addr", &url]).output().unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("replay: AWAY"));

    // It comes back from its checkpoint on the same address: training goes on, the buffer
    // drains, and nothing was dropped.
    let _replay = start_replay(&addr, &ckpt, &dir.path().join("replay-2.log"));
    wait_until("training again", Duration::from_secs(60), || {
        let s = c.status();
        !s.replay_away && s.updates >= away.updates + 50
    });
    wait_until("the actor's buffer drained", Duration::from_secs(60), || {
        c.status().actors.iter().all(|a| a.transitions_buffered == 0 && a.transitions_acked > 0)
    });
    let s = c.status();
    assert_eq!(s.actors.len(), 2, "{s:?}");
    for a in &s.actors {
        assert_eq!(a.transitions_dropped, 0, "{a:?}");
        // At most the batch in flight when the replay stopped is lost, and it is counted.
        assert!(a.transitions_lost_unacked <= 2 * 150, "{a:?}");
    }
    for p in [&mut learner, &mut actor, &mut late] {
        assert!(p.child.try_wait().unwrap().is_none());
    }
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
    assert!(actor.wait(Duration::from_secs(30)).success());
    assert!(late.wait(Duration::from_secs(30)).success());
}

#[test]
fn a_failed_checkpoint_and_a_silent_actor_do_not_stop_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "faults");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("checkpoint_every_s = 0.0", "checkpoint_every_s = 1.0")
        + "actor_timeout_s = 2.0\n";
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let (mut learner, url, metrics) = start_learner(&run_args(&cfg, &run), &dir.path().join("learner.log"));
    let mut a = actor(&url, "grpc", &dir.path().join("actor-a.log"));
    let mut b = actor(&url, "shm", &dir.path().join("actor-b.log"));
    let mut c = Client::connect(&url);
    wait_until("training and a first checkpoint", Duration::from_secs(120), || {
        let s = c.status();
        s.updates >= 30 && s.seconds_since_checkpoint.is_some()
    });

    // The checkpoint folder is gone (a file in its place, as a full or failed disk would):
    // training goes on, and status and metrics say so.
    let ck = run.join("checkpoints");
    let hidden = dir.path().join("checkpoints-moved");
    std::fs::rename(&ck, &hidden).unwrap();
    std::fs::write(&ck, b"not a folder").unwrap();
    wait_until("a failed checkpoint", Duration::from_secs(30), || c.status().checkpoint_failures >= 1);
    let failing = c.status();
    assert!(!failing.last_checkpoint_error.is_empty(), "{failing:?}");
    wait_until("training on after the failure", Duration::from_secs(60), || {
        c.status().updates >= failing.updates + 30
    });
    assert!(learner.child.try_wait().unwrap().is_none(), "the learner goes on");
    assert!(http_get(&metrics).contains("tgpo_checkpoint_failures_total "));
    // The disk is back: the next interval checkpoints again.
    std::fs::remove_file(&ck).unwrap();
    std::fs::rename(&hidden, &ck).unwrap();
    let failures = c.status().checkpoint_failures;
    wait_until("a good checkpoint again", Duration::from_secs(30), || {
        let s = c.status();
        s.seconds_since_checkpoint.is_some_and(|t| t < 0.9) && s.checkpoint_failures == failures
    });

    // An actor dies without a word: after the heartbeat timeout it leaves the status, counted.
    b.child.kill().unwrap();
    b.wait(Duration::from_secs(5));
    wait_until("the silent actor counted lost", Duration::from_secs(30), || {
        let s = c.status();
        s.actors_lost == 1 && s.actors.len() == 1
    });
    let before = c.status().updates;
    wait_until("training on with one actor", Duration::from_secs(60), || c.status().updates >= before + 30);
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
    assert!(a.wait(Duration::from_secs(30)).success());
}

#[test]
fn a_dead_local_actor_is_started_again() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "restart-local");
    let text = std::fs::read_to_string(&cfg).unwrap() + "validate_every_s = 0.0\n";
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let mut args = run_args(&cfg, &run);
    args.extend(["--local-actors", "1"]);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let mut c = Client::connect(&url);
    wait_until("the local actor acting", Duration::from_secs(120), || {
        c.status().actors.iter().any(|a| a.episodes > 0)
    });
    let first = c.status().actors[0].clone();
    let killed = Command::new("kill").args(["-KILL", &first.pid.to_string()]).status().unwrap();
    assert!(killed.success());
    wait_until("a new local actor acting", Duration::from_secs(60), || {
        let s = c.status();
        s.local_actor_restarts == 1 && s.actors.iter().any(|a| a.pid != first.pid && a.episodes > 0)
    });
    let s = c.status();
    assert!(
        s.actors.iter().all(|a| a.actor_id != first.actor_id || a.pid == first.pid),
        "ids are not reused"
    );
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
}

/// A process is gone (or a zombie no one has reaped yet: it has exited all the same).
fn exited(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat.rsplit(')').next().and_then(|s| s.split_whitespace().next()) == Some("Z"),
    }
}

#[test]
fn a_killed_learner_leaves_no_local_actor_behind() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "orphans");
    let run = dir.path().join("run");
    let mut args = run_args(&cfg, &run);
    args.extend(["--local-actors", "2"]);
    let (learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let mut c = Client::connect(&url);
    // Two training actors and the evaluator.
    wait_until("the local actors registered", Duration::from_secs(120), || c.status().actors.len() == 3);
    let pids: Vec<u32> = c.status().actors.iter().map(|a| a.pid).collect();
    assert!(pids.iter().all(|p| !exited(*p)));
    learner.signal("-KILL");
    drop(learner);
    wait_until("the actors of a killed learner exiting", Duration::from_secs(30), || {
        pids.iter().all(|p| exited(*p))
    });
}

#[test]
fn an_actor_whose_learner_died_before_it_looked_exits() {
    // The learner names itself (TGPO_PARENT_PID) when it starts a local actor: one killed at
    // once leaves the actor to init before the actor reads its parent, and the actor must
    // still see that its learner is gone. Here the named parent is not the actor's parent.
    let mut actor = Proc::spawn(
        "actor",
        Command::new(bin("actor"))
            .args(["--learner-addr", "http://127.0.0.1:1", "--exit-with-parent"])
            .env(tgpo_proto::host::PARENT_PID_ENV, u32::MAX.to_string())
            .stderr(std::process::Stdio::null()),
    );
    actor.wait(Duration::from_secs(10));
}

/// The targets of the episodes each actor reported, from `episodes.csv` (`x_d`, `z_d` columns).
fn episode_targets(run: &Path) -> std::collections::BTreeMap<String, Vec<(f32, f32)>> {
    let text = std::fs::read_to_string(run.join("episodes.csv")).unwrap_or_default();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect("episodes.csv column");
    let (a, x, z) = (col("actor"), col("x_d"), col("z_d"));
    let mut by_actor = std::collections::BTreeMap::<String, Vec<(f32, f32)>>::new();
    for f in lines.map(|l| l.split(',').collect::<Vec<_>>()).filter(|f| f.len() == header.len()) {
        by_actor.entry(f[a].to_string()).or_default().push((f[x].parse().unwrap(), f[z].parse().unwrap()));
    }
    by_actor
}

#[test]
fn an_actor_collects_for_the_targets_it_is_given() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "targets");
    let text = std::fs::read_to_string(&cfg).unwrap() + "[task]\ntarget_conditioned = true\n";
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let args = run_args(&cfg, &run);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let spawn = |target: &str, log: &str| {
        let f = std::fs::File::create(dir.path().join(log)).unwrap();
        Proc::spawn(
            "actor",
            Command::new(bin("actor"))
                .args(["--learner-addr", &url, "--target", target, "--max-episodes", "12"])
                .stdout(Stdio::null())
                .stderr(f),
        )
    };
    // One actor on one target, one on a band of x_d at a fixed z_d; the run's range is wider.
    let mut fixed = spawn("0.25,0.2", "fixed.log");
    let mut band = spawn("0.3:0.35,0.3", "band.log");
    assert!(fixed.wait(Duration::from_secs(120)).success());
    assert!(band.wait(Duration::from_secs(120)).success());
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
    // Two actors, 12 episodes each: one all on its target, the other all in its band.
    let by_actor = episode_targets(&run);
    let groups: Vec<&Vec<(f32, f32)>> = by_actor.values().collect();
    assert_eq!(groups.iter().map(|g| g.len()).collect::<Vec<_>>(), [12, 12], "{by_actor:?}");
    let (one, band) =
        if groups[0][0] == (0.25, 0.2) { (groups[0], groups[1]) } else { (groups[1], groups[0]) };
    assert!(one.iter().all(|p| *p == (0.25, 0.2)), "{one:?}");
    assert!(band.iter().all(|(x, z)| (0.3..=0.35).contains(x) && *z == 0.3), "{band:?}");
    assert!(band.iter().any(|p| *p != band[0]), "x_d is drawn in the band: {band:?}");
}

#[test]
fn a_target_for_a_fixed_target_run_or_a_malformed_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(bin("actor"))
        .args(["--learner-addr", "http://127.0.0.1:1", "--target", "0.3"])
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("X,Z"));
    let cfg = write_config(dir.path(), "fixed");
    let run = dir.path().join("run");
    let args = run_args(&cfg, &run);
    let (mut learner, url, _) = start_learner(&args, &dir.path().join("learner.log"));
    let o = Command::new(bin("actor"))
        .args(["--learner-addr", &url, "--target", "0.3,0.3"])
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("not target-conditioned"), "{err}");
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
}
