//! What every tgpo process agrees on: the protocol in the wide sense. Below every other crate;
//! nothing here steps a simulation or trains a network.
//!
//! # Layout
//! - [`pb`]: the gRPC messages and services, generated from `proto/tgpo/v1/*.proto`, and
//!   [`FILE_DESCRIPTOR_SET`] for server reflection.
//! - [`spaces`]: the observation (19: the robot's 17 and the target) and action (12) layouts and [`spaces::Phase`].
//! - [`terms`]: the reward terms, by name, in the wire's order.
//! - [`shm`]: the 272-byte shared-memory record and the transitions channel's definition.
//! - [`convert`]: checked conversions between the wire and the record, naming the bad field.
//! - [`codec`]: prost's codec, refusing undecodable messages with INVALID_ARGUMENT.
//! - [`config`]: the one config schema (a TOML file the learner hands to actors).
//! - [`policy`]: the policy weights blob and the policies' forward pass, as actors run them.
//! - [`weights`]: the iceoryx2 channel that carries weights to same-host actors.
//! - [`writer`]: the writers to the replay (shared memory, gRPC); [`net`]: every channel's
//!   timeouts, keepalives, credentials and bounds; [`auth`]: tokens and roles; [`tls`]: TLS
//!   from PEM files.
//! - [`run_paths`]: the files of a run folder, by name.
//! - [`fsx`]: atomic, durable file writes; [`host`]: host identity, peak memory, signals, logs.

pub mod auth;
pub mod codec;
pub mod config;
pub mod convert;
pub mod fsx;
pub mod host;
pub mod http;
pub mod identity;
pub mod listen;
pub mod net;
pub mod policy;
pub mod run_paths;
pub mod shm;
pub mod spaces;
pub mod sync;
pub mod terms;
pub mod tls;
pub mod transport;
pub mod weights;
pub mod writer;

pub use spaces::{ACT_DIM, OBS_DIM};
pub use terms::N_TERMS;

/// Generated code of package `tgpo.v1`.
pub mod pb {
    tonic::include_proto!("tgpo.v1");
}

impl pb::ValidationReport {
    /// The figures over all its jumps, as one kind's are sent (`nominal`, `drawn`).
    pub fn all(&self) -> pb::JumpFigures {
        pb::JumpFigures {
            jumps: self.jumps,
            mean_displacement_m: self.mean_displacement_m,
            mean_height_m: self.mean_height_m,
            success_rate: self.success_rate,
        }
    }
}

/// The encoded `FileDescriptorSet` of every tgpo `.proto` file (for gRPC server reflection).
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/tgpo_descriptor.bin"));

/// Version of the transition layout: bump it whenever [`shm::ShmTransition`] or the meaning of a
/// `Transition` field changes, so that old actors are refused rather than misread.
/// 2: the reward term `stand` (the row's last padding word).
/// 3: the episode's target (x_d, z_d) at the end of both observations (19 values; the
/// target-conditioned reading, docs/METHOD.md §10).
pub const LAYOUT_VERSION: u32 = 3;

/// This build's layout, as sent on the wire.
pub fn layout() -> pb::Layout {
    pb::Layout { version: LAYOUT_VERSION, obs_dim: OBS_DIM as u32, act_dim: ACT_DIM as u32 }
}
