//! The shared-memory record: one transition as a fixed-size, pointer-free C struct, so that an
//! iceoryx2 sample is a slice of them and the replay tables store them as they arrive.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

use crate::{ACT_DIM, LAYOUT_VERSION, N_TERMS, OBS_DIM};

/// `tgpo.v1.Transition` as a 256-byte row. `phase` holds the `tgpo.v1.Phase` value; flags are
/// 0 or 1. iceoryx2 compares type name, size and alignment when a port opens the service, so a
/// process built with another layout cannot connect.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[repr(C)]
pub struct ShmTransition {
    pub obs: [f32; OBS_DIM],
    pub action: [f32; ACT_DIM],
    pub reward: f32,
    /// pos, vel, traj, phi_tf, comx, comz, phi_fl (`tgpo.v1.RewardTerms` order).
    pub terms: [f32; N_TERMS],
    pub next_obs: [f32; OBS_DIM],
    pub phase: u32,
    pub terminal: u8,
    pub truncated: u8,
    pub _pad0: [u8; 2],
    pub actor_id: u32,
    pub env_id: u32,
    pub step: u32,
    pub _pad1: u32,
    pub episode_id: u64,
    pub policy_version: u64,
}

const _: () = assert!(std::mem::size_of::<ShmTransition>() == 256);

impl Default for ShmTransition {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

/// The user header of every shared-memory sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct ShmHeader {
    /// [`LAYOUT_VERSION`] of the sender.
    pub layout_version: u32,
    pub actor_id: u32,
    /// The sender's batch number (per publisher, from 0).
    pub seq: u64,
}

impl ShmHeader {
    pub fn new(actor_id: u32, seq: u64) -> Self {
        Self { layout_version: LAYOUT_VERSION, actor_id, seq }
    }
}

impl Default for ShmHeader {
    fn default() -> Self {
        Self::new(0, 0)
    }
}
