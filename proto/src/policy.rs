//! The policies as actors run them: the two phases' tanh-Gaussian actors read from the
//! learner's weights blob, evaluated without a tensor library (batch of one, a few hundred
//! thousand multiply-adds at the paper's sizes).
//!
//! The blob format is defined here (it is part of the contract between the learner and every
//! actor) and written by `tgpo_learner::algo::checkpoint::policy_blob`:
//! safetensors with metadata `format` = [`POLICY_FORMAT`] and `version`, tensors
//! `{take_off,flight_landing}/actor/l{i}/{weight [out, in], bias [out]}`, ReLU between layers,
//! the last layer's output `[μ (act), raw log σ (act)]` with log σ squashed by
//! [`squash_log_std`]. The learner's training networks compute the same function (a test in
//! tgpo-learner checks that they agree).

use std::collections::HashMap;

use rand::Rng;
use rand_distr::StandardNormal;
use thiserror::Error;

use crate::spaces::{Action, Observation, Phase};

/// Format tag of the weights blob's metadata.
pub const POLICY_FORMAT: &str = "tgpo-policy-v1";
/// log σ is squashed into [LOG_STD_MIN, LOG_STD_MAX] (CleanRL's bounds for SAC).
pub const LOG_STD_MIN: f32 = -5.0;
pub const LOG_STD_MAX: f32 = 2.0;

/// Tensor-name prefix of a phase's policy in the blob.
pub fn blob_prefix(phase: Phase) -> String {
    format!("{}/actor", phase.name())
}

/// log σ = lo + (hi − lo)(tanh r + 1)/2.
pub fn squash_log_std(raw: f32) -> f32 {
    LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (raw.tanh() + 1.0)
}

#[derive(Debug, Error, PartialEq)]
pub enum PolicyError {
    #[error("policy weights: {0}")]
    Blob(String),
}

/// One Linear layer, row-major weight [out, in].
#[derive(Debug, Clone, PartialEq)]
struct Dense {
    w: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
}

/// One phase's policy network.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyNet {
    layers: Vec<Dense>,
}

/// The observations a policy must handle: within ±`replay.max_abs_value`'s default.
const OBS_BOUND: f64 = 1e6;
/// The largest output magnitude allowed for such observations (f32 reaches 3.4e38).
const OUTPUT_BOUND: f64 = 1e30;

impl PolicyNet {
    /// An upper bound of |output| for observations with |x| ≤ `input` (interval arithmetic,
    /// in f64: |y_o| ≤ Σ_i |w_oi| · bound + |b_o|, ReLU keeps the bound).
    fn output_bound(&self, input: f64) -> f64 {
        let mut bound = input;
        for l in &self.layers {
            let mut worst = 0.0f64;
            for (o, b) in l.b.iter().enumerate() {
                let row = &l.w[o * l.n_in..(o + 1) * l.n_in];
                let s: f64 = row.iter().map(|w| w.abs() as f64).sum::<f64>() * bound + b.abs() as f64;
                worst = worst.max(s);
            }
            bound = worst;
        }
        bound
    }

    /// Each layer's weight `[out, in]` (row-major) and bias `[out]`, input first (exports).
    pub fn layers(&self) -> impl Iterator<Item = (&[f32], &[f32])> {
        self.layers.iter().map(|l| (&l.w[..], &l.b[..]))
    }

    /// `[in, hidden..., out]`.
    pub fn dims(&self) -> Vec<usize> {
        let mut d = vec![self.layers[0].n_in];
        d.extend(self.layers.iter().map(|l| l.b.len()));
        d
    }

    /// How many of the observation's values the network reads: [`Observation::ROBOT_DIM`]
    /// (a fixed-target policy) or [`Observation::DIM`] (target-conditioned, docs/METHOD.md §10).
    pub fn inputs(&self) -> usize {
        self.layers[0].n_in
    }

