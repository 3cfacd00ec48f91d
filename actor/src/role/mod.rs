//! What an actor process does for a learner.
//!
//! - `link`: the connection to the learner (hello, reports, weights).
//! - [`sink`]: where transitions go (`TransitionSink`: shared memory or gRPC).
//! - [`weights`]: where weights come from (`WeightSource`).
//! - `reporter`: the training actor's reports, on a thread of their own.
//! - [`train`]: the training role; [`evaluator`]: the evaluation role; [`relay`]: a host's
//!   weights relay.

pub mod evaluator;
pub(crate) mod link;
pub mod relay;
pub(crate) mod reporter;
pub mod sink;
pub mod train;
pub mod weights;
