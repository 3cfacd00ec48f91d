//! tgpo's learner: two-phase SAC plus the ICM in candle (docs/METHOD.md §7), and the training
//! service around them. It links no simulator: actors step the episodes, the evaluator actor
//! validates each policy and sends the dashboard's test jump with its report.
//!
//! # Layout
//! - [`nn`]: the networks, defined once (MLP, tanh-Gaussian policy, Q-network).
//! - [`kernels`]: fused element-wise kernels of the hand-written backward pass.
//! - [`adam`]: Adam with checkpointable moments.
//! - [`sac`]: one phase's SAC update, eq. (3)–(7).
//! - [`icm`]: the curiosity module, eq. (18)–(22).
//! - [`agent`]: both phases and the ICM updated together.
//! - [`checkpoint`]: safetensors save/restore of everything; the policy weights blob for actors.
//! - [`service`]: `learner --config`: training loop, gRPC services, metrics, the dashboard,
//!   local actors.
//! - [`run_dir`]: the run folder and every file in it.
//! - [`plots`]: the training figures, drawn from a run folder's logs.
//! - [`ablate`]: `learner ablate`, variants trained with the same budget (Fig. 11), over
//!   seeds; [`stats`]: interquartile means and bootstrap intervals over seeds.
//! - [`bench`]: the `learner bench` figures.
//!
//! The config schema is `tgpo_proto::config`, re-exported as [`config`].

pub mod ablate;
pub mod adam;
pub mod agent;
pub mod bench;
pub mod checkpoint;
pub mod checkpoint_set;
pub mod error;
pub mod icm;
pub mod kernels;
pub mod nn;
pub mod plots;
pub mod run_dir;
pub mod sac;
pub mod service;
pub mod stats;

pub use tgpo_proto::config;
