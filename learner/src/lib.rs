//! tgpo's learner core: two-phase SAC plus the ICM in candle (SPEC §7).
//!
//! # Layout
//! - [`config`]: network shapes and hyperparameters, `paper` and default presets.
//! - [`nn`]: the networks, defined once (MLP, tanh-Gaussian policy, Q-network).
//! - [`kernels`]: fused element-wise kernels of the hand-written backward pass.
//! - [`adam`]: Adam with checkpointable moments.
//! - [`sac`]: one phase's SAC update, eq. (3)–(7).
//! - [`icm`]: the curiosity module, eq. (18)–(22).
//! - [`agent`]: both phases and the ICM updated together.
//! - [`checkpoint`]: safetensors save/restore of everything; the policy weights blob for actors.
//! - [`bench`]: the `learner bench` figures.
//! - [`plots`]: the training figures, drawn from a run folder's logs.
//! - [`ablate`]: `learner ablate`, variants trained with the same budget (Fig. 11).

pub mod ablate;
pub mod adam;
pub mod agent;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod error;
pub mod icm;
pub mod kernels;
pub mod nn;
pub mod plots;
pub mod sac;
pub mod service;
