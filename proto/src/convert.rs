//! Checked conversions between `tgpo.v1.Transition` and [`ShmTransition`]. Every check names
//! the field that failed, so a refusal can say what was wrong and where.

use std::fmt;

use crate::pb::{self, Phase};
use crate::shm::ShmTransition;
use crate::terms::RewardTerms;
use crate::{ACT_DIM, LAYOUT_VERSION, OBS_DIM};

/// Why a transition (or a request's layout) is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reason {
    WrongLength,
    NotFinite,
    UnknownPhase,
    BadFlag,
    WrongLayout,
    TooLarge,
}

impl Reason {
    pub fn as_str(self) -> &'static str {
        match self {
            Reason::WrongLength => "wrong length",
            Reason::NotFinite => "not finite",
            Reason::UnknownPhase => "unknown phase",
            Reason::BadFlag => "flag not 0 or 1",
            Reason::WrongLayout => "wrong layout",
            Reason::TooLarge => "beyond replay.max_abs_value",
        }
    }
}

/// A refused field: `field` is a path such as `obs[5]` (prefixed by the caller with the
/// transition's index), `detail` says what was found.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldError {
    pub field: String,
    pub reason: Reason,
    pub detail: String,
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {} ({})", self.field, self.reason.as_str(), self.detail)
    }
}

impl std::error::Error for FieldError {}

fn err(field: String, reason: Reason, detail: String) -> FieldError {
    FieldError { field, reason, detail }
}

/// Checks a request's layout against this build's.
pub fn check_layout(l: &pb::Layout) -> Result<(), FieldError> {
    let expect = [
        ("layout.version", l.version, LAYOUT_VERSION),
        ("layout.obs_dim", l.obs_dim, OBS_DIM as u32),
        ("layout.act_dim", l.act_dim, ACT_DIM as u32),
    ];
    for (field, got, want) in expect {
        if got != want {
            return Err(err(field.into(), Reason::WrongLayout, format!("got {got}, this server has {want}")));
        }
    }
    Ok(())
}

fn copy_exact<const N: usize>(name: &str, v: &[f32]) -> Result<[f32; N], FieldError> {
    <[f32; N]>::try_from(v)
        .map_err(|_| err(name.into(), Reason::WrongLength, format!("{} values, expected {N}", v.len())))
}

impl ShmTransition {
    /// Values the C struct can hold but a transition must not: a NaN or infinity, an unknown
    /// phase, a flag other than 0 or 1.
    pub fn check(&self) -> Result<(), FieldError> {
        self.check_within(f32::MAX)
    }

