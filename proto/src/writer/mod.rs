//! The two writers to the replay, here so that actors (and load generators) can use them
//! without linking the replay server: [`ShmWriter`] on the replay's host, [`GrpcWriter`] across
//! hosts.

mod grpc;
mod shm;

pub use grpc::{GrpcWriter, CONNECTION_WINDOW, STREAM_WINDOW};
pub use shm::{Acked, ShmWriter};
