//! tgpo replay service: the tables every actor's transitions go into and the learner's batches
//! come from. Library first (the learner embeds it); `replay serve` runs it on its own.
//! Its config is the `[replay]` table of `tgpo_proto::config`; the writers actors use are
//! `tgpo_proto::writer`.
//!
//! Layout:
//! - [`rate_limiter`]: Reverb's sample-to-insert limiter, with presets that refuse deadlocks.
//! - [`table`]: one phase's FIFO ring, uniform sampling, the limiter's waits.
//! - [`replay`]: both phase tables, validation of incoming rows, counters and status.
//! - [`checkpoint`]: atomic save and checked restore of the tables.
//! - [`shm`]: iceoryx2 ingest (same host).
//! - [`grpc`]: the tonic service, health and reflection.
//! - [`bench`]: `replay bench`; [`publish`]: `replay publish`, a load generator.

pub mod bench;
pub mod checkpoint;
pub mod error;
pub mod grpc;
pub mod publish;
pub mod rate_limiter;
pub mod replay;
pub mod shm;
pub mod table;

pub use error::ReplayError;
pub use replay::{InsertOutcome, Replay, Transport, PHASES};
pub use table::{Table, TableCounts};
pub use tgpo_proto::config::ReplayConfig;
