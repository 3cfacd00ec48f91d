//! tgpo replay service: the tables every actor's transitions go into and the learner's batches
//! come from. Library first (the learner embeds it); `replay serve` runs it on its own.
//!
//! Layout:
//! - [`config`]: the `[replay]` table of a tgpo config file.
//! - [`rate_limiter`]: Reverb's sample-to-insert limiter, with presets that refuse deadlocks.
//! - [`table`]: one phase's FIFO ring, uniform sampling, the limiter's waits.
//! - [`replay`]: both phase tables, validation of incoming rows, counters and status.
//! - [`checkpoint`]: atomic save and checked restore of the tables.
//! - [`shm`]: iceoryx2 ingest (same host) and the writer actors use.
//! - [`grpc`]: the tonic service, health and reflection; [`client`]: the gRPC writer.
//! - [`bench`]: `replay bench`; [`publish`]: `replay publish`, a load generator.

pub mod bench;
pub mod checkpoint;
pub mod client;
pub mod config;
pub mod error;
pub mod grpc;
pub mod publish;
pub mod rate_limiter;
pub mod replay;
pub mod shm;
pub mod table;

pub use config::ReplayConfig;
pub use error::ReplayError;
pub use replay::{InsertOutcome, Replay, Transport, PHASES};
pub use table::{Table, TableCounts};
