//! A hand-written open-loop jump (default action mapping): crouch, then extend both knees at
//! full speed and torque with a little forward thigh torque; once airborne, hold the stance
//! command to land. Proof that Aliengo can jump under Table 1's limits, and a fixed reference
//! for tests.

use crate::sim::spaces::Action;
use crate::task::env::{Episode, JumpEnv, Phase};

/// Control steps spent crouching before the push.
pub const CROUCH_STEPS: usize = 10;
/// Thighs forward-up, calves folding: lowers the trunk.
pub const CROUCH: [f32; Action::DIM] = [0.5, -1.0, 0.5, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
/// Knees extend at full rate and torque; thigh torque pushes forward.
pub const EXTEND: [f32; Action::DIM] = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.3, 1.0, 0.3, 1.0];
/// The stance command.
pub const HOLD: [f32; Action::DIM] = [0.0; Action::DIM];

/// The scripted action for control step `step` of the episode in phase `phase`.
pub fn action(step: usize, phase: Option<Phase>) -> [f32; Action::DIM] {
    match phase {
        Some(Phase::TakeOff) if step < CROUCH_STEPS => CROUCH,
        Some(Phase::TakeOff) => EXTEND,
        _ => HOLD,
    }
}

/// Runs one scripted episode from the current reset; `on_step` sees each step's result and
/// the feet's contact state. Returns the finished episode.
pub fn run(env: &mut JumpEnv, mut on_step: impl FnMut(&crate::task::env::StepResult, [bool; 4])) -> Episode {
    let mut step = 0;
    loop {
        let r = env.step(&action(step, env.phase()));
        on_step(&r, env.contacts());
        step += 1;
        if r.done {
            break;
        }
    }
    env.take_episode().expect("a finished episode after done")
}
