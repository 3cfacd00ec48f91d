//! The actuator law, eq. (1), with Table 1's torque limits and a DC-motor envelope (docs/METHOD.md §2).

use crate::config::ActuatorConfig;
use crate::sim::robot::{JointSpec, RobotModel};
use crate::sim::spaces::{Action, JointGroup};
use crate::sim::world::JointState;

/// One joint's command: eq. (1)'s q_d, q̇_d and τ_ff.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct JointCommand {
    pub(crate) q_d: f32,
    pub(crate) qd_d: f32,
    pub(crate) tau_ff: f32,
}

/// Eq. (1): τ = τ_ff + K_p (q_d − q) + K_d (q̇_d − q̇), then [`motor_limit`]; `strength`
/// scales K_p and τ_max (a weaker or stronger motor, docs/METHOD.md §9; 1 = nominal).
pub(crate) fn pd_torque(
    kp: f32,
    kd: f32,
    cmd: JointCommand,
    s: JointState,
    joint: &JointSpec,
    tau_sat_ratio: f32,
    strength: f32,
) -> f32 {
    let tau = cmd.tau_ff + strength * kp * (cmd.q_d - s.q) + kd * (cmd.qd_d - s.qd);
    motor_limit(tau, s.qd, joint, tau_sat_ratio, strength)
}

/// Clips a torque to what the motor can give at rate `qd`: ±τ_max always and, with the DC
/// envelope on (`tau_sat_ratio` > 0), at most τ_sat·(1 − |q̇|/q̇_max) in the direction of motion,
/// τ_sat = `tau_sat_ratio`·τ_max. Braking torque (against the motion) is limited by τ_max alone.
/// τ_max is the joint's effort limit times `strength`.
pub(crate) fn motor_limit(tau: f32, qd: f32, joint: &JointSpec, tau_sat_ratio: f32, strength: f32) -> f32 {
    let tau_max = joint.effort * strength;
    let mut lo = -tau_max;
    let mut hi = tau_max;
    if tau_sat_ratio > 0.0 {
        let envelope = (tau_sat_ratio * tau_max * (1.0 - qd.abs() / joint.velocity)).max(0.0);
        if qd > 0.0 {
            hi = hi.min(envelope);
        } else if qd < 0.0 {
            lo = lo.max(-envelope);
        }
    }
    if tau.is_nan() {
        return 0.0;
    }
    tau.clamp(lo, hi)
}

/// Rate below which Coulomb joint friction ramps up smoothly (tanh), rad/s.
const FRICTION_RATE: f32 = 0.05;

/// The gains of eq. (1) for the policy's joints and of the PD loop holding the hips, and the
/// joints' own losses.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Actuator {
    pub(crate) cfg: ActuatorConfig,
    /// K_p and τ_max scale (docs/METHOD.md §9); 1 = nominal.
    pub(crate) strength: f32,
    /// Viscous damping, N·m·s/rad, and Coulomb friction, N·m, of every joint; 0 = nominal.
    pub(crate) joint_damping: f32,
    pub(crate) joint_friction: f32,
}

impl Actuator {
    /// The nominal actuator.
    pub(crate) fn new(cfg: &ActuatorConfig) -> Self {
        Self { cfg: cfg.clone(), strength: 1.0, joint_damping: 0.0, joint_friction: 0.0 }
    }

    /// Torque of a policy-controlled thigh or calf joint.
    pub(crate) fn joint(&self, cmd: JointCommand, s: JointState, joint: &JointSpec) -> f32 {
        pd_torque(self.cfg.kp, self.cfg.kd, cmd, s, joint, self.cfg.tau_sat_ratio, self.strength)
    }

    /// Torque of a hip abduction joint, held at `q_hip` by PD (docs/METHOD.md §1).
    pub(crate) fn hip(&self, q_hip: f32, s: JointState, joint: &JointSpec) -> f32 {
        let cmd = JointCommand { q_d: q_hip, qd_d: 0.0, tau_ff: 0.0 };
        pd_torque(self.cfg.kp_hip, self.cfg.kd_hip, cmd, s, joint, self.cfg.tau_sat_ratio, self.strength)
    }

    /// The joint's own loss torque at rate `qd`: −b·q̇ − f·tanh(q̇ / 0.05 rad/s). It acts on the
    /// joint besides the motor and is not part of what the motor reports.
    pub(crate) fn loss(&self, qd: f32) -> f32 {
        -self.joint_damping * qd - self.joint_friction * (qd / FRICTION_RATE).tanh()
    }

    /// Every joint's torque, `[leg][hip, thigh, calf]`: eq. (1) with the group command for the
    /// thighs and calves (planar control: both legs of a pair get the same), PD for the hips.
    pub(crate) fn torques(
        &self,
        model: &RobotModel,
        states: &[[JointState; 3]; 4],
        cmd: &Action,
        q_hip: f32,
    ) -> [[f32; 3]; 4] {
        std::array::from_fn(|l| {
            let leg = &model.legs[l];
            std::array::from_fn(|k| match JointGroup::of(leg.leg, k) {
                None => self.hip(q_hip, states[l][k], &leg.joints[k]),
                Some(g) => {
                    let g = g.index();
                    let c = JointCommand { q_d: cmd.q_d[g], qd_d: cmd.qd_d[g], tau_ff: cmd.tau_ff[g] };
                    self.joint(c, states[l][k], &leg.joints[k])
                }
            })
        })
    }
}
