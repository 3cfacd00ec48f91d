//! The stage machine of Algorithm 1: the take-off and flight-landing phases, their switching
//! rules and deadlines (docs/METHOD.md §6A.5), and the settle window's standing test (§5).

use rapier3d::math::Vector;

use crate::config::{JumpMeasure, LiftOffRule, PhaseDeadline, SettleAction};
use crate::sim::spaces::{Action, Observation};
use crate::task::reward::{self, TrajErrors};

use super::{Failure, JumpEnv, LiftOff, Phase, RewardTerms, TouchDown};

/// Where the episode is in Algorithm 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Stage {
    TakeOff,
    FlightLanding,
    /// Evaluation only: π_fl keeps acting after touch-down.
    Settle,
    Done,
}

/// Success conditions of the settle window (docs/METHOD.md §5).
const SETTLE_MIN_HEIGHT: f32 = 0.2;
const SETTLE_MAX_PITCH_DEG: f32 = 30.0;

/// What one control step measured, for the stage's rules.
pub(super) struct StepContext {
    pub(super) obs_before: Observation,
    pub(super) contacts: [bool; 4],
    pub(super) com: Vector,
    pub(super) errors: TrajErrors,
    pub(super) last_step: bool,
    pub(super) take_off_due: bool,
}

impl JumpEnv {
    /// Take-off: per-step r_traj; at lift-off (or the deadline) the once-per-phase terms.
    pub(super) fn step_take_off(&mut self, a: &[f32; Action::DIM], c: &StepContext) {
        let (t, w) = (&self.cfg.task, &self.cfg.reward);
        let mut terms = RewardTerms { traj: self.traj_term(&c.errors, Phase::TakeOff), ..Default::default() };
        let (mut terminal, mut truncated) = (false, false);
        let airborne = c.contacts.iter().all(|c| !c);
        let lifted = airborne
            && match t.lift_off {
                LiftOffRule::Paper => true,
                LiftOffRule::Rising => c.com.z > t.z_s && self.obs.v_z > 0.0,
            };
        if lifted || c.take_off_due {
            // Once-per-phase terms at lift-off (or at the cut); r_pos waits for p_i.
            // A missed deadline is charged the no-jump values (at rest, level), so that
            // rearing up or moving at the deadline cannot shrink the charge (§6A.5).
            let failed = !lifted && t.take_off_deadline == PhaseDeadline::Terminal;
            let (v, pitch) =
                if failed { ([0.0, 0.0], 0.0) } else { ([self.obs.v_x, self.obs.v_z], self.obs.pitch) };
            terms.vel = w.w_vel * reward::r_vel(v, self.v_d, w.rho_x, w.rho_z);
            terms.phi_tf = w.w_phi_tf * reward::r_phi_tf(pitch, w.pitch_unit);
        }
        if lifted {
            terminal = true;
            self.lift_off = Some(LiftOff {
                step: self.step,
                v_x: self.obs.v_x,
                v_z: self.obs.v_z,
                pitch: self.obs.pitch,
            });
            self.lift_off_x = c.com.x;
            if t.jump_measure != JumpMeasure::Paper {
                self.jump = [0.0, c.com.z - t.z_s];
            }
            // A lift-off on the episode's last step leaves no step for the flight.
            self.stage = if c.last_step { Stage::Done } else { Stage::FlightLanding };
        } else if c.take_off_due {
            match t.take_off_deadline {
                PhaseDeadline::Terminal => terminal = true,
                PhaseDeadline::Truncate => truncated = true,
            }
            self.stage = Stage::Done;
        }
        let tr = self.transition(Phase::TakeOff, c.obs_before, a, terms, terminal, truncated);
        self.take_off.push(tr);
    }

