//! The shared-memory record: one transition as a fixed-size, pointer-free C struct, so that an
//! iceoryx2 sample is a slice of them and the replay tables store them as they arrive.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

use crate::{ACT_DIM, LAYOUT_VERSION, N_TERMS, OBS_DIM};

/// `tgpo.v1.Transition` as a 272-byte row. `phase` holds the `tgpo.v1.Phase` value; flags are
/// 0 or 1. iceoryx2 compares type name, size and alignment when a port opens the service, so a
/// process built with another layout cannot connect.
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[repr(C)]
pub struct ShmTransition {
    pub obs: [f32; OBS_DIM],
    pub action: [f32; ACT_DIM],
    pub reward: f32,
    /// pos, vel, traj, phi_tf, comx, comz, phi_fl, stand (`tgpo.v1.RewardTerms` order).
    pub terms: [f32; N_TERMS],
    pub next_obs: [f32; OBS_DIM],
    pub phase: u32,
    pub terminal: u8,
    pub truncated: u8,
    pub _pad0: [u8; 2],
    pub actor_id: u32,
    pub env_id: u32,
    pub step: u32,
    pub episode_id: u64,
    pub policy_version: u64,
}

const _: () = assert!(std::mem::size_of::<ShmTransition>() == 272);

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

// ---- The transitions channel: one request-response service (a request is a slice of up to
// [`MAX_ROWS_PER_SAMPLE`] rows with a [`ShmHeader`], answered by a [`ShmAck`] once stored) and an
// event service of the same name that wakes the replay's server thread. Writers
// (`crate::writer::ShmWriter`) and the replay's ingest open it with these same settings.

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, request_response};
use std::time::Duration;

pub type Svc = ipc::Service;
/// The transitions service's port factory.
pub type Transitions = request_response::PortFactory<Svc, [ShmTransition], ShmHeader, ShmAck, ()>;
pub type Pending = PendingResponse<Svc, [ShmTransition], ShmHeader, ShmAck, ()>;

/// Rows in one shared-memory request (1.06 MiB).
pub const MAX_ROWS_PER_SAMPLE: usize = 4096;
/// Requests a writer keeps in flight before it waits for the oldest answer.
pub const WINDOW: usize = 8;
pub const MAX_CLIENTS: usize = 64;
pub const MAX_NODES: usize = 128;
/// How long a writer waits for a replay server to take a request.
pub const DELIVERY_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a writer waits for the answer of a connected server (the rate limiter may hold
/// inserts while a slow learner catches up).
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(600);

/// A shared-memory service that cannot be opened or used: its name and what went wrong.
#[derive(Debug, thiserror::Error)]
#[error("shared memory (iceoryx2) service `{service}`: {message}")]
pub struct ShmError {
    pub service: String,
    pub message: String,
}

pub fn shm_err(service: &str, e: impl std::fmt::Debug) -> ShmError {
    ShmError { service: service.into(), message: format!("{e:?}") }
}

/// This process's iceoryx2 node (signals are left to the process).
pub fn node(service: &str) -> Result<Node<Svc>, ShmError> {
    // iceoryx2 warns on every start that it has no config file; its defaults are what we use.
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| set_log_level(LogLevel::Error));
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| shm_err(service, e))
}

/// Both services, opened (or created) with the same settings by every side.
pub fn open(node: &Node<Svc>, service: &str) -> Result<(Transitions, event::PortFactory<Svc>), ShmError> {
    let name = ServiceName::new(service).map_err(|e| shm_err(service, e))?;
    let rr = node
        .service_builder(&name)
        .request_response::<[ShmTransition], ShmAck>()
        .request_user_header::<ShmHeader>()
        .max_clients(MAX_CLIENTS)
        // One server: iceoryx2 delivers a request to every server, so a second replay on the
        // same service would store every row twice; it fails at start instead.
        .max_servers(1)
        .max_nodes(MAX_NODES)
        .max_active_requests_per_client(WINDOW)
        .max_response_buffer_size(2)
        .enable_fire_and_forget_requests(false)
        .open_or_create()
        .map_err(|e| shm_err(service, e))?;
    let events = node
        .service_builder(&name)
        .event()
        .max_notifiers(MAX_CLIENTS)
        .max_listeners(4)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| shm_err(service, e))?;
    Ok((rr, events))
}
