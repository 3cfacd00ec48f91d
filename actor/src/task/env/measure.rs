//! What one control step does to the robot and what it measures: the physics substeps under
//! eq. (1), the observation (docs/METHOD.md §3), foot contacts and the r_traj errors of eq. (13).

use rapier3d::math::Vector;

use crate::config::{JumpMeasure, TrajScale};
use crate::sim::robot::Leg;
use crate::sim::spaces::{Action, JointGroup, Observation};
use crate::task::reward::{self, TrajErrors, TrajNorm};

use super::{JumpEnv, Phase, Stage};

impl JumpEnv {
    fn per_step(&self, r: f32) -> f32 {
        match self.cfg.reward.traj_scale {
            TrajScale::NormalizedDt => r * self.cfg.sim.control_dt,
            TrajScale::Paper => r,
        }
    }

    fn traj_norm(&self) -> Option<&TrajNorm> {
        match self.cfg.reward.traj_scale {
            TrajScale::NormalizedDt => Some(&self.norm),
            TrajScale::Paper => None,
        }
    }

    /// Holds the command for one control period; returns the mean |τ| per joint group.
    pub(super) fn run_physics(&mut self, cmd: &Action) -> [f32; 4] {
        let n = self.cfg.sim.substeps();
        let t = &self.cfg.task;
        let mut tau_abs = [0.0f32; 4];
        let track_jump = match t.jump_measure {
            JumpMeasure::Paper => true,
            JumpMeasure::FromLiftOff | JumpMeasure::Landed => self.stage == Stage::FlightLanding,
        };
        for _ in 0..n {
            let states = self.sim.joint_states();
            let tau = self.actuator.torques(&self.model, &states, cmd, t.stance_hip);
            for (leg, leg_tau) in self.model.legs.iter().zip(&tau) {
                for (k, v) in leg_tau.iter().enumerate().skip(1) {
                    let g = JointGroup::of(leg.leg, k).expect("thigh and calf belong to a group").index();
                    tau_abs[g] += 0.5 * v.abs();
                }
            }
            // The joints' own losses act besides the motors (zero in the nominal model).
            let applied: [[f32; 3]; 4] = std::array::from_fn(|l| {
                std::array::from_fn(|k| tau[l][k] + self.actuator.loss(states[l][k].qd))
            });
            self.sim.set_joint_torques(&applied);
            self.sim.step();
            self.last_torques = tau;
            self.last_states = states;
            let com = self.sim.trunk_com();
            self.max_height = self.max_height.max(com.z - t.z_s);
            self.max_forward = self.max_forward.max(com.x - self.x0);
            if track_jump && self.stage != Stage::Settle {
                let x_ref = if t.jump_measure == JumpMeasure::Paper { self.x0 } else { self.lift_off_x };
                self.jump[0] = self.jump[0].max(com.x - x_ref);
                self.jump[1] = self.jump[1].max(com.z - t.z_s);
            }
        }
        tau_abs.map(|v| v / n as f32)
    }

    /// The observation, given this step's foot forces.
    pub(super) fn observe(&self, f: &[Vector; 4]) -> Observation {
        let com = self.sim.trunk_com();
        let v = self.sim.trunk_velocity();
        let states = self.sim.joint_states();
        let mut o = Observation {
            x: com.x - self.x0,
            z: com.z,
            v_x: v.x,
            v_z: v.z,
            pitch: self.sim.pitch(),
            x_d: self.p_d[0],
            z_d: self.p_d[1],
            ..Default::default()
        };
        for (l, leg) in Leg::ALL.iter().enumerate() {
            if leg.is_fore() {
                o.fore_fx += f[l].x;
                o.fore_fz += f[l].z;
            } else {
                o.rear_fx += f[l].x;
                o.rear_fz += f[l].z;
            }
            for (k, s) in states[l].iter().enumerate().skip(1) {
                let g = JointGroup::of(*leg, k).expect("thigh and calf belong to a group").index();
                o.q[g] += 0.5 * s.q;
                o.qd[g] += 0.5 * s.qd;
            }
        }
        o
    }

    /// Per-foot contact: normal force above the threshold.
    pub fn contacts(&self) -> [bool; 4] {
        self.contact_flags(&self.sim.foot_forces())
    }

    pub(super) fn contact_flags(&self, forces: &[Vector; 4]) -> [bool; 4] {
        forces.map(|f| f.z > self.cfg.task.contact_threshold)
    }

    pub(super) fn traj_errors(&self, cmd: &Action, tau_mean: &[f32; 4]) -> TrajErrors {
        TrajErrors {
            q: std::array::from_fn(|g| (cmd.q_d[g] - self.obs.q[g]).abs()),
            qd: std::array::from_fn(|g| (cmd.qd_d[g] - self.obs.qd[g]).abs()),
            tau: *tau_mean,
        }
    }

    /// ω_traj r_traj of a phase, eq. (13), scaled per step as the config reads it.
    pub(super) fn traj_term(&self, errors: &TrajErrors, phase: Phase) -> f32 {
        let w = &self.cfg.reward;
        let (weight, eps) = match phase {
            Phase::TakeOff => (w.w_traj_tf, (w.eps_q_tf, w.eps_qd_tf, w.eps_tau_tf)),
            Phase::FlightLanding => (w.w_traj_fl, (w.eps_q_fl, w.eps_qd_fl, w.eps_tau_fl)),
        };
        weight * self.per_step(reward::r_traj(errors, eps.0, eps.1, eps.2, self.traj_norm()))
    }

    /// x̄_f or x̄_r of eq. (15): mean forward position of the thigh and calf joints of the pair.
    pub(super) fn mean_joint_x(&self, fore: bool) -> f32 {
        let mut sum = 0.0;
        let mut n = 0.0;
        for leg in Leg::ALL.into_iter().filter(|l| l.is_fore() == fore) {
            for k in 1..3 {
                sum += self.sim.joint_position(leg, k).x;
                n += 1.0;
            }
        }
        sum / n
    }
}
