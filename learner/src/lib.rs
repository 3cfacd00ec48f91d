//! tgpo's learner: two-phase SAC plus the ICM in candle (docs/METHOD.md §7), and the training
//! service around them. It links no simulator: actors step the episodes, the evaluator actor
//! validates each policy and sends the dashboard's test jump with its report.
//!
//! # Layout
//! - [`algo`]: the networks, their updates (SAC per phase, the ICM, Adam) and their
//!   checkpoints.
//! - [`service`]: `learner --config`: the run folder, the training loop, the gRPC services,
//!   the status and its renderings (metrics, text, the dashboard), local actors, checkpoint
//!   sets.
//! - [`tools`]: `learner ablate`, `learner plot`, `learner bench` and the statistics over seeds.
//!
//! The config schema is `tgpo_proto::config`, re-exported as [`config`].

pub mod algo;
pub mod error;
pub mod service;
pub mod tools;

pub use tgpo_proto::config;
