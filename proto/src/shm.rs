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

/// The replay's answer to one shared-memory batch: what was stored and, if anything was
/// refused, the first refusal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct ShmAck {
    /// The batch's `ShmHeader::seq`.
    pub seq: u64,
    /// Rows stored in the tables.
    pub accepted: u32,
    /// Rows refused (nothing of them stored).
    pub refused: u32,
    /// Index of the first refused row (meaningless when `refused` is 0).
    pub first_refused: u32,
    /// Its field, NUL-padded UTF-8 (e.g. "obs[5]").
    pub first_field: [u8; 28],
}

impl ShmAck {
    pub fn new(seq: u64, accepted: u32, refused: u32, first: Option<(u32, &str)>) -> Self {
        let mut first_field = [0u8; 28];
        let (first_refused, name) = first.unwrap_or((0, ""));
        let n = name.len().min(first_field.len());
        first_field[..n].copy_from_slice(&name.as_bytes()[..n]);
        Self { seq, accepted, refused, first_refused, first_field }
    }

    /// The first refused field's name.
    pub fn first_field(&self) -> &str {
        let end = self.first_field.iter().position(|b| *b == 0).unwrap_or(self.first_field.len());
        std::str::from_utf8(&self.first_field[..end]).unwrap_or("?")
    }
}

impl Default for ShmAck {
    fn default() -> Self {
        Self::new(0, 0, 0, None)
    }
}
