//! The observation (19 values: the robot's 17 and the episode's target, docs/METHOD.md §3,
//! §10) and action (12 values, §4) layouts and the two phases, defined once for every process:
//! the simulator fills them, the networks read them, the wire carries them.

use serde::{Deserialize, Serialize};

use crate::pb;

/// The two phases of Algorithm 1, each with its own SAC agent and replay table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    TakeOff,
    FlightLanding,
}

impl Phase {
    pub const ALL: [Phase; 2] = [Phase::TakeOff, Phase::FlightLanding];

    /// The name used in tables, tensors and logs.
    pub fn name(self) -> &'static str {
        match self {
            Phase::TakeOff => "take_off",
            Phase::FlightLanding => "flight_landing",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

impl From<Phase> for pb::Phase {
    fn from(p: Phase) -> Self {
        match p {
            Phase::TakeOff => pb::Phase::TakeOff,
            Phase::FlightLanding => pb::Phase::FlightLanding,
        }
    }
}

impl TryFrom<pb::Phase> for Phase {
    type Error = pb::Phase;
    fn try_from(p: pb::Phase) -> Result<Self, pb::Phase> {
        match p {
            pb::Phase::TakeOff => Ok(Phase::TakeOff),
            pb::Phase::FlightLanding => Ok(Phase::FlightLanding),
            other => Err(other),
        }
    }
}

/// m·g of the shipped description (24.937 kg × 9.81 m/s²), N: the force scale of observations.
pub const WEIGHT_N: f32 = 244.63;

/// What the policy sees (§3), in physical units (m, m/s, rad, N, rad/s).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Observation {
    /// Trunk COM forward position from the start point.
    pub x: f32,
    /// Trunk COM height above the ground.
    pub z: f32,
    pub v_x: f32,
    pub v_z: f32,
    /// Pitch φ, positive nose up.
    pub pitch: f32,
    /// Fore feet (sum of both): horizontal (forward) and vertical ground reaction force.
    pub fore_fx: f32,
    pub fore_fz: f32,
    /// Rear feet (sum of both).
    pub rear_fx: f32,
    pub rear_fz: f32,
    /// Joint positions by joint group (fore thigh, fore calf, rear thigh, rear calf; the mean
    /// of the group's two joints).
    pub q: [f32; 4],
    /// Joint velocities by joint group.
    pub qd: [f32; 4],
    /// The episode's target p_d = (x_d, z_d) of eq. (11), m: the config's fixed target, or
    /// the one drawn for the episode in the target-conditioned reading (docs/METHOD.md §10).
    pub x_d: f32,
    pub z_d: f32,
}

impl Observation {
    pub const DIM: usize = 19;
    /// The robot's own values, the first of the layout: all a fixed-target policy reads
    /// (`task.target_conditioned = false`); a target-conditioned one reads all [`Self::DIM`].
    pub const ROBOT_DIM: usize = 17;

    /// The names of `to_array()`'s values, in order (exports, tables).
    pub const NAMES: [&'static str; Self::DIM] = [
        "x",
        "z",
        "v_x",
        "v_z",
        "pitch",
        "fore_fx",
        "fore_fz",
        "rear_fx",
        "rear_fz",
        "q_fore_thigh",
        "q_fore_calf",
        "q_rear_thigh",
        "q_rear_calf",
        "qd_fore_thigh",
        "qd_fore_calf",
        "qd_rear_thigh",
        "qd_rear_calf",
        "x_d",
        "z_d",
    ];

    /// Fixed scales that bring each value to O(1) for the networks (**[reading]**, §3):
    /// positions per 0.5 m, velocities per 3 m/s, pitch in rad, forces per m·g, joint angles in
    /// rad, joint rates per 20 rad/s (Table 1's thigh limit), the target per 0.5 m.
    pub const SCALE: [f32; Self::DIM] = {
        const F: f32 = 1.0 / WEIGHT_N;
        [
            2.0,
            2.0,
            1.0 / 3.0,
            1.0 / 3.0,
            1.0,
            F,
            F,
            F,
            F,
            1.0,
            1.0,
            1.0,
            1.0,
            0.05,
            0.05,
            0.05,
            0.05,
            2.0,
            2.0,
        ]
    };

    pub fn to_array(&self) -> [f32; Self::DIM] {
        let (q, qd) = (self.q, self.qd);
        [
            self.x,
            self.z,
            self.v_x,
            self.v_z,
            self.pitch,
            self.fore_fx,
            self.fore_fz,
            self.rear_fx,
            self.rear_fz,
            q[0],
            q[1],
            q[2],
            q[3],
            qd[0],
            qd[1],
            qd[2],
            qd[3],
            self.x_d,
            self.z_d,
        ]
    }

    pub fn from_array(a: &[f32; Self::DIM]) -> Self {
        Self {
            x: a[0],
            z: a[1],
            v_x: a[2],
            v_z: a[3],
            pitch: a[4],
            fore_fx: a[5],
            fore_fz: a[6],
            rear_fx: a[7],
            rear_fz: a[8],
            q: [a[9], a[10], a[11], a[12]],
            qd: [a[13], a[14], a[15], a[16]],
            x_d: a[17],
            z_d: a[18],
        }
    }

    /// The network input: `to_array()` times [`Self::SCALE`].
    pub fn scaled(&self) -> [f32; Self::DIM] {
        let a = self.to_array();
        std::array::from_fn(|i| a[i] * Self::SCALE[i])
    }
}

/// Eq. (1)'s command for the four joint groups: q_d, q̇_d, τ_ff.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Action {
    pub q_d: [f32; 4],
    pub qd_d: [f32; 4],
    pub tau_ff: [f32; 4],
}

impl Action {
    /// Layout of the policy output: q_d (4), q̇_d (4), τ_ff (4), each by joint group.
    pub const DIM: usize = 12;

    /// The names of the policy's outputs, in order.
    pub const NAMES: [&'static str; Self::DIM] = [
        "q_d_fore_thigh",
        "q_d_fore_calf",
        "q_d_rear_thigh",
        "q_d_rear_calf",
        "qd_d_fore_thigh",
        "qd_d_fore_calf",
        "qd_d_rear_thigh",
        "qd_d_rear_calf",
        "tau_ff_fore_thigh",
        "tau_ff_fore_calf",
        "tau_ff_rear_thigh",
        "tau_ff_rear_calf",
    ];
}

/// Observation length (the wire's and the networks').
pub const OBS_DIM: usize = Observation::DIM;
/// Action length.
pub const ACT_DIM: usize = Action::DIM;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observation_round_trips_through_its_array() {
        let a: [f32; Observation::DIM] = std::array::from_fn(|i| i as f32);
        assert_eq!(Observation::from_array(&a).to_array(), a);
    }

    #[test]
    fn phases_map_to_the_wire_and_back() {
        for p in Phase::ALL {
            assert_eq!(Phase::try_from(pb::Phase::from(p)), Ok(p));
        }
        assert!(Phase::try_from(pb::Phase::Unspecified).is_err());
    }
}
