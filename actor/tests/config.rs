//! Bad input is a clear error: configs and robot descriptions.

use std::path::Path;

use tgpo_actor::config::{resolve_asset, EnvConfig, LambdaMode};
use tgpo_actor::error::{ConfigError, RobotError};
use tgpo_actor::robot::RobotModel;

#[test]
fn shipped_configs_load_and_match_the_presets() {
    let default =
        EnvConfig::load(&resolve_asset(Path::new("assets/configs/default.toml"))).expect("default.toml");
    assert_eq!(default, EnvConfig::default());
    let paper = EnvConfig::load(&resolve_asset(Path::new("assets/configs/paper.toml"))).expect("paper.toml");
    assert_eq!(paper, EnvConfig::paper());
    assert_eq!(paper.reward.lambda, LambdaMode::Paper);
    // An empty file is the defaults, and defaults equal SPEC.md's Table 2.
    let empty = EnvConfig::from_toml("", Path::new("empty.toml")).expect("empty config");
    assert_eq!(empty, EnvConfig::default());
    assert_eq!((empty.reward.w_pos, empty.reward.mu, empty.reward.delta), (50.0, 0.2, 0.15));
    assert_eq!((empty.task.x_d, empty.task.z_d, empty.task.z_s, empty.task.max_steps), (0.4, 0.4, 0.35, 150));
}

#[test]
fn an_unknown_key_names_the_file_and_the_key() {
    let err = EnvConfig::from_toml("[reward]\nw_poss = 3.0\n", Path::new("my.toml")).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::Parse { .. }));
    assert!(msg.contains("my.toml") && msg.contains("w_poss"), "{msg}");
    assert!(msg.contains("line 2"), "the line is named: {msg}");
    let err = EnvConfig::from_toml("[rewards]\nw_pos = 3.0\n", Path::new("my.toml")).unwrap_err();
    assert!(err.to_string().contains("rewards"), "{err}");
}

#[test]
fn a_wrong_type_or_reading_is_an_error() {
    let err = EnvConfig::from_toml("[sim]\ndt = \"fast\"\n", Path::new("c.toml")).unwrap_err();
    assert!(err.to_string().contains("dt"), "{err}");
    let err = EnvConfig::from_toml("[reward]\nlambda = \"sometimes\"\n", Path::new("c.toml")).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("sometimes") && msg.contains("floored"), "the allowed readings are listed: {msg}");
}

#[test]
fn an_out_of_range_value_names_the_key_and_the_range() {
    let err = EnvConfig::from_toml("[task]\nz_s = 0.9\n", Path::new("c.toml")).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::OutOfRange { .. }));
    assert!(msg.contains("c.toml") && msg.contains("task.z_s") && msg.contains("0.2..=0.5"), "{msg}");
    let err =
        EnvConfig::from_toml("[sim]\ndt = 0.001\ncontrol_dt = 0.0105\n", Path::new("c.toml")).unwrap_err();
    assert!(err.to_string().contains("whole multiple"), "{err}");
    let err = EnvConfig::from_toml("[reward]\nw_pos = nan\n", Path::new("c.toml")).unwrap_err();
    assert!(err.to_string().contains("reward.w_pos"), "{err}");
    let err = EnvConfig::from_toml(
        "[reward]\npos_baseline = \"no_jump\"\nlambda = \"floored\"\n",
        Path::new("c.toml"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("reward.pos_baseline") && err.to_string().contains("lambda"), "{err}");
    assert!(EnvConfig::from_toml(
        "[reward]\npos_baseline = \"no_jump\"\nlambda = \"off\"\n",
        Path::new("c.toml")
    )
    .is_ok());
    let err = EnvConfig::from_toml("[sim]\ngravity = 0.0\n", Path::new("c.toml")).unwrap_err();
    assert!(err.to_string().contains("sim.gravity"), "{err}");
    let err = EnvConfig::load(Path::new("/nonexistent/tgpo.toml")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/tgpo.toml"), "{err}");
}

fn shipped_urdf() -> String {
    std::fs::read_to_string(resolve_asset(Path::new("assets/aliengo.urdf"))).expect("the shipped URDF")
}

#[test]
fn the_shipped_description_has_table_1_limits() {
    let model = RobotModel::load(&resolve_asset(Path::new("assets/aliengo.urdf"))).expect("loads");
    for leg in &model.legs {
        let [hip, thigh, calf] = &leg.joints;
        assert_eq!((hip.effort, hip.velocity), (35.278, 20.0));
        assert_eq!((thigh.effort, thigh.velocity), (35.278, 20.0));
        assert!(
            (thigh.lower.to_degrees() + 120.0).abs() < 1e-3
                && (thigh.upper.to_degrees() - 240.0).abs() < 1e-3
        );
        assert_eq!((calf.effort, calf.velocity), (44.4, 15.89));
        assert!(
            (calf.lower.to_degrees() + 159.0).abs() < 1e-3 && (calf.upper.to_degrees() + 37.0).abs() < 1e-3
        );
        assert!((leg.foot_radius - 0.0265).abs() < 1e-6);
    }
}

#[test]
fn a_missing_or_malformed_description_names_the_file_and_element() {
    let err = RobotModel::load(Path::new("/nonexistent/robot.urdf")).unwrap_err();
    assert!(
        matches!(err, RobotError::Io { .. }) && err.to_string().contains("/nonexistent/robot.urdf"),
        "{err}"
    );

    let file = Path::new("broken.urdf");
    let err = RobotModel::from_urdf_str("<robot name=\"x\"><link name=", file).unwrap_err();
    assert!(matches!(err, RobotError::Malformed { .. }) && err.to_string().contains("broken.urdf"), "{err}");

    let no_calf = shipped_urdf().replace("FL_calf_joint", "FL_knee_joint");
    let err = RobotModel::from_urdf_str(&no_calf, file).unwrap_err();
    assert!(err.to_string().contains("FL_calf_joint") && err.to_string().contains("missing"), "{err}");

    let no_foot = shipped_urdf().replacen("<sphere radius=\"0.0265\"/>", "<box size=\"0.05 0.05 0.05\"/>", 1);
    let err = RobotModel::from_urdf_str(&no_foot, file).unwrap_err();
    assert!(err.to_string().contains("FR_calf") && err.to_string().contains("sphere"), "{err}");

    let massless = shipped_urdf().replacen("<mass value=\"12.229\"/>", "<mass value=\"0\"/>", 1);
    let err = RobotModel::from_urdf_str(&massless, file).unwrap_err();
    assert!(err.to_string().contains("trunk") && err.to_string().contains("mass"), "{err}");
}
