//! The simulated Aliengo: its description, physics and actuators (docs/METHOD.md §2).
//!
//! - [`robot`]: the URDF description, loaded and checked.
//! - [`world`]: the rapier3d world, joint state, torques and contact forces.
//! - `actuator`: eq. (1) with torque clipping and the DC-motor envelope.
//! - [`spaces`]: the joint groups and the action mapping onto eq. (1) (the layouts themselves
//!   are `tgpo_proto::spaces`).
//! - [`variation`]: the perturbed worlds of `[perturb]` (docs/METHOD.md §9).

pub(crate) mod actuator;
pub mod robot;
pub mod spaces;
pub mod variation;
pub mod world;
