//! The policy board: the newest published weights (a watch channel actors' streams follow),
//! the checksum of each published version, and the evaluator's newest test jump.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use axum::body::Bytes;

use super::lock;

/// Published versions whose checksums are kept (at 10 updates a version and ~200 updates/s,
/// over half an hour of versions).
pub(crate) const PUBLISHED_KEPT: usize = 65_536;

/// One version's weights: (version, blob); the blob is one allocation every stream shares.
pub(crate) type Weights = Arc<(u64, Bytes)>;

pub(crate) struct PolicyBoard {
    newest: tokio::sync::watch::Sender<Weights>,
    /// CRC-32 of each published version's blob, newest last (bounded): an evaluator's
    /// validation is accepted only for weights this learner published.
    published: Mutex<VecDeque<(u64, u32)>>,
    /// The evaluator's newest test jump: (policy version, the player's frames as JSON); the
    /// best policy's is `RUN/checkpoints/best_jump.json`.
    jump: Mutex<Option<(u64, Bytes)>>,
}

impl PolicyBoard {
    pub(crate) fn new(version: u64, blob: Vec<u8>) -> Self {
        let (newest, _) = tokio::sync::watch::channel(Arc::new((version, Bytes::from(blob))));
        Self { newest, published: Mutex::default(), jump: Mutex::default() }
    }

    pub(crate) fn version(&self) -> u64 {
        self.newest.borrow().0
    }

    /// The newest weights.
    pub(crate) fn newest(&self) -> Weights {
        self.newest.borrow().clone()
    }

    /// A receiver that sees each newer version (actors' weight streams).
    pub(crate) fn subscribe(&self) -> tokio::sync::watch::Receiver<Weights> {
        self.newest.subscribe()
    }

    /// Makes `blob` the current weights of `version` (actors' streams pick it up).
    pub(crate) fn publish(&self, version: u64, blob: Vec<u8>) {
        {
            let mut p = lock(&self.published);
            p.push_back((version, crc32fast::hash(&blob)));
            while p.len() > PUBLISHED_KEPT {
                p.pop_front();
            }
        }
        self.newest.send_replace(Arc::new((version, Bytes::from(blob))));
    }

    /// Whether `blob` is what this learner published as `version` (among the last
    /// [`PUBLISHED_KEPT`] versions).
    pub(crate) fn published(&self, version: u64, blob: &[u8]) -> bool {
        let crc = crc32fast::hash(blob);
        lock(&self.published).iter().any(|&(v, c)| v == version && c == crc)
    }

    pub(crate) fn set_jump(&self, version: u64, jump: Vec<u8>) {
        *lock(&self.jump) = Some((version, Bytes::from(jump)));
    }

    /// The evaluator's newest test jump.
    pub(crate) fn jump(&self) -> Option<Bytes> {
        lock(&self.jump).as_ref().map(|(_, j)| j.clone())
    }

    /// The policy version of the newest test jump.
    pub(crate) fn jump_version(&self) -> Option<u64> {
        lock(&self.jump).as_ref().map(|(v, _)| *v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_what_was_published_counts_as_published() {
        let b = PolicyBoard::new(0, vec![]);
        b.publish(10, vec![1, 2, 3]);
        assert!(b.published(10, &[1, 2, 3]));
        assert!(!b.published(10, &[1, 2, 4]), "other weights under a published version");
        assert!(!b.published(20, &[1, 2, 3]), "a version never published");
        assert_eq!(b.version(), 10);
    }
}
