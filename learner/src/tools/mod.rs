//! The learner's offline tools.
//!
//! - [`ablate`]: `learner ablate`, variants trained with the same budget (Fig. 11), over seeds;
//!   `stats`: interquartile means and bootstrap intervals over seeds.
//! - [`plots`]: the training figures, drawn from a run folder's logs (`learner plot`).
//! - [`bench`]: the `learner bench` figures.

pub mod ablate;
pub mod bench;
pub mod plots;
pub(crate) mod stats;
pub mod validations;
