//! The one config schema: shipped presets, and bad input as a clear error naming the file, the
//! key and the reason.

use std::path::Path;

use tgpo_proto::config::{resolve_asset, Config, LambdaMode, ReplayConfig};

fn err(text: &str) -> String {
    Config::from_toml(text, Path::new("c.toml")).unwrap_err().to_string()
}

#[test]
fn shipped_configs_load_and_match_the_presets() {
    let default =
        Config::load(&resolve_asset(Path::new("assets/configs/default.toml"))).expect("default.toml");
    // default.toml paces the learner (a quarter update per row inserted into each table); the
    // library's replay default has no ratio (embedders choose).
    let paced = ReplayConfig {
        samples_per_insert: 32.0,
        error_buffer: 64_000.0,
        min_size_to_sample: 2_000,
        ..ReplayConfig::default()
    };
    assert_eq!(default.replay, paced);
    assert_eq!(
        Config { replay: paced, ..Config::default() },
        default,
        "default.toml writes out the defaults"
    );
    let paper = Config::load(&resolve_asset(Path::new("assets/configs/paper.toml"))).expect("paper.toml");
    assert_eq!(paper, Config::paper());
    assert_eq!(paper.reward.lambda, LambdaMode::Paper);
    assert_eq!((paper.sac.hidden.as_slice(), paper.sac.batch_size), (&[512, 512, 512][..], 1024));
    // An empty file is the defaults, and the defaults are Table 2's.
    let empty = Config::from_toml("", Path::new("empty.toml")).expect("empty config");
    assert_eq!(empty, Config::default());
    assert_eq!((empty.reward.w_pos, empty.reward.mu, empty.reward.delta), (50.0, 0.2, 0.15));
    assert_eq!((empty.task.x_d, empty.task.z_d, empty.task.z_s, empty.task.max_steps), (0.4, 0.4, 0.35, 150));
    // The target entropy is −dim(action).
    assert_eq!(empty.sac.target_entropy, -12.0);
}

#[test]
fn an_unknown_table_or_key_names_the_file_the_line_and_the_key() {
    let msg = Config::from_toml("[reward]\nw_poss = 3.0\n", Path::new("my.toml")).unwrap_err().to_string();
    assert!(msg.contains("my.toml") && msg.contains("w_poss"), "{msg}");
    assert!(msg.contains("line 2"), "the line is named: {msg}");
    assert!(err("[rewards]\nw_pos = 3.0\n").contains("rewards"));
    assert!(err("[replay_buffer]\nx = 1\n").contains("replay_buffer"));
    assert!(err("[sac]\nbatchsize = 3\n").contains("batchsize"));
    assert!(err("[replay]\ncapacty = 5\n").contains("capacty"));
}

#[test]
fn a_wrong_type_or_reading_is_an_error() {
    assert!(err("[sim]\ndt = \"fast\"\n").contains("dt"));
    let msg = err("[reward]\nlambda = \"sometimes\"\n");
    assert!(msg.contains("sometimes") && msg.contains("floored"), "the allowed readings are listed: {msg}");
    assert!(err("[icm]\nenabled = \"yes\"\n").contains("enabled"));
    let msg = err("[replay]\ncapacity = \"big\"\n");
    assert!(msg.contains("capacity") && msg.contains("c.toml"), "{msg}");
}

#[test]
fn an_out_of_range_value_names_the_key_and_the_range() {
    let msg = err("[task]\nz_s = 0.9\n");
    assert!(msg.contains("c.toml") && msg.contains("task.z_s") && msg.contains("0.2..=0.5"), "{msg}");
    let e = Config::from_toml("[task]\nz_s = 0.9\n", Path::new("c.toml")).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("task.z_s"));
    assert!(err("[sim]\ndt = 0.001\ncontrol_dt = 0.0105\n").contains("whole multiple"));
    assert!(err("[reward]\nw_pos = nan\n").contains("reward.w_pos"));
    let msg = err("[reward]\npos_baseline = \"no_jump\"\nlambda = \"floored\"\n");
    assert!(msg.contains("reward.pos_baseline") && msg.contains("lambda"), "{msg}");
    assert!(Config::from_toml(
        "[reward]\npos_baseline = \"no_jump\"\nlambda = \"off\"\n",
        Path::new("c.toml")
    )
    .is_ok());
    assert!(err("[sim]\ngravity = 0.0\n").contains("sim.gravity"));
    let msg = err("[reward]\novershoot_weight = 1.5\n");
    assert!(msg.contains("reward.overshoot_weight") && msg.contains("0..=1"), "{msg}");
    let msg = err("[sac]\ngamma = 1.5\n");
    assert!(msg.contains("sac.gamma") && msg.contains("0..=1"), "{msg}");
    assert!(err("[sac]\nhidden = []\n").contains("sac.hidden"));
    let msg = err("[task]\ntrain_settle_s = 0.0\n[reward]\nw_stand = 0.0\n");
    assert!(msg.contains("task.train_fall_charges") && msg.contains("task.train_settle_s"), "{msg}");
    let msg = err("[task]\ntrain_settle_s = 0.0\ntrain_fall_charges = \"take_off\"\n");
    assert!(msg.contains("reward.w_stand") && msg.contains("task.train_settle_s"), "{msg}");
    assert!(Config::from_toml(
        "[task]\ntrain_settle_s = 1.0\n[reward]\nw_stand = 2.0\n",
        Path::new("c.toml")
    )
    .is_ok());
    assert!(err("[training]\ncheckpoint_every_s = 0.5\n").contains("training.checkpoint_every_s"));
    // n-step returns cannot bootstrap a truncated phase end with γⁿ.
    let msg = err("[sac]\nn_step = 4\n[task]\nlanding_deadline = \"truncate\"\n");
    assert!(msg.contains("sac.n_step") && msg.contains("task.landing_deadline"), "{msg}");
    assert!(Config::from_toml("[sac]\nn_step = 4\n", Path::new("c.toml")).is_ok());
    assert!(err("[sac]\nn_step = 0\n").contains("sac.n_step"));
    let msg = err("[replay]\nsamples_per_insert = 256.0\nerror_buffer = 10.0\n");
    assert!(msg.contains("error_buffer") && msg.contains("forever"), "{msg}");
    assert!(err("[replay]\naddr = \"localhost\"\n").contains("replay.addr"));
    let msg = Config::load(Path::new("/nonexistent/tgpo.toml")).unwrap_err().to_string();
    assert!(msg.contains("/nonexistent/tgpo.toml"), "{msg}");
}

