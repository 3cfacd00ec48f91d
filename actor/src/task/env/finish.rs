//! The end of an episode: the take-off rewards fixed with p_i, λ and μ (eq. 8, 11, 23, 24),
//! r_stand (docs/METHOD.md §5) and the summary.

use crate::config::{FallCharge, JumpMeasure, PosBaseline, TaskConfig};
use crate::task::reward::{self, Point};

use super::{Episode, EpisodeSummary, Failure, JumpEnv, RewardTerms};

impl JumpEnv {
    /// Fixes the take-off rewards with p_i, λ and μ (eq. 8, 11, 23, 24) and builds the summary.
    pub(super) fn finish(&mut self) {
        let w = &self.cfg.reward;
        let p_d = self.p_d;
        let p_i = self.counted_jump();
        // The previous jump, moved with its target onto this one's: eq. (23) compares the two
        // episodes' errors p_d − p (the same as written when the target is fixed, §10).
        let prev = reward::previous_on_target(self.history, p_d);
        let lambda = reward::lambda_guide(p_d, p_i, prev);
        let g = reward::lambda_effective(lambda, w.lambda, w.lambda_min)
            * reward::mu_factor(p_d, p_i, w.mu, w.delta, w.lambda);
        let (factor, factor_pos) = reward::take_off_factors(w.lambda, g, p_d, p_i, prev);
        let (terms_tf, ret_tf) = self.fix_take_off_rewards(p_i, factor, factor_pos);
        self.pay_stand();
        let (terms_fl, ret_fl) = self.flight_landing_totals();
        self.history = Some((p_i, p_d));
        let (success, failure) = self.verdict();
        let summary = EpisodeSummary {
            seed: self.seed,
            target: p_d,
            steps: self.step,
            jump: p_i,
            flight: self.jump,
            max_height: self.max_height,
            max_forward: self.max_forward,
            lift_off: self.lift_off,
            touch_down: self.touch_down,
            lambda,
            take_off_factor: factor,
            return_take_off: ret_tf,
            return_flight_landing: ret_fl,
            terms_take_off: terms_tf,
            terms_flight_landing: terms_fl,
            success,
            failure,
        };
        self.finished = Some(Episode {
            take_off: std::mem::take(&mut self.take_off),
            flight_landing: std::mem::take(&mut self.flight_landing),
            summary,
        });
    }

    /// The jump p_i of eq. (11), (23) as the reward counts it under `task.jump_measure`.
    fn counted_jump(&self) -> Point {
        let t = &self.cfg.task;
        match (t.jump_measure, self.lift_off) {
            (JumpMeasure::FromLiftOff, None) => [0.0, 0.0],
            // Landed: on four feet, level enough to stand (`task.landed_pitch_deg`).
            // In training with a settle window, also standing through it: the jump the
            // evaluation counts (docs/METHOD.md §6A.5), unless π_fl alone pays for the fall
            // (`task.train_fall_charges`, §5).
            (JumpMeasure::Landed, _)
                if !self.touch_down.is_some_and(|td| landed_level(td.pitch, t))
                    || (!self.eval && !self.settle_ok && t.train_fall_charges == FallCharge::TakeOff) =>
            {
                [0.0, 0.0]
            }
            _ => self.jump,
        }
    }

    /// r_pos of eq. (11) on the last take-off transition, then the take-off factors of eq. (8),
    /// (24) on every take-off reward (`factor` on penalties, `factor_pos` on the rest); returns
    /// the phase's term totals and return.
    fn fix_take_off_rewards(&mut self, p_i: Point, factor: f32, factor_pos: f32) -> (RewardTerms, f32) {
        let w = &self.cfg.reward;
        let p_d = self.p_d;
        if let Some(last) = self.take_off.last_mut() {
            let r_pos = reward::r_pos(p_i, p_d, w);
            let baseline = match w.pos_baseline {
                PosBaseline::None => 0.0,
                PosBaseline::NoJump => reward::r_pos([0.0, 0.0], p_d, w),
            };
            last.terms.pos = w.w_pos * (r_pos - baseline);
        }
        let mut terms_tf = RewardTerms::default();
        let mut ret_tf = 0.0;
        for tr in &mut self.take_off {
            let r = tr.terms.sum();
            tr.reward = if r < 0.0 { factor * r } else { factor_pos * r };
            terms_tf.add(&tr.terms);
            ret_tf += tr.reward;
        }
        (terms_tf, ret_tf)
    }

    /// r_stand (docs/METHOD.md §5): a training landing that stood through the settle window
    /// pays the flight-landing phase's last transition (its touch-down under the stance
    /// command, the window's end under π_fl).
    fn pay_stand(&mut self) {
        let (t, w) = (&self.cfg.task, &self.cfg.reward);
        if !self.eval && t.train_settle_s > 0.0 && self.touch_down.is_some() && self.settle_ok {
            if let Some(last) = self.flight_landing.last_mut() {
                last.terms.stand = w.w_stand;
                last.reward = last.terms.sum();
            }
        }
    }

    /// The flight-landing phase's term totals and return.
    fn flight_landing_totals(&self) -> (RewardTerms, f32) {
        let mut terms_fl = RewardTerms::default();
        let mut ret_fl = 0.0;
        for tr in &self.flight_landing {
            terms_fl.add(&tr.terms);
            ret_fl += tr.reward;
        }
        (terms_fl, ret_fl)
    }

    /// Evaluation only: success (docs/METHOD.md §5) and, when it failed, the first cause seen.
    fn verdict(&self) -> (Option<bool>, Option<Failure>) {
        let success = self.eval.then(|| self.touch_down.is_some() && self.settle_ok);
        let failure = match (success, self.lift_off, self.touch_down) {
            (Some(false), None, _) => Some(Failure::NoLiftOff),
            (Some(false), _, None) => Some(Failure::NoTouchDown),
            (Some(false), ..) => self.fall.clone(),
            _ => None,
        };
        (success, failure)
    }
}

/// A touch-down pitch (rad) inside `task.landed_pitch_deg`: the flight counts as landed.
fn landed_level(pitch: f32, t: &TaskConfig) -> bool {
    let [lo, hi] = t.landed_pitch_deg;
    (lo..=hi).contains(&pitch.to_degrees())
}
