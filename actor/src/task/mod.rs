//! The jumping task on the simulated robot (docs/METHOD.md §3–§6).
//!
//! - [`env`]: the phase state machine of Algorithm 1, transitions and episode summaries.
//! - [`reward`]: one function per reward term of the paper, eq. (11)–(17), (23), (24).
//! - `n_step`: n-step returns of a phase's transitions.
//! - [`scripted`]: a hand-written open-loop jump.

pub mod env;
pub(crate) mod n_step;
pub mod reward;
pub mod scripted;
