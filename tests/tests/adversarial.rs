//! The adversarial suite (issue 44): attacks by a holder of the cluster token and an operator's
//! bad day, replayed against the release binaries so that they stay fixed. The gRPC attacks
//! come from a client that is not ours (`tests/python/attacks.py`, Python grpcio; slow tier);
//! the process-level ones (signals, the environment of local actors) are quick.

use std::process::Command;
use std::time::Duration;

use tgpo_tests::{start_learner_env, wait_until, Client};

const TOKEN: &str = "cluster-token-for-attacks-0123456789";
const ADMIN: &str = "admin-token-for-attacks-9876543210ab";
const EVALUATOR: &str = "evaluator-token-for-attacks-5555555";

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A client of a learner that needs the cluster token.
fn client(url: &str) -> tgpo_proto::pb::learner_client::LearnerClient<tgpo_proto::net::AuthChannel> {
    let creds = tgpo_proto::net::ClientCreds {
        token: Some(tgpo_proto::auth::Token::new(TOKEN, "test").unwrap()),
        ..Default::default()
    };
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        tgpo_proto::net::connect(url, &creds).await.map(tgpo_proto::pb::learner_client::LearnerClient::new)
    })
    .unwrap()
}

#[test]
#[ignore = "slow tier: needs Python's grpcio (tests/setup.sh)"]
fn attacks_with_the_cluster_token_are_refused_and_move_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tgpo_tests::write_config(dir.path(), "attacks");
    let text =
        std::fs::read_to_string(&cfg).unwrap().replace("[training]", "[training]\nmax_episodes = 100000");
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let args = tgpo_tests::run_args(&cfg, &run);
    let env = [("TGPO_TOKEN", TOKEN), ("TGPO_ADMIN_TOKEN", ADMIN), ("TGPO_EVALUATOR_TOKEN", EVALUATOR)];
    let (mut learner, url, _) = start_learner_env(&args, &env, &dir.path().join("learner.log"));
    let out = Command::new("python3")
        .arg(root().join("tests/python/attacks.py"))
        .arg(url.trim_start_matches("http://"))
        .envs([("TGPO_TOKEN", TOKEN), ("TGPO_EVALUATOR_TOKEN", EVALUATOR)])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // 40 reports of 4,096 episodes no transition backs: nothing counts, the run goes on.
    let f = &v["fake_episodes"];
    assert_eq!((f["episodes"].as_u64(), f["pending"].as_u64()), (Some(0), Some(4096)), "{v}");
    assert!(learner.child.try_wait().unwrap().is_none(), "the run did not end");
    // Non-finite figures and a wrapping step count (they hung the figure thread and the exit).
    let b = &v["bad_values"];
    for k in ["z_i_inf", "x_i_nan", "return_minus_inf", "env_steps_max"] {
        assert_eq!(b[k], "INVALID_ARGUMENT", "{k}: {v}");
    }
    assert!(b["mean_z_i"].as_f64().is_some_and(f64::is_finite), "{v}");
    let i = &v["impersonation"];
    assert_eq!(i["other_id"], "PERMISSION_DENIED", "{v}");
    assert_eq!(i["no_credential"], "UNAUTHENTICATED", "{v}");
    assert_eq!(i["forged"], "UNAUTHENTICATED", "{v}");
    assert_eq!(i["own_id"], "OK", "{v}");
    assert_eq!(i["watch_other"], "PERMISSION_DENIED", "{v}");
    assert_eq!(v["insert_as_other"]["other_id"], "PERMISSION_DENIED", "{v}");
    assert_eq!(v["insert_as_other"]["own_id"], "OK", "{v}");
    let s = &v["forged_scores"];
    assert_eq!(s["hello_as_evaluator_with_cluster_token"], "PERMISSION_DENIED", "{v}");
    assert_eq!(s["by_trainer"], "PERMISSION_DENIED", "{v}");
    assert_eq!(s["score_1e300"], "INVALID_ARGUMENT", "{v}");
    assert!(s["validations_refused"].as_u64() >= Some(1), "{v}");
    let m = &v["many_ids"];
    assert!(m["refused"].as_u64() > Some(0) && m["ok"].as_u64() <= Some(64), "{v}");
    assert!(v["auth"]["not_this_actor"].as_u64() >= Some(4), "{v}");
    // Only the admin token ends the run.
    let admin = tgpo_proto::net::ClientCreds {
        token: Some(tgpo_proto::auth::Token::new(ADMIN, "test").unwrap()),
        ..Default::default()
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let mut c =
            tgpo_proto::pb::learner_client::LearnerClient::new(tgpo_proto::net::connect(&url, &admin).await?);
        c.stop(tgpo_proto::pb::StopRequest {}).await
    })
    .unwrap();
    assert!(learner.wait(Duration::from_secs(60)).success());
}

