//! tgpo's actor: the simulated Aliengo, the two-phase jumping task of the paper, the two roles
//! an actor process plays for a learner (training and evaluation), and the offline tools that
//! run a saved policy.
//!
//! # Layout
//! - [`sim`]: the robot and its physics: the URDF description, the rapier3d world, the
//!   actuator model of eq. (1), the joint groups and action mapping, the perturbed worlds.
//! - [`task`]: the jumping task on top: the phase state machine of Algorithm 1, the reward
//!   terms, n-step returns, a scripted jump.
//! - [`role`]: what an actor process does for a learner: its link, where transitions go
//!   (`TransitionSink`), where weights come from (`WeightSource`), the training role and the
//!   evaluator.
//! - [`tools`]: `actor eval` (and `--grid`, `--perturb`, `--gif`), `actor view`,
//!   `actor export-onnx`, `actor bench`.
//!
//! The config schema is `tgpo_proto::config`, re-exported as [`config`].

pub mod error;
pub mod role;
pub mod sim;
pub mod task;
pub mod tools;

pub use tgpo_proto::config;