    /// The last layer's output `[μ, raw log σ]` for a scaled observation: its first
    /// [`Self::inputs`] values (the whole layout, or the robot's part of it). Panics on a
    /// shorter one.
    pub fn forward(&self, obs: &[f32]) -> Vec<f32> {
        let mut x = obs[..self.inputs()].to_vec();
        for (i, l) in self.layers.iter().enumerate() {
            let mut y = l.b.clone();
            for (o, yo) in y.iter_mut().enumerate() {
                let row = &l.w[o * l.n_in..(o + 1) * l.n_in];
                *yo += row.iter().zip(&x).map(|(w, v)| w * v).sum::<f32>();
            }
            if i + 1 < self.layers.len() {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            x = y;
        }
        x
    }

    /// The deterministic action tanh(μ) (evaluation).
    pub fn mean_action(&self, obs: &[f32]) -> [f32; Action::DIM] {
        let out = self.forward(obs);
        std::array::from_fn(|i| out[i].tanh())
    }

    /// tanh(μ + σ ε) with standard-normal ε (acting while training).
    pub fn sample_with(&self, obs: &[f32], eps: &[f32; Action::DIM]) -> [f32; Action::DIM] {
        let out = self.forward(obs);
        std::array::from_fn(|i| (out[i] + squash_log_std(out[Action::DIM + i]).exp() * eps[i]).tanh())
    }

    pub fn sample(&self, obs: &[f32], rng: &mut impl Rng) -> [f32; Action::DIM] {
        let eps: [f32; Action::DIM] = std::array::from_fn(|_| rng.sample(StandardNormal));
        self.sample_with(obs, &eps)
    }
}

/// Both phases' policies and their version.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicySet {
    /// The learner's updates when the weights were taken.
    pub version: u64,
    /// Which start of the run published them (metadata `incarnation`; absent: 0): weights of
    /// a resumed learner are newer than any of an earlier start, whatever their `version`.
    pub incarnation: u32,
    /// The run that published them (metadata `run_id`; absent: ""): an actor takes only its
    /// learner's run's weights.
    pub run_id: String,
    pub take_off: PolicyNet,
    pub flight_landing: PolicyNet,
}

impl PolicySet {
    /// The order of weights: by incarnation, then version.
    pub fn stamp(&self) -> (u32, u64) {
        (self.incarnation, self.version)
    }

    pub fn get(&self, phase: Phase) -> &PolicyNet {
        match phase {
            Phase::TakeOff => &self.take_off,
            Phase::FlightLanding => &self.flight_landing,
        }
    }

    /// Reads a weights blob. Malformed bytes, another format, a missing or mis-shaped layer, or
    /// a network that does not map observations (the robot's 17 values, or all 19 with the
    /// target) to [μ, log σ] of actions (2 × 12) are errors naming what is wrong.
    pub fn from_blob(bytes: &[u8]) -> Result<Self, PolicyError> {
        let err = |m: String| PolicyError::Blob(m);
        let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| err(e.to_string()))?;
        let meta: HashMap<String, String> = meta.metadata().clone().unwrap_or_default();
        if meta.get("format").map(String::as_str) != Some(POLICY_FORMAT) {
            return Err(err(format!("format {:?}, expected {POLICY_FORMAT:?}", meta.get("format"))));
        }
        let version = meta
            .get("version")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| err("metadata has no numeric `version`".into()))?;
        let incarnation = match meta.get("incarnation") {
            None => 0,
            Some(v) => v.parse().map_err(|_| err(format!("metadata `incarnation` {v:?} is not a number")))?,
        };
        let run_id = meta.get("run_id").cloned().unwrap_or_default();
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| err(e.to_string()))?;
        let (take_off, flight_landing) =
            (read_net(&st, Phase::TakeOff)?, read_net(&st, Phase::FlightLanding)?);
        if take_off.inputs() != flight_landing.inputs() {
            return Err(err(format!(
                "the take-off policy reads {} inputs, the flight-landing policy {}",
                take_off.inputs(),
                flight_landing.inputs()
            )));
        }
        Ok(Self { version, incarnation, run_id, take_off, flight_landing })
    }

    /// Whether the policies read the episode's target (docs/METHOD.md §10).
    pub fn target_conditioned(&self) -> bool {
        self.take_off.inputs() == Observation::DIM
    }
}

