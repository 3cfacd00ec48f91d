//! What an episode produces (docs/METHOD.md §5, §6): its transitions, the lift-off and
//! touch-down moments, the summary and, in evaluation, why a test jump failed.

use serde::{Deserialize, Serialize};

use crate::sim::spaces::{Action, Observation};
use crate::task::reward::Point;

use super::{Phase, RewardTerms};

/// One SAC transition of one phase. Observations are in physical units (see
/// [`Observation::SCALE`] for the network scaling).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub(crate) phase: Phase,
    pub obs: [f32; Observation::DIM],
    pub action: [f32; Action::DIM],
    /// The environment's reward (the take-off factor included; r_c not).
    pub reward: f32,
    pub next_obs: [f32; Observation::DIM],
    /// End of the phase: no bootstrap.
    pub terminal: bool,
    /// Cut by the step limit: bootstrap.
    pub truncated: bool,
    pub terms: RewardTerms,
}

/// The lift-off moment: the end of the take-off phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LiftOff {
    pub step: usize,
    pub v_x: f32,
    pub v_z: f32,
    /// Pitch, rad.
    pub pitch: f32,
}

/// The touch-down moment: the end of the flight-landing phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TouchDown {
    pub step: usize,
    pub(crate) x: f32,
    pub(crate) z: f32,
    /// Pitch, rad.
    pub pitch: f32,
}

/// What one episode did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    pub(crate) seed: u64,
    /// The episode's target p_d = (x_d, z_d), m (drawn per episode under
    /// `task.target_conditioned`, docs/METHOD.md §10).
    #[serde(default)]
    pub target: Point,
    /// Control steps, both phases (the settle window not counted).
    pub steps: usize,
    /// The jump p_i = (x_i, z_i) of eq. (11), (23), m, as the reward counts it.
    pub jump: Point,
    /// The flight as measured (from lift-off under every reading but `paper`), landed or not:
    /// what `actor eval` reports; `jump` may be zero for it (`jump_measure = "landed"`).
    pub flight: Point,
    /// Largest COM height above z_s over the episode, and largest forward COM displacement
    /// from the start point, m (whatever the jump measure).
    pub max_height: f32,
    pub(crate) max_forward: f32,
    pub lift_off: Option<LiftOff>,
    pub touch_down: Option<TouchDown>,
    /// λ of eq. (23) and the factor applied to the take-off penalties (λ_eff·μ-factor; for
    /// `signed`, rewards ≥ 0 get 2 − this when it is below 1).
    pub lambda: f32,
    pub take_off_factor: f32,
    pub return_take_off: f32,
    pub return_flight_landing: f32,
    pub terms_take_off: RewardTerms,
    pub terms_flight_landing: RewardTerms,
    /// Evaluation only: landed on its feet and stood through the settle window (docs/METHOD.md §5).
    pub success: Option<bool>,
    /// Evaluation only: why it did not succeed, the first cause seen.
    pub failure: Option<Failure>,
}

/// Why a test jump failed (docs/METHOD.md §5): the first cause seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Failure {
    /// The take-off deadline passed without a lift-off.
    NoLiftOff,
    /// No touch-down on four feet by step N.
    NoTouchDown,
    /// A body other than the feet touched the ground (at touch-down or in the settle window).
    Contact(String),
    /// The trunk pitched past ±30° in the settle window, degrees (the value that failed).
    Pitch(f32),
    /// The trunk's COM fell below 0.2 m, m.
    Fell(f32),
}

impl Failure {
    /// The cause without its value: `no_lift_off`, `no_touch_down`, `contact`, `pitch`, `fell`.
    pub(crate) fn kind(&self) -> &'static str {
        match self {
            Failure::NoLiftOff => "no_lift_off",
            Failure::NoTouchDown => "no_touch_down",
            Failure::Contact(_) => "contact",
            Failure::Pitch(_) => "pitch",
            Failure::Fell(_) => "fell",
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::NoLiftOff => write!(f, "no lift-off"),
            Failure::NoTouchDown => write!(f, "no touch-down"),
            Failure::Contact(body) => write!(f, "{body} touched the ground"),
            Failure::Pitch(deg) => write!(f, "pitch {deg:.0}°"),
            Failure::Fell(z) => write!(f, "fell (trunk at {z:.2} m)"),
        }
    }
}

/// A finished episode: both phases' transitions, rewards fixed, and its summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub take_off: Vec<Transition>,
    pub flight_landing: Vec<Transition>,
    pub summary: EpisodeSummary,
}

/// What a step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    pub obs: Observation,
    /// The phase whose policy acted in this step.
    pub phase: Phase,
    /// The episode is over; [`JumpEnv::take_episode`](super::JumpEnv::take_episode) returns it.
    pub done: bool,
}
