//! tgpo's actor: the simulated Aliengo and the two-phase jumping task of the paper.
//!
//! # Layout
//! - [`config`]: the environment's TOML schema, defaults from SPEC.md, the `paper` preset.
//! - [`robot`]: the URDF description, loaded and checked.
//! - [`sim`]: the rapier3d world, joint state, torques and contact forces.
//! - [`actuator`]: eq. (1) with torque clipping and the DC-motor envelope.
//! - [`spaces`]: the observation (17) and action (12) layouts.
//! - [`reward`]: one function per reward term of the paper, eq. (11)–(17), (23), (24).
//! - [`env`]: the phase state machine of Algorithm 1, transitions and episode summaries.
//! - [`scripted`]: a hand-written open-loop jump.
//! - [`eval`]: `actor eval`: Table 3, Fig. 12–14 from test jumps.
//! - [`policy`]: the two phases' policies as actors run them, read from the weights blob.
//! - [`service`]: `actor --learner-addr`: episodes with the current policies, to the replay; [`weights`]: weights over iceoryx2.
//! - [`bench`]: the `actor bench` figures.

pub mod actuator;
pub mod bench;
pub mod config;
pub mod env;
pub mod error;
pub mod eval;
pub mod policy;
pub mod reward;
pub mod robot;
pub mod scripted;
pub mod service;
pub mod sim;
pub mod spaces;
pub mod weights;
