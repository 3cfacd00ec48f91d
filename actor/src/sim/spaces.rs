//! The joint groups the policy commands and the mapping of its [−1, 1] outputs onto eq. (1)'s
//! command (docs/METHOD.md §4). The observation and action layouts themselves are shared by
//! every process and live in `tgpo_proto::spaces` (re-exported here).

pub use tgpo_proto::spaces::{Action, Observation};

use crate::config::{ActionMapping, TaskConfig};
use crate::sim::robot::{Leg, RobotModel};

/// The four policy-controlled joint groups (planar control, paper §4.2): left and right legs of a pair
/// get the same command. The order is the observation's and the action's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointGroup {
    ForeThigh,
    ForeCalf,
    RearThigh,
    RearCalf,
}

impl JointGroup {
    pub(crate) const ALL: [JointGroup; 4] =
        [JointGroup::ForeThigh, JointGroup::ForeCalf, JointGroup::RearThigh, JointGroup::RearCalf];

    /// The two legs this group drives.
    pub(crate) fn legs(self) -> [Leg; 2] {
        match self {
            JointGroup::ForeThigh | JointGroup::ForeCalf => [Leg::FR, Leg::FL],
            JointGroup::RearThigh | JointGroup::RearCalf => [Leg::RR, Leg::RL],
        }
    }

    /// Index of the joint within a leg (1 thigh, 2 calf).
    pub(crate) fn joint(self) -> usize {
        match self {
            JointGroup::ForeThigh | JointGroup::RearThigh => 1,
            JointGroup::ForeCalf | JointGroup::RearCalf => 2,
        }
    }

    /// The group a leg's thigh (k = 1) or calf (k = 2) belongs to.
    pub(crate) fn of(leg: Leg, k: usize) -> Option<JointGroup> {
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

/// Per-group Table 1 limits and the mapping from the policy's [−1, 1] outputs (docs/METHOD.md §4).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ActionMap {
    pub(crate) mapping: ActionMapping,
    pub(crate) lower: [f32; 4],
    pub(crate) upper: [f32; 4],
    pub(crate) qd_max: [f32; 4],
    pub(crate) tau_max: [f32; 4],
    pub(crate) stance: [f32; 4],
    pub(crate) delta_q: f32,
    pub(crate) s_v: f32,
    pub(crate) s_tau: f32,
}

impl ActionMap {
    pub(crate) fn new(task: &TaskConfig, model: &RobotModel) -> Self {
        let spec = |g: JointGroup| {
            let leg = &model.legs[crate::sim::world::leg_index(g.legs()[0])];
            leg.joints[g.joint()].clone()
        };
        let per = |f: &dyn Fn(&crate::sim::robot::JointSpec) -> f32| JointGroup::ALL.map(|g| f(&spec(g)));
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
    pub(crate) fn stance(&self) -> Action {
        Action { q_d: self.stance, ..Action::default() }
    }

    /// Maps tanh-squashed outputs in [−1, 1] (clamped, NaN read as 0) onto eq. (1)'s command.
    #[expect(clippy::wrong_self_convention, reason = "the command from a unit action, DESIGN.md's name")]
    pub(crate) fn from_unit(&self, a: &[f32; Action::DIM]) -> Action {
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