#[test]
fn the_cluster_config_is_the_default_with_cluster_addresses() {
    let default =
        Config::load(&resolve_asset(Path::new("assets/configs/default.toml"))).expect("default.toml");
    let mut cluster =
        Config::load(&resolve_asset(Path::new("deploy/cluster.toml"))).expect("deploy/cluster.toml");
    assert_eq!(cluster.training.replay_url, "https://replay:50052");
    assert_eq!(cluster.training.advertise_url, "https://learner:50051");
    // Tokens and mutual TLS are on (deploy/make-certs.sh makes the files).
    let s = &cluster.security;
    assert!(s.token_file.is_some() && s.admin_token_file.is_some() && s.tls_client_ca.is_some());
    cluster.security = default.security.clone();
    // Addresses and checkpoint pacing are the cluster's; everything else is default.toml's.
    let (t, r) = (&default.training, &default.replay);
    cluster.training.addr = t.addr.clone();
    cluster.training.advertise_url = t.advertise_url.clone();
    cluster.training.replay_url = t.replay_url.clone();
    cluster.training.metrics_addr = t.metrics_addr.clone();
    cluster.training.checkpoint_every_s = t.checkpoint_every_s;
    cluster.replay.addr = r.addr.clone();
    cluster.replay.checkpoint_every_s = r.checkpoint_every_s;
    assert_eq!(cluster, default);
}

#[test]
fn the_bar_counts_nine_of_ten_jumps_measured_in_f32() {
    let bar = tgpo_proto::config::Bar::default();
    // 9 of 10 as f32 is 0.8999999761 as f64; 0.30 and 0.35 m as f32 are just under too.
    assert!(bar.passes(0.30f32 as f64, 0.35f32 as f64, (9.0f32 / 10.0) as f64));
    assert!(!bar.passes(0.30, 0.35, 0.8));
    assert!(!bar.passes(0.299, 0.40, 1.0));
    assert!(!bar.passes(0.40, 0.349, 1.0));
}

#[test]
fn the_target_conditioned_config_and_its_ranges() {
    let t = Config::load(&resolve_asset(Path::new("assets/configs/targets.toml"))).expect("targets.toml");
    assert!(t.task.target_conditioned);
    assert_eq!((t.task.x_d_range, t.task.z_d_range), ([0.10, 0.50], [0.15, 0.40]));
    assert_eq!(t.task.policy_inputs(), tgpo_proto::spaces::Observation::DIM);
    assert_eq!(Config::default().task.policy_inputs(), tgpo_proto::spaces::Observation::ROBOT_DIM);
    // A range that is not one, or leaves the target's bounds, names its key.
    let msg = err("[task]\nx_d_range = [0.5, 0.1]\n");
    assert!(msg.contains("task.x_d_range") && msg.contains("low ≤ high"), "{msg}");
    let msg = err("[task]\nz_d_range = [0.0, 0.3]\n");
    assert!(msg.contains("task.z_d_range") && msg.contains("0.01"), "{msg}");
}

#[test]
fn targets_parse_as_points_or_ranges() {
    use tgpo_proto::config::parse_targets;
    assert_eq!(parse_targets("0.4,0.3"), Ok([[0.4, 0.4], [0.3, 0.3]]));
    assert_eq!(parse_targets("0.1:0.5, 0.15:0.4"), Ok([[0.1, 0.5], [0.15, 0.4]]));
    assert!(parse_targets("0.4").unwrap_err().contains("X,Z"));
    assert!(parse_targets("0.4,high").unwrap_err().contains("z_d \"high\""));
    assert!(parse_targets("0.5:0.1,0.3").unwrap_err().contains("low above high"));
    assert!(parse_targets("NaN,0.3").is_err());
    // A point is the fixed target too; a range leaves x_d, z_d (actor eval's) alone.
    let mut c = Config::default();
    c.task.set_target_ranges([[0.3, 0.3], [0.2, 0.2]]);
    assert_eq!(c.task.target(), [0.3, 0.2]);
    c.task.set_target_ranges([[0.1, 0.5], [0.2, 0.2]]);
    assert_eq!((c.task.target(), c.task.x_d_range), ([0.3, 0.2], [0.1, 0.5]));
}

#[test]
fn a_config_written_out_reads_back_as_the_same_config() {
    for name in ["default", "paper", "targets"] {
        let path = resolve_asset(Path::new(&format!("assets/configs/{name}.toml")));
        let mut cfg = Config::load(&path).expect("a shipped config");
        cfg.training.seed = 11;
        let text = cfg.to_toml().expect("serializes");
        assert_eq!(Config::from_toml(&text, &path).expect("reads back"), cfg, "{name}:\n{text}");
        assert!(text.contains("seed = 11"), "{text}");
    }
}
