//! The stance and reset poses (docs/METHOD.md §2).

use rapier3d::math::{Pose, Vector};

use crate::config::Config;
use crate::sim::actuator::Actuator;
use crate::sim::robot::{Leg, RobotModel};
use crate::sim::spaces::{Action, ActionMap};
use crate::sim::world::{foot_bottom, RobotPose, Sim};

/// The stance pose placed on the ground (trunk level, feet touching), before any settling.
pub fn stance_pose(cfg: &Config, model: &RobotModel) -> RobotPose {
    let t = &cfg.task;
    let q = [[t.stance_hip, t.stance_thigh, t.stance_calf]; 4];
    let z = -foot_bottom(model, &q);
    RobotPose { trunk: Pose::from_translation(Vector::new(0.0, 0.0, z)), q }
}

/// The reset pose: where the stance command comes to rest under the robot's weight (legs sag
/// under finite K_p), so that episodes start at rest instead of with a sag transient.
pub(super) fn rest_pose(cfg: &Config, model: &RobotModel) -> RobotPose {
    let stance = stance_pose(cfg, model);
    let mut sim = Sim::new(model, &cfg.sim, &stance);
    let actuator = Actuator::new(&cfg.actuator);
    let t = &cfg.task;
    let hold = Action { q_d: ActionMap::new(t, model).stance, ..Action::default() };
    for _ in 0..(1.0 / cfg.sim.dt).round() as usize {
        let tau = actuator.torques(model, &sim.joint_states(), &hold, t.stance_hip);
        sim.set_joint_torques(&tau);
        sim.step();
    }
    // Symmetric pose: the mean settled angle of each joint over the four legs (per pair for
    // thigh and calf, whose loads differ fore and aft).
    let s = sim.joint_states();
    let mut q = [[0.0f32; 3]; 4];
    for (l, leg) in Leg::ALL.iter().enumerate() {
        let mates: Vec<usize> = Leg::ALL
            .iter()
            .enumerate()
            .filter(|(_, m)| m.is_fore() == leg.is_fore())
            .map(|(i, _)| i)
            .collect();
        q[l][0] = t.stance_hip;
        for k in 1..3 {
            q[l][k] = mates.iter().map(|&m| s[m][k].q).sum::<f32>() / mates.len() as f32;
        }
    }
    let z = -foot_bottom(model, &q);
    RobotPose { trunk: Pose::from_translation(Vector::new(0.0, 0.0, z)), q }
}
