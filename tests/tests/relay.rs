//! Weights at fleet scale: a host's relay (`actor --relay`) follows the learner with one
//! WatchPolicy stream and publishes the weights on the host's shared memory, and the host's
//! actors (`--weights host`) act with them, each without a stream of its own
//! (docs/CLUSTERS.md). "Another host" is a host id of its own (TGPO_HOST_ID) on this machine.

use std::process::{Command, Stdio};
use std::time::Duration;

use tgpo_tests::{bin, start_learner, wait_until, write_config, Client, Proc};

fn on_other_host(name: &str, url: &str, args: &[&str], host: &str, log: &std::path::Path) -> Proc {
    let f = std::fs::File::create(log).unwrap();
    Proc::spawn(
        name,
        Command::new(bin("actor"))
            .args(["--learner-addr", url])
            .args(args)
            .env("TGPO_HOST_ID", host)
            .stdout(Stdio::null())
            .stderr(f),
    )
    .logging_to(log)
}

#[test]
fn a_hosts_relay_carries_the_weights_to_its_actors_with_one_stream() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "relay");
    let text = std::fs::read_to_string(&cfg).unwrap() + "validate_every_s = 0.0\n";
    std::fs::write(&cfg, text).unwrap();
    let run = dir.path().join("run");
    let (mut learner, url, _) =
        start_learner(&tgpo_tests::run_args(&cfg, &run), &dir.path().join("learner.log"));
    let mut c = Client::connect(&url);
    let host = format!("relaytest{}", std::process::id());
    let log = |n: &str| dir.path().join(format!("{n}.log"));
    let mut relay = on_other_host("relay", &url, &["--relay"], &host, &log("relay"));
    let mut actors: Vec<Proc> = (0..3)
        .map(|i| on_other_host("actor", &url, &["--weights", "host"], &host, &log(&format!("actor{i}"))))
        .collect();

    // The actors train the learner and follow its versions, all through the relay's stream.
    let mut s = c.status();
    wait_until("three actors acting with weights the learner trained", Duration::from_secs(180), || {
        s = c.status();
        let train: Vec<_> = s.actors.iter().filter(|a| a.role == "train").collect();
        train.len() == 3 && train.iter().all(|a| a.acting_version >= 200)
    });
    let roles: Vec<&str> = s.actors.iter().map(|a| a.role.as_str()).collect();
    assert_eq!(roles.iter().filter(|r| **r == "relay").count(), 1, "{roles:?}");
    assert_eq!(s.watch_streams, 1, "one WatchPolicy stream for the host: the relay's");
    let relay_version = s.actors.iter().find(|a| a.role == "relay").unwrap().acting_version;
    assert!(relay_version >= 200, "the relay reports what it published: {relay_version}");
    for i in 0..3 {
        let text = std::fs::read_to_string(log(&format!("actor{i}"))).unwrap();
        assert!(!text.contains("using the learner's stream"), "actor {i} fell back to a stream: {text}");
    }

    // On a host without a relay, `--weights host` says so and takes a stream of its own.
    let mut own = on_other_host("actor", &url, &["--weights", "host"], &format!("{host}b"), &log("own"));
    wait_until("a second stream", Duration::from_secs(60), || c.status().watch_streams == 2);
    let text = std::fs::read_to_string(log("own")).unwrap();
    assert!(text.contains("is the host's `actor --relay` running?"), "{text}");

    for p in actors.iter_mut().chain([&mut own, &mut relay]) {
        p.signal("-TERM");
        assert!(p.wait(Duration::from_secs(60)).success(), "each exits cleanly on SIGTERM");
    }
    learner.signal("-TERM");
    assert!(learner.wait(Duration::from_secs(60)).success());
}