/// The children of `pid` (from /proc).
fn children(pid: u32) -> Vec<u32> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return vec![] };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("children")).ok())
        .flat_map(|s| s.split_whitespace().filter_map(|p| p.parse().ok()).collect::<Vec<u32>>())
        .collect()
}

#[test]
fn local_actors_get_only_the_secrets_of_their_role() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tgpo_tests::write_config(dir.path(), "secrets");
    let run = dir.path().join("run");
    let mut args = tgpo_tests::run_args(&cfg, &run);
    args.extend(["--local-actors", "1"]);
    let env = [("TGPO_TOKEN", TOKEN), ("TGPO_ADMIN_TOKEN", ADMIN)];
    let (mut learner, url, _) = start_learner_env(&args, &env, &dir.path().join("learner.log"));
    let environ = |pid: u32| std::fs::read(format!("/proc/{pid}/environ")).unwrap_or_default();
    wait_until("a local actor and the evaluator", Duration::from_secs(30), || {
        children(learner.pid()).len() >= 2
    });
    let mut roles = Vec::new();
    for pid in children(learner.pid()) {
        let vars: Vec<String> =
            environ(pid).split(|b| *b == 0).map(|v| String::from_utf8_lossy(v).into_owned()).collect();
        let has = |k: &str| vars.iter().any(|v| v.starts_with(&format!("{k}=")));
        assert!(!has("TGPO_ADMIN_TOKEN"), "actor {pid} holds the admin token");
        assert!(vars.contains(&format!("TGPO_TOKEN={TOKEN}")), "actor {pid} has the cluster token");
        roles.push(has("TGPO_EVALUATOR_TOKEN"));
    }
    roles.sort();
    assert_eq!(roles, [false, true], "the evaluator alone has the evaluator token");
    let _ = client(&url);
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
}

#[test]
fn a_stopped_and_continued_learner_keeps_taking_shared_memory() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = tgpo_tests::write_config(dir.path(), "sigstop");
    let run = dir.path().join("run");
    let mut args = tgpo_tests::run_args(&cfg, &run);
    args.extend(["--local-actors", "1", "--actor-transport", "shm"]);
    let (mut learner, url, _) = start_learner_env(&args, &[], &dir.path().join("learner.log"));
    let mut c = Client::connect(&url);
    let shm = |c: &mut Client| c.status().replay.map_or(0, |r| r.shm_inserted);
    wait_until("transitions over shared memory", Duration::from_secs(60), || shm(&mut c) > 0);
    // Ctrl-Z, then `fg`, five seconds later.
    learner.signal("-STOP");
    std::thread::sleep(Duration::from_secs(5));
    learner.signal("-CONT");
    let after = shm(&mut c);
    wait_until("shared memory ingest after SIGCONT", Duration::from_secs(60), || shm(&mut c) > after + 1000);
    let r = c.status().replay.unwrap();
    assert!(!r.shm_ingest_down && r.shm_ingest_restarts == 0, "an interrupted wait is no error: {r:?}");
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success(), "exits 0 (not InterruptSignal)");
}