    /// Flight-landing: per-step r_traj; at touch-down (or N) the landing terms.
    pub(super) fn step_flight_landing(&mut self, a: &[f32; Action::DIM], c: &StepContext) {
        let (t, w) = (&self.cfg.task, &self.cfg.reward);
        let mut terms =
            RewardTerms { traj: self.traj_term(&c.errors, Phase::FlightLanding), ..Default::default() };
        let (mut terminal, mut truncated) = (false, false);
        let landed = c.contacts.iter().all(|c| *c);
        if landed || c.last_step {
            let x_f = self.mean_joint_x(true);
            let x_r = self.mean_joint_x(false);
            // A missed landing deadline is charged r_comx of a tumble (§6A.5's take-off
            // deadline, by the same reasoning): staying up is no way out.
            let missed = !landed && t.landing_deadline == PhaseDeadline::Terminal;
            terms.comx = w.w_comx
                * if missed {
                    -w.comx_empty_penalty
                } else {
                    reward::r_comx(c.com.x, x_r, x_f, w.comx_empty_penalty)
                };
            terms.comz = w.w_comz * reward::r_comz(c.com.z, t.z_s);
            terms.phi_fl = w.w_phi_fl * reward::r_phi_fl(self.obs.pitch, w.pitch_unit);
        }
        if landed {
            self.touch_down =
                Some(TouchDown { step: self.step, x: self.obs.x, z: self.obs.z, pitch: self.obs.pitch });
            let settle_s = if self.eval { t.settle_s } else { t.train_settle_s };
            if settle_s > 0.0 {
                self.stage = Stage::Settle;
                self.settle_left = (settle_s / self.cfg.sim.control_dt).round() as usize;
                self.judge_standing();
            } else {
                self.stage = Stage::Done;
            }
            // In training with π_fl acting the landing subphase goes on through the settle
            // window; held by the stance command, the phase ends here.
            terminal = self.eval || self.stance_settles() || self.stage == Stage::Done;
        } else if c.last_step {
            match t.landing_deadline {
                PhaseDeadline::Terminal => terminal = true,
                PhaseDeadline::Truncate => truncated = true,
            }
            self.stage = Stage::Done;
        }
        let tr = self.transition(Phase::FlightLanding, c.obs_before, a, terms, terminal, truncated);
        self.flight_landing.push(tr);
    }

    /// The settle window after touch-down: standing is judged (evaluation) or trained
    /// (training's landing subphase).
    pub(super) fn step_settle(&mut self, a: &[f32; Action::DIM], c: &StepContext) {
        self.step -= 1; // the settle window is not part of the episode's N steps
        self.judge_standing();
        self.settle_left = self.settle_left.saturating_sub(1);
        let fell = !self.settle_ok;
        if self.settle_left == 0 || (fell && !self.eval) {
            self.stage = Stage::Done;
        }
        if !self.eval && !self.stance_settles() {
            // Training's landing subphase: per-step r_traj; a fall ends it, charged
            // r_comx of a tumble; standing through the window ends it.
            let w = &self.cfg.reward;
            let mut terms =
                RewardTerms { traj: self.traj_term(&c.errors, Phase::FlightLanding), ..Default::default() };
            if fell {
                terms.comx = -w.w_comx * w.comx_empty_penalty;
            }
            let done = self.stage == Stage::Done;
            let tr = self.transition(Phase::FlightLanding, c.obs_before, a, terms, done, false);
            self.flight_landing.push(tr);
        }
    }

    /// The settle window is held by the stance command (`task.settle_action = "stance"`), in
    /// evaluation and in training alike; its steps are then no one's transitions.
    pub(super) fn stance_settles(&self) -> bool {
        self.cfg.task.settle_action == SettleAction::Stance
    }

    /// The settle window's standing test: trunk above 0.2 m, |pitch| < 30°, only feet touching.
    /// A failure is kept (the first one) and ends standing for the episode.
    fn judge_standing(&mut self) {
        if !self.settle_ok {
            return;
        }
        let (z, pitch) = (self.sim.trunk_com().z, self.sim.pitch().to_degrees());
        self.fall = if z <= SETTLE_MIN_HEIGHT {
            Some(Failure::Fell(z))
        } else if pitch.abs() >= SETTLE_MAX_PITCH_DEG {
            Some(Failure::Pitch(pitch))
        } else {
            self.sim.non_foot_ground_contact().map(Failure::Contact)
        };
        self.settle_ok = self.fall.is_none();
    }
}