fn blob_err(m: String) -> PolicyError {
    PolicyError::Blob(m)
}

/// A tensor's values, which must be F32.
fn f32s(v: &safetensors::tensor::TensorView, name: &str) -> Result<Vec<f32>, PolicyError> {
    if v.dtype() != safetensors::Dtype::F32 {
        return Err(blob_err(format!("`{name}` is {:?}, expected F32", v.dtype())));
    }
    Ok(v.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// One phase's layers `{prefix}/l{i}/weight|bias`, each taking what the one before gives (the
/// first: the robot's 17 observations, or all 19 with the target).
fn read_layers(st: &safetensors::SafeTensors, prefix: &str) -> Result<Vec<Dense>, PolicyError> {
    let mut layers: Vec<Dense> = Vec::new();
    for i in 0.. {
        let (wn, bn) = (format!("{prefix}/l{i}/weight"), format!("{prefix}/l{i}/bias"));
        let Ok(w) = st.tensor(&wn) else { break };
        let b = st.tensor(&bn).map_err(|_| blob_err(format!("`{bn}` missing")))?;
        let (ws, bs) = (w.shape().to_vec(), b.shape().to_vec());
        if ws.len() != 2 || bs != [ws[0]] {
            return Err(blob_err(format!("`{wn}` {ws:?} and `{bn}` {bs:?} do not make a layer")));
        }
        let n_in = match layers.last() {
            Some(l) => l.b.len(),
            None if [Observation::ROBOT_DIM, Observation::DIM].contains(&ws[1]) => ws[1],
            None => {
                return Err(blob_err(format!(
                    "`{wn}` takes {} inputs, expected {} (a fixed-target policy) or {} (target-conditioned)",
                    ws[1],
                    Observation::ROBOT_DIM,
                    Observation::DIM
                )))
            }
        };
        if ws[1] != n_in {
            return Err(blob_err(format!("`{wn}` takes {} inputs, the layer before gives {n_in}", ws[1])));
        }
        layers.push(Dense { w: f32s(&w, &wn)?, b: f32s(&b, &bn)?, n_in });
    }
    Ok(layers)
}

/// One phase's network: its layers, mapping to [μ, log σ] of the actions, with finite weights
/// whose outputs stay bounded.
fn read_net(st: &safetensors::SafeTensors, phase: Phase) -> Result<PolicyNet, PolicyError> {
    let prefix = blob_prefix(phase);
    let layers = read_layers(st, &prefix)?;
    let out = layers.last().map(|l| l.b.len());
    if out != Some(2 * Action::DIM) {
        return Err(blob_err(format!(
            "{prefix}: output width {out:?}, expected {} (μ and log σ)",
            2 * Action::DIM
        )));
    }
    if let Some(v) = layers.iter().flat_map(|l| l.w.iter().chain(&l.b)).find(|v| !v.is_finite()) {
        return Err(blob_err(format!("{prefix}: a weight is {v}")));
    }
    let net = PolicyNet { layers };
    // Finite weights can still overflow: refuse a net whose output could (found by the
    // policy_blob fuzz target: NaN actions from huge finite weights).
    let bound = net.output_bound(OBS_BOUND);
    if bound.is_nan() || bound >= OUTPUT_BOUND {
        return Err(blob_err(format!(
            "{prefix}: outputs could reach {bound:e} for observations within ±{OBS_BOUND:e} (at most {OUTPUT_BOUND:e})"
        )));
    }
    Ok(net)
}
