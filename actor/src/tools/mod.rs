//! The offline tools that run a saved policy.
//!
//! - [`eval`]: the one evaluation routine (test jumps with the mean action) and `actor eval`'s
//!   Table 3 and Fig. 12–14.
//! - [`grid`]: `actor eval --grid`, a policy commanded over a grid of targets (§10).
//! - [`perturb_eval`]: `actor eval --perturb`.
//! - [`render`]: the jump in 3D (`actor eval --gif`, the frames the evaluator sends the
//!   dashboard); [`view`]: `actor view`, the dashboard's player for a saved policy.
//! - [`onnx`]: `actor export-onnx`, both policies as ONNX graphs.
//! - [`bench`]: the `actor bench` figures.

pub mod bench;
pub mod eval;
pub mod grid;
pub mod onnx;
pub mod perturb_eval;
pub mod render;
pub mod view;
