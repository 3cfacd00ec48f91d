//! Actor credentials (docs/SECURITY.md "Identity"). At Hello the learner issues each actor a
//! credential that binds its id and role to the run: `RUN.ID.ROLE.TAG`, TAG an HMAC-SHA256
//! under the run's identity key. Every call made as an actor (reports, validations, weights,
//! inserts) carries it in `x-tgpo-actor`; the server's guard checks the tag and hands the
//! handler the [`Caller`], so a peer cannot speak under another actor's id nor mint ids of
//! its own without a Hello (which is rate limited).

use std::fmt;

use ring::hmac;

/// What a registered actor does; an evaluator's credential is issued only to a caller holding
/// the evaluator (or admin) token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActorRole {
    Train,
    Evaluate,
    /// Follows the weights for the actors of its host (`actor relay`).
    Relay,
}

impl ActorRole {
    fn letter(self) -> &'static str {
        match self {
            ActorRole::Train => "t",
            ActorRole::Evaluate => "e",
            ActorRole::Relay => "r",
        }
    }
}

/// A checked credential: who the caller is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Credential {
    /// The run that issued it (`HelloReply.run_id`, as a number).
    pub run_id: u64,
    pub actor_id: u32,
    pub role: ActorRole,
}

/// Which token a call presented (none on an open server).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presented {
    /// The server requires no token (loopback, `--insecure`): everyone is every role.
    Open,
    Cluster,
    Evaluator,
    Admin,
}

impl Presented {
    /// May register as an evaluator and report validation scores.
    pub fn may_evaluate(self) -> bool {
        matches!(self, Presented::Open | Presented::Evaluator | Presented::Admin)
    }
}

/// What the guard learnt of a call, put into its extensions for the handler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Caller {
    pub token: Presented,
    /// The actor credential, checked (present on every call that needs one).
    pub actor: Option<Credential>,
}

/// The key credentials are made and checked with. `Debug` never shows it.
#[derive(Clone)]
pub struct IdentityKey(hmac::Key);

impl fmt::Debug for IdentityKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("IdentityKey(<redacted>)")
    }
}

/// Bytes of a credential's tag (of the 32 of HMAC-SHA256), hex in the text.
const TAG_BYTES: usize = 20;
/// The longest credential text looked at.
pub const MAX_CREDENTIAL_BYTES: usize = 96;

impl IdentityKey {
    /// From 32 secret bytes (the learner's `identity.key`).
    pub fn from_bytes(bytes: &[u8]) -> Self {
        Self(hmac::Key::new(hmac::HMAC_SHA256, bytes))
    }

    /// Derived from a secret both servers of a run hold (the admin token): a learner and its
    /// standalone replay then agree on credentials without another secret to hand out.
    pub fn derived_from(secret: &str) -> Self {
        let k = hmac::Key::new(hmac::HMAC_SHA256, secret.as_bytes());
        Self::from_bytes(hmac::sign(&k, b"tgpo identity key v1").as_ref())
    }

    fn tag(&self, run_id: u64, actor_id: u32, role: ActorRole) -> hmac::Tag {
        hmac::sign(&self.0, format!("tgpo-actor-v1|{run_id:016x}|{actor_id}|{}", role.letter()).as_bytes())
    }

    /// The credential of actor `actor_id` of run `run_id`.
    pub fn issue(&self, run_id: u64, actor_id: u32, role: ActorRole) -> String {
        let tag = self.tag(run_id, actor_id, role);
        let hex: String = tag.as_ref()[..TAG_BYTES].iter().map(|b| format!("{b:02x}")).collect();
        format!("{run_id:016x}.{actor_id}.{}.{hex}", role.letter())
    }

    /// The credential in `text` if this key issued it (constant-time tag comparison).
    pub fn verify(&self, text: &[u8]) -> Option<Credential> {
        if text.len() > MAX_CREDENTIAL_BYTES {
            return None;
        }
        let text = std::str::from_utf8(text).ok()?;
        let mut parts = text.split('.');
        let run_id = u64::from_str_radix(parts.next()?, 16).ok()?;
        let actor_id: u32 = parts.next()?.parse().ok()?;
        let role = match parts.next()? {
            "t" => ActorRole::Train,
            "e" => ActorRole::Evaluate,
            "r" => ActorRole::Relay,
            _ => return None,
        };
        let hex = parts.next()?;
        if parts.next().is_some() || hex.len() != 2 * TAG_BYTES {
            return None;
        }
        let presented: Option<Vec<u8>> =
            (0..TAG_BYTES).map(|i| u8::from_str_radix(hex.get(2 * i..2 * i + 2)?, 16).ok()).collect();
        let want = self.tag(run_id, actor_id, role);
        let ok: bool = subtle::ConstantTimeEq::ct_eq(&want.as_ref()[..TAG_BYTES], &presented?[..]).into();
        ok.then_some(Credential { run_id, actor_id, role })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_credential_binds_run_id_and_role() {
        let k = IdentityKey::from_bytes(&[7; 32]);
        let c = k.issue(0xabc, 12, ActorRole::Train);
        assert_eq!(
            k.verify(c.as_bytes()),
            Some(Credential { run_id: 0xabc, actor_id: 12, role: ActorRole::Train })
        );
        // Another id, role or run under the same tag, another key, a torn text: refused.
        for forged in [c.replace(".12.", ".13."), c.replace(".t.", ".e."), c.replacen("0000", "0001", 1)] {
            assert_eq!(k.verify(forged.as_bytes()), None, "{forged}");
        }
        assert_eq!(IdentityKey::from_bytes(&[8; 32]).verify(c.as_bytes()), None);
        assert_eq!(k.verify(&c.as_bytes()[..c.len() - 1]), None);
        assert_eq!(k.verify(b"not.a.credential"), None);
        // The same admin token gives the same key on two servers.
        let (a, b) =
            (IdentityKey::derived_from("admin-token-xyz"), IdentityKey::derived_from("admin-token-xyz"));
        assert!(b.verify(a.issue(1, 2, ActorRole::Evaluate).as_bytes()).is_some());
        assert!(!format!("{k:?}").contains('7'));
    }
}
