//! tgpo's actor: the simulated Aliengo, the two-phase jumping task of the paper, and the two
//! roles an actor process plays for a learner (training and evaluation).
//!
//! # Layout
//! - [`robot`]: the URDF description, loaded and checked.
//! - [`sim`]: the rapier3d world, joint state, torques and contact forces.
//! - [`actuator`]: eq. (1) with torque clipping and the DC-motor envelope.
//! - [`spaces`]: the joint groups and the action mapping onto eq. (1) (the layouts themselves
//!   are `tgpo_proto::spaces`).
//! - [`reward`]: one function per reward term of the paper, eq. (11)–(17), (23), (24).
//! - [`env`]: the phase state machine of Algorithm 1, transitions and episode summaries.
//! - [`scripted`]: a hand-written open-loop jump.
//! - [`eval`]: the one evaluation routine (test jumps with the mean action) and `actor eval`'s
//!   Table 3 and Fig. 12–14.
//! - [`link`]: the connection to the learner; [`sink`]: where transitions go
//!   (`TransitionSink`); [`weights`]: where weights come from (`WeightSource`).
//! - [`service`]: the training role; [`evaluator`]: the evaluation role.
//! - [`bench`]: the `actor bench` figures.
//! - [`grid`]: `actor eval --grid`, a policy commanded over a grid of targets (§10).
//! - [`variation`], [`perturb_eval`]: the perturbed worlds and `actor eval --perturb`.
//! - [`render`]: the jump in 3D (`actor eval --gif`, the dashboard's frames); [`view`]:
//!   `actor view`, the dashboard's player for a saved policy.
//!
//! The config schema is `tgpo_proto::config`, re-exported as [`config`].

pub mod actuator;
pub mod bench;
pub mod env;
pub mod error;
pub mod eval;
pub mod evaluator;
pub mod grid;
pub mod link;
pub mod n_step;
pub mod perturb_eval;
pub mod render;
pub mod reporter;
pub mod reward;
pub mod robot;
pub mod scripted;
pub mod service;
pub mod sim;
pub mod sink;
pub mod spaces;
pub mod variation;
pub mod view;
pub mod weights;

pub use tgpo_proto::config;
