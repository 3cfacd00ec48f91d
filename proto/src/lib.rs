//! tgpo's wire contract: the gRPC messages and services (`proto/tgpo/v1/*.proto`) and the
//! fixed-size record that travels over shared memory. No other crate redefines a message.
//!
//! Layout:
//! - [`pb`]: prost/tonic code generated from the `.proto` files, and [`FILE_DESCRIPTOR_SET`]
//!   for server reflection.
//! - [`shm`]: [`shm::ShmTransition`], the `#[repr(C)]` iceoryx2 payload (the same field names as
//!   `tgpo.v1.Transition`), and the header every shared-memory sample carries.
//! - [`codec`]: prost's codec, refusing undecodable messages with INVALID_ARGUMENT and counting them.
//! - [`convert`]: checked conversions between the two, naming the field that is wrong.

pub mod codec;
pub mod convert;
pub mod shm;

/// Generated code of package `tgpo.v1`.
pub mod pb {
    tonic::include_proto!("tgpo.v1");
}

/// The encoded `FileDescriptorSet` of every tgpo `.proto` file (for gRPC server reflection).
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/tgpo_descriptor.bin"));

/// Version of the transition layout: bump it whenever [`shm::ShmTransition`] or the meaning of a
/// `Transition` field changes, so that old actors are refused rather than misread.
pub const LAYOUT_VERSION: u32 = 1;
/// Observation length. The layout itself is defined once, in `tgpo_actor::spaces::Observation`,
/// which asserts at compile time that its `DIM` equals this.
pub const OBS_DIM: usize = 17;
/// Action length (`tgpo_actor::spaces::Action::DIM`, asserted equal there).
pub const ACT_DIM: usize = 12;
/// Reward terms carried per transition (`tgpo.v1.RewardTerms`, in field order).
pub const N_TERMS: usize = 7;

/// This build's layout, as sent on the wire.
pub fn layout() -> pb::Layout {
    pb::Layout { version: LAYOUT_VERSION, obs_dim: OBS_DIM as u32, act_dim: ACT_DIM as u32 }
}

/// This process's peak resident memory (VmHWM), bytes; 0 where /proc is not available. Every
/// `bench` line and status message reports it.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}
