//! The reward terms of one transition, by the paper's symbols, in the one order the wire and
//! the shared-memory record use (`tgpo.v1.RewardTerms`).

use serde::{Deserialize, Serialize};

use crate::pb;

/// The weighted reward terms of one transition (before the take-off factor λ·μ): the reward is
/// `factor · sum()` for take-off, `sum()` for flight-landing. r_c is added by the learner.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RewardTerms {
    /// ω_pos r_pos, eq. (11).
    pub pos: f32,
    /// ω_vel r_vel, eq. (12).
    pub vel: f32,
    /// ω_traj r_traj, eq. (13) (scaled per docs/METHOD.md §6A.1 in the default reading).
    pub traj: f32,
    /// ω_φtf r_φtf, eq. (14).
    pub phi_tf: f32,
    /// ω_comx r_comx, eq. (15).
    pub comx: f32,
    /// ω_comz r_comz, eq. (16).
    pub comz: f32,
    /// ω_φfl r_φfl, eq. (17).
    pub phi_fl: f32,
    /// ω_stand r_stand: **[reading]**, not in the paper (docs/METHOD.md §5): paid to the
    /// landing when it stands through training's settle window.
    pub stand: f32,
}

impl RewardTerms {
    /// How many terms there are.
    pub const N: usize = 8;
    /// Their names, in the order of [`Self::to_array`].
    pub const NAMES: [&'static str; Self::N] =
        ["pos", "vel", "traj", "phi_tf", "comx", "comz", "phi_fl", "stand"];

    pub fn to_array(&self) -> [f32; Self::N] {
        [self.pos, self.vel, self.traj, self.phi_tf, self.comx, self.comz, self.phi_fl, self.stand]
    }

    pub fn from_array(a: [f32; Self::N]) -> Self {
        let [pos, vel, traj, phi_tf, comx, comz, phi_fl, stand] = a;
        Self { pos, vel, traj, phi_tf, comx, comz, phi_fl, stand }
    }

    pub fn sum(&self) -> f32 {
        self.to_array().iter().sum()
    }

    pub fn add(&mut self, o: &RewardTerms) {
        let (a, b) = (self.to_array(), o.to_array());
        *self = Self::from_array(std::array::from_fn(|i| a[i] + b[i]));
    }
}

impl From<RewardTerms> for pb::RewardTerms {
    fn from(t: RewardTerms) -> Self {
        let RewardTerms { pos, vel, traj, phi_tf, comx, comz, phi_fl, stand } = t;
        pb::RewardTerms { pos, vel, traj, phi_tf, comx, comz, phi_fl, stand }
    }
}

impl From<pb::RewardTerms> for RewardTerms {
    fn from(t: pb::RewardTerms) -> Self {
        let pb::RewardTerms { pos, vel, traj, phi_tf, comx, comz, phi_fl, stand } = t;
        RewardTerms { pos, vel, traj, phi_tf, comx, comz, phi_fl, stand }
    }
}

/// Terms carried per transition.
pub const N_TERMS: usize = RewardTerms::N;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_array_order_is_the_names_order() {
        let t = RewardTerms {
            pos: 1.0,
            vel: 2.0,
            traj: 3.0,
            phi_tf: 4.0,
            comx: 5.0,
            comz: 6.0,
            phi_fl: 7.0,
            stand: 8.0,
        };
        assert_eq!(t.to_array(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        assert_eq!(RewardTerms::from(pb::RewardTerms::from(t)), t);
        assert_eq!(t.sum(), 36.0);
    }
}