    /// [`ShmTransition::check`], and every value's magnitude at most `max_abs`
    /// (`replay.max_abs_value`): a poisoned 1e30 is refused like a NaN.
    pub fn check_within(&self, max_abs: f32) -> Result<(), FieldError> {
        if Phase::try_from(self.phase as i32).map_or(true, |p| p == Phase::Unspecified) {
            return Err(err("phase".into(), Reason::UnknownPhase, format!("value {}", self.phase)));
        }
        let arrays: [(&str, &[f32]); 5] = [
            ("obs", &self.obs),
            ("action", &self.action),
            ("reward", std::slice::from_ref(&self.reward)),
            ("terms", &self.terms),
            ("next_obs", &self.next_obs),
        ];
        for (name, vals) in arrays {
            if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
                let field = if vals.len() == 1 { name.to_string() } else { format!("{name}[{i}]") };
                return Err(err(field, Reason::NotFinite, format!("{}", vals[i])));
            }
            if let Some(i) = vals.iter().position(|v| v.abs() > max_abs) {
                let field = if vals.len() == 1 { name.to_string() } else { format!("{name}[{i}]") };
                return Err(err(field, Reason::TooLarge, format!("{} > {max_abs}", vals[i])));
            }
        }
        for (name, v) in [("terminal", self.terminal), ("truncated", self.truncated)] {
            if v > 1 {
                return Err(err(name.into(), Reason::BadFlag, format!("value {v}")));
            }
        }
        Ok(())
    }

    /// The row of a wire transition, checked (lengths, then [`ShmTransition::check_within`]).
    pub fn from_pb(t: &pb::Transition, max_abs: f32) -> Result<Self, FieldError> {
        let terms = t.terms.unwrap_or_default();
        let row = ShmTransition {
            obs: copy_exact::<OBS_DIM>("obs", &t.obs)?,
            action: copy_exact::<ACT_DIM>("action", &t.action)?,
            reward: t.reward,
            terms: RewardTerms::from(terms).to_array(),
            next_obs: copy_exact::<OBS_DIM>("next_obs", &t.next_obs)?,
            phase: u32::try_from(t.phase).unwrap_or(u32::MAX),
            terminal: t.terminal as u8,
            truncated: t.truncated as u8,
            actor_id: t.actor_id,
            env_id: t.env_id,
            step: t.step,
            episode_id: t.episode_id,
            policy_version: t.policy_version,
            ..Default::default()
        };
        row.check_within(max_abs)?;
        Ok(row)
    }

    /// The wire form of this row.
    pub fn to_pb(&self) -> pb::Transition {
        pb::Transition {
            phase: self.phase as i32,
            obs: self.obs.to_vec(),
            action: self.action.to_vec(),
            reward: self.reward,
            terms: Some(RewardTerms::from_array(self.terms).into()),
            next_obs: self.next_obs.to_vec(),
            terminal: self.terminal != 0,
            truncated: self.truncated != 0,
            actor_id: self.actor_id,
            env_id: self.env_id,
            episode_id: self.episode_id,
            step: self.step,
            policy_version: self.policy_version,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> ShmTransition {
        ShmTransition { phase: Phase::TakeOff as u32, ..Default::default() }
    }

    #[test]
    fn round_trip_and_refusals_name_the_field() {
        let mut row = good();
        row.obs[3] = 0.5;
        row.episode_id = 7;
        row.terms[6] = -1.0;
        assert_eq!(ShmTransition::from_pb(&row.to_pb(), 1e6).unwrap(), row);

        let mut t = row.to_pb();
        t.obs.pop();
        let e = ShmTransition::from_pb(&t, 1e6).unwrap_err();
        assert_eq!((e.field.as_str(), e.reason), ("obs", Reason::WrongLength));

        let mut t = row.to_pb();
        t.next_obs[4] = f32::NAN;
        let e = ShmTransition::from_pb(&t, 1e6).unwrap_err();
        assert_eq!((e.field.as_str(), e.reason), ("next_obs[4]", Reason::NotFinite));

        let mut t = row.to_pb();
        t.phase = 9;
        assert_eq!(ShmTransition::from_pb(&t, 1e6).unwrap_err().reason, Reason::UnknownPhase);
        t.phase = 0;
        assert_eq!(ShmTransition::from_pb(&t, 1e6).unwrap_err().reason, Reason::UnknownPhase);

        let mut r = good();
        r.truncated = 2;
        assert_eq!(r.check().unwrap_err().field, "truncated");
        let mut r = good();
        r.reward = f32::INFINITY;
        assert_eq!(r.check().unwrap_err().field, "reward");
        let mut t = good().to_pb();
        t.obs[2] = 2e6;
        let e = ShmTransition::from_pb(&t, 1e6).unwrap_err();
        assert_eq!((e.field.as_str(), e.reason), ("obs[2]", Reason::TooLarge));
        assert!(ShmTransition::from_pb(&t, 1e7).is_ok());
    }

    #[test]
    fn layout_mismatch_names_the_field() {
        let mut l = crate::layout();
        assert!(check_layout(&l).is_ok());
        l.obs_dim = 18;
        let e = check_layout(&l).unwrap_err();
        assert_eq!(e.field, "layout.obs_dim");
        assert!(e.to_string().contains("got 18"), "{e}");
    }
}
