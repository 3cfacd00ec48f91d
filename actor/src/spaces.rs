//! The observation (17 values, SPEC §3) and action (12 values, SPEC §4) layouts, defined once.

use crate::config::{ActionMapping, TaskConfig};
use crate::robot::{Leg, RobotModel};

/// The four policy-controlled joint groups (planar control, §4.2): left and right legs of a pair
/// get the same command. The order is the observation's and the action's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointGroup {
    ForeThigh,
    ForeCalf,
    RearThigh,
    RearCalf,
}

impl JointGroup {
    pub const ALL: [JointGroup; 4] =
        [JointGroup::ForeThigh, JointGroup::ForeCalf, JointGroup::RearThigh, JointGroup::RearCalf];

    /// The two legs this group drives.
    pub fn legs(self) -> [Leg; 2] {
        match self {
            JointGroup::ForeThigh | JointGroup::ForeCalf => [Leg::FR, Leg::FL],
            JointGroup::RearThigh | JointGroup::RearCalf => [Leg::RR, Leg::RL],
        }
    }

    /// Index of the joint within a leg (1 thigh, 2 calf).
    pub fn joint(self) -> usize {
        match self {
            JointGroup::ForeThigh | JointGroup::RearThigh => 1,
            JointGroup::ForeCalf | JointGroup::RearCalf => 2,
        }
    }

    /// The group a leg's thigh (k = 1) or calf (k = 2) belongs to.
    pub fn of(leg: Leg, k: usize) -> Option<JointGroup> {
        match (leg.is_fore(), k) {
            (true, 1) => Some(JointGroup::ForeThigh),
            (true, 2) => Some(JointGroup::ForeCalf),
            (false, 1) => Some(JointGroup::RearThigh),
            (false, 2) => Some(JointGroup::RearCalf),
            _ => None,
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// m·g of the shipped description (24.937 kg × 9.81 m/s²), N: the force scale of observations.
pub const WEIGHT_N: f32 = 244.63;

/// What the policy sees, SPEC §3, in physical units (m, m/s, rad, N, rad/s).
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
    /// Joint positions by [`JointGroup`] (mean of the group's two joints).
    pub q: [f32; 4],
    /// Joint velocities by [`JointGroup`].
    pub qd: [f32; 4],
}

impl Observation {
    pub const DIM: usize = 17;

    /// Fixed scales that bring each value to O(1) for the networks (**[reading]**, SPEC §3):
    /// positions per 0.5 m, velocities per 3 m/s, pitch in rad, forces per m·g, joint angles in
    /// rad, joint rates per 20 rad/s (Table 1's thigh limit).
    pub const SCALE: [f32; Self::DIM] = {
        const F: f32 = 1.0 / WEIGHT_N;
        [2.0, 2.0, 1.0 / 3.0, 1.0 / 3.0, 1.0, F, F, F, F, 1.0, 1.0, 1.0, 1.0, 0.05, 0.05, 0.05, 0.05]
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
    /// Layout of the policy output: q_d (4), q̇_d (4), τ_ff (4), each by [`JointGroup`].
    pub const DIM: usize = 12;
}

/// Per-group Table 1 limits and the mapping from the policy's [−1, 1] outputs (SPEC §4).
#[derive(Debug, Clone, PartialEq)]
pub struct ActionMap {
    pub mapping: ActionMapping,
    pub lower: [f32; 4],
    pub upper: [f32; 4],
    pub qd_max: [f32; 4],
    pub tau_max: [f32; 4],
    pub stance: [f32; 4],
    pub delta_q: f32,
    pub s_v: f32,
    pub s_tau: f32,
}

impl ActionMap {
    pub fn new(task: &TaskConfig, model: &RobotModel) -> Self {
        let spec = |g: JointGroup| {
            let leg = &model.legs[crate::sim::leg_index(g.legs()[0])];
            leg.joints[g.joint()].clone()
        };
        let per = |f: &dyn Fn(&crate::robot::JointSpec) -> f32| JointGroup::ALL.map(|g| f(&spec(g)));
        let stance =
            JointGroup::ALL.map(|g| if g.joint() == 1 { task.stance_thigh } else { task.stance_calf });
        Self {
            mapping: task.action_mapping,
            lower: per(&|j| j.lower),
            upper: per(&|j| j.upper),
            qd_max: per(&|j| j.velocity),
            tau_max: per(&|j| j.effort),
            stance,
            delta_q: task.delta_q,
            s_v: task.s_v,
            s_tau: task.s_tau,
        }
    }

    /// The stance command: q_d = the stance angles, no velocity or feed-forward torque.
    pub fn stance(&self) -> Action {
        Action { q_d: self.stance, ..Action::default() }
    }

    /// Maps tanh-squashed outputs in [−1, 1] (clamped, NaN read as 0) onto eq. (1)'s command.
    pub fn from_unit(&self, a: &[f32; Action::DIM]) -> Action {
        let u = |i: usize| if a[i].is_nan() { 0.0 } else { a[i].clamp(-1.0, 1.0) };
        let mut out = Action::default();
        for g in 0..4 {
            let (aq, av, at) = (u(g), u(4 + g), u(8 + g));
            match self.mapping {
                ActionMapping::Paper => {
                    out.q_d[g] = self.lower[g] + 0.5 * (aq + 1.0) * (self.upper[g] - self.lower[g]);
                    out.qd_d[g] = av * self.qd_max[g];
                    out.tau_ff[g] = at * self.tau_max[g];
                }
                ActionMapping::Stance => {
                    out.q_d[g] = (self.stance[g] + aq * self.delta_q).clamp(self.lower[g], self.upper[g]);
                    out.qd_d[g] = av * self.qd_max[g] * self.s_v;
                    out.tau_ff[g] = at * self.tau_max[g] * self.s_tau;
                }
            }
        }
        out
    }
}

// The wire layout (tgpo-proto) carries these lengths in fixed-size records.
const _: () = assert!(Observation::DIM == tgpo_proto::OBS_DIM && Action::DIM == tgpo_proto::ACT_DIM);
