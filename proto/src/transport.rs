//! How transitions travel from an actor to the replay: one enum for every process (the actor's
//! `--transport`, the learner's `--actor-transport`, `replay publish --transport`, the replay's
//! count of what came which way, and the name an actor reports).

use std::fmt;
use std::str::FromStr;

/// A transport, or the choice of one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    /// Shared memory when the replay serves it on this host, else gRPC: a choice, resolved
    /// when an actor connects.
    Auto,
    /// iceoryx2 shared memory (same host).
    Shm,
    /// The gRPC `Insert` stream (any host).
    Grpc,
    /// Inside the replay's own process (the learner's embedded replay, tests, benches).
    Local,
}

impl Transport {
    /// What a process may ask for on its command line.
    pub const CHOICES: [Transport; 3] = [Transport::Auto, Transport::Shm, Transport::Grpc];

    pub fn name(self) -> &'static str {
        match self {
            Transport::Auto => "auto",
            Transport::Shm => "shm",
            Transport::Grpc => "grpc",
            Transport::Local => "local",
        }
    }

    /// An index for per-transport counts.
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Transport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Transport {
    type Err = String;

    /// One of [`Transport::CHOICES`] by name.
    fn from_str(s: &str) -> Result<Self, String> {
        Self::CHOICES
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| format!("{s:?}: expected auto, shm or grpc"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_local_is_not_a_choice() {
        for t in Transport::CHOICES {
            assert_eq!(t.name().parse::<Transport>(), Ok(t));
        }
        assert!("local".parse::<Transport>().is_err());
        assert!("tcp".parse::<Transport>().unwrap_err().contains("expected auto, shm or grpc"));
    }
}
