//! The algorithm: two-phase SAC plus the ICM in candle (docs/METHOD.md §7, §8).
//!
//! - [`nn`]: the networks, defined once (MLP, tanh-Gaussian policy, Q-network).
//! - [`kernels`]: fused element-wise kernels of the hand-written backward pass.
//! - [`adam`]: Adam with checkpointable moments.
//! - [`sac`]: one phase's SAC update, eq. (3)–(7).
//! - [`icm`]: the curiosity module, eq. (18)–(22).
//! - [`agent`]: both phases and the ICM updated together.
//! - [`checkpoint`]: safetensors save/restore of everything; the policy weights blob for actors.

pub mod adam;
pub mod agent;
pub mod checkpoint;
pub mod icm;
pub mod kernels;
pub mod nn;
pub mod sac;
