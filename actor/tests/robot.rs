//! Bad input is a clear error: robot descriptions (configs: tgpo-proto's tests).

use std::path::Path;

use tgpo_actor::error::RobotError;
use tgpo_actor::sim::robot::RobotModel;
use tgpo_proto::config::resolve_asset;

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
