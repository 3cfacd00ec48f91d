//! The learner's TOML schema: network shapes, SAC and ICM hyperparameters (SPEC §7).
//!
//! `LearnerConfig::paper()` is the paper's values; `LearnerConfig::default()` is the fast default
//! (2 × 128 networks, batch 128) that reaches the jump on a 2-core CPU (README: Results).
//! Unknown keys and out-of-range values are errors naming the file and key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use tgpo_actor::config::{ENV_SECTIONS, LEARNER_SECTIONS};

use crate::error::LearnerError;

/// Shapes, optimizers and switches of the learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    pub sac: SacConfig,
    pub icm: IcmConfig,
    pub training: TrainingConfig,
}

/// The training service (`learner --config`): pacing, weights, checkpoints, addresses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingConfig {
    /// Seed of the networks, the update noise and the actors' episode seeds. Default 0.
    pub seed: u64,
    /// Publish the policies to actors every this many updates, 1..=1e6. Default 10.
    pub weights_every: u64,
    /// Seconds between checkpoints (and on SIGINT/SIGTERM), 0 = only at exit, else 1..=1e6.
    /// Default 120.
    pub checkpoint_every_s: f64,
    /// End the run after this many updates (0: no limit). Default 0.
    pub max_updates: u64,
    /// End the run after this many episodes (0: no limit). Default 0.
    pub max_episodes: u64,
    /// The learner's gRPC address (actors, status, health, reflection). Default 127.0.0.1:50051.
    pub addr: String,
    /// Prometheus metrics over HTTP, e.g. 127.0.0.1:9091; "" = off. Default "127.0.0.1:9091".
    pub metrics_addr: String,
    /// A standalone replay server (`replay serve`), e.g. http://10.0.0.2:50052; "" = the
    /// replay runs inside the learner (default).
    pub replay_url: String,
    /// Environments per local actor (`--local-actors`), 1..=64. Default 1.
    pub envs_per_actor: usize,
    /// Seconds between validations of the newest policy: `validate_jumps` mean-action jumps
    /// from seeds `validate_seed…` (never `actor eval`'s), scored by landed jumps' distance to
    /// the target; the best-scoring weights are kept as `checkpoints/best_policy.safetensors`.
    /// 0 = keep the best 100-episode training window's weights instead. Default 5; else 1..=1e6.
    pub validate_every_s: f64,
    /// Test jumps per validation, 1..=1000. Default 10.
    pub validate_jumps: usize,
    /// The first validation seed. Default 500000 (`actor eval` starts at 1000000).
    pub validate_seed: u64,
}

impl Default for TrainingConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            weights_every: 10,
            checkpoint_every_s: 120.0,
            max_updates: 0,
            max_episodes: 0,
            addr: "127.0.0.1:50051".into(),
            metrics_addr: "127.0.0.1:9091".into(),
            replay_url: String::new(),
            envs_per_actor: 1,
            validate_every_s: 5.0,
            validate_jumps: 10,
            validate_seed: 500_000,
        }
    }
}

/// One phase's soft actor-critic, eq. (3)–(7). Both phases use the same values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Hidden layer widths of the actor and of each critic (ReLU). Paper: [512, 512, 512].
    pub hidden: Vec<usize>,
    /// Transitions per update, 1..=65536. Paper: 1024.
    pub batch_size: usize,
    /// Adam learning rate of the actor, 0..=1. Paper: 5e-4; default 3e-4 (SAC's usual; with the
    /// paper's rates the take-off critic ran away sooner, README: Results).
    pub lr_actor: f64,
    /// Adam learning rate of the critics. Paper: 1e-3; default 3e-4.
    pub lr_critic: f64,
    /// Adam learning rate of the temperature α. Paper: 5e-4 ("the same as the actor").
    pub lr_alpha: f64,
    /// Discount γ, 0..=1 (**[reading]**, SPEC §7). Default 0.99.
    pub gamma: f64,
    /// Polyak factor τ of the target critics, 0..=1 (**[reading]**). Default 0.005.
    pub tau: f64,
    /// Target entropy of the temperature loss (**[reading]**): −12 = −dim(action).
    pub target_entropy: f64,
    /// Initial temperature α, > 0. Default 1.0 (CleanRL and SB3 start at 1).
    pub init_alpha: f64,
    /// **[reading]** Whether the critics' target carries the entropy bonus −α log π of eq. (6)
    /// (`true`, the paper) or not (`false`, default; jaxrl's `backup_entropy`). The phases
    /// here end when the robot lifts off or lands and their task rewards come once per phase:
    /// an entropy bonus in the backup is then a per-step reward (≈ −12 α at the target
    /// entropy, 1,000× the per-step task terms) that makes a phase's *length* its main return,
    /// so the take-off policy learns to lift off at once or to wait for the deadline, whichever
    /// the bonus's sign favours (measured: Q ≈ 1,265 with returns of ±10, lift-off collapsing
    /// from 99 % to 0 %). Without it α still keeps the policy exploring (eq. 7).
    pub backup_entropy: bool,
    /// **[reading]** LayerNorm (no learned scale or shift) on the critics' hidden layers
    /// (default `true`). The paper's critics are plain MLPs (`false`, paper.toml). Without it
    /// the take-off critic's Q ran past the returns in every run (Q 42 while returns fell to
    /// −7) and lift-off collapsed and recovered; with it Q follows the returns and learning
    /// goes on (README: Results; Ball et al. 2023 normalize critics the same way).
    pub critic_layer_norm: bool,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: vec![128, 128],
            batch_size: 128,
            lr_actor: 3e-4,
            lr_critic: 3e-4,
            lr_alpha: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            target_entropy: -12.0,
            init_alpha: 1.0,
            backup_entropy: false,
            critic_layer_norm: true,
        }
    }
}

/// The intrinsic curiosity module, eq. (18)–(22), on take-off transitions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcmConfig {
    /// Off: r_c ≡ 0 and no ICM update (ablation "without ICM", Fig. 11).
    pub enabled: bool,
    /// Hidden widths of the forward and of the inverse model. Paper: [256, 256].
    pub hidden: Vec<usize>,
    /// Adam learning rate of both models. Paper: 1e-3.
    pub lr: f64,
    /// r_cmax of eq. (22). Table 2: 100.
    pub r_cmax: f64,
    /// ω_c of eq. (8). Table 2: 1.
    pub w_c: f64,
    /// Scale of the per-step r_c, like every per-step term (**[reading]**, SPEC §6A.5): the
    /// control period, 0.01 s. 1 reads the paper literally.
    pub reward_scale: f64,
}

impl Default for IcmConfig {
    fn default() -> Self {
        Self { enabled: true, hidden: vec![128, 128], lr: 1e-3, r_cmax: 100.0, w_c: 1.0, reward_scale: 0.01 }
    }
}

impl LearnerConfig {
    /// The paper's sizes and rates (SPEC §7).
    pub fn paper() -> Self {
        Self {
            sac: SacConfig {
                hidden: vec![512, 512, 512],
                batch_size: 1024,
                lr_actor: 5e-4,
                lr_critic: 1e-3,
                lr_alpha: 5e-4,
                backup_entropy: true,
                critic_layer_norm: false,
                ..SacConfig::default()
            },
            icm: IcmConfig { reward_scale: 1.0, ..IcmConfig::default() },
            training: TrainingConfig::default(),
        }
    }

    /// Reads and validates the `[sac]`, `[icm]` and `[training]` tables of a TOML file; other
    /// tables are left to their owners.
    pub fn load(path: &Path) -> Result<Self, LearnerError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| LearnerError::Config { file: path.to_path_buf(), message: e.to_string() })?;
        Self::from_toml(&text, path)
    }

    pub fn from_toml(text: &str, file: &Path) -> Result<Self, LearnerError> {
        let err = |message: String| LearnerError::Config { file: PathBuf::from(file), message };
        let doc: toml::Table = toml::from_str(text).map_err(|e: toml::de::Error| err(e.to_string()))?;
        let mut cfg = Self::default();
        for (key, value) in doc {
            match key.as_str() {
                // The tables of tgpo_actor::config::LEARNER_SECTIONS.
                "sac" => {
                    cfg.sac = value.try_into().map_err(|e: toml::de::Error| err(format!("[sac]: {e}")))?
                }
                "icm" => {
                    cfg.icm = value.try_into().map_err(|e: toml::de::Error| err(format!("[icm]: {e}")))?
                }
                "training" => {
                    cfg.training =
                        value.try_into().map_err(|e: toml::de::Error| err(format!("[training]: {e}")))?
                }
                // Read by tgpo_replay::config (the replay the learner embeds or talks to).
                "replay" => {}
                other if ENV_SECTIONS.contains(&other) => {}
                other => {
                    return Err(err(format!(
                        "unknown table `{other}`; expected one of {:?}",
                        ENV_SECTIONS.iter().chain(&LEARNER_SECTIONS).collect::<Vec<_>>()
                    )))
                }
            }
        }
        cfg.validate().map_err(|(key, range)| err(format!("`{key}` is out of range (allowed: {range})")))?;
        Ok(cfg)
    }

    /// Checks every value: `Err((key, allowed range))`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let (s, i) = (&self.sac, &self.icm);
        let checks = [
            ("sac.lr_actor", s.lr_actor, 0.0, 1.0),
            ("sac.lr_critic", s.lr_critic, 0.0, 1.0),
            ("sac.lr_alpha", s.lr_alpha, 0.0, 1.0),
            ("sac.gamma", s.gamma, 0.0, 1.0),
            ("sac.tau", s.tau, 0.0, 1.0),
            ("sac.target_entropy", s.target_entropy, -1e3, 1e3),
            ("sac.init_alpha", s.init_alpha, 1e-8, 1e3),
            ("sac.batch_size", s.batch_size as f64, 1.0, 65536.0),
            ("icm.lr", i.lr, 0.0, 1.0),
            ("icm.r_cmax", i.r_cmax, 0.0, 1e6),
            ("icm.w_c", i.w_c, 0.0, 1e4),
            ("icm.reward_scale", i.reward_scale, 0.0, 1.0),
        ];
        for (key, v, lo, hi) in checks {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err((key.into(), format!("{lo}..={hi}")));
            }
        }
        let t = &self.training;
        if !(1..=1_000_000).contains(&t.weights_every) {
            return Err(("training.weights_every".into(), "1..=1000000".into()));
        }
        if !(t.checkpoint_every_s == 0.0 || (1.0..=1e6).contains(&t.checkpoint_every_s)) {
            return Err(("training.checkpoint_every_s".into(), "0, or 1..=1e6".into()));
        }
        if !(t.validate_every_s == 0.0 || (1.0..=1e6).contains(&t.validate_every_s)) {
            return Err(("training.validate_every_s".into(), "0, or 1..=1e6".into()));
        }
        if !(1..=1000).contains(&t.validate_jumps) {
            return Err(("training.validate_jumps".into(), "1..=1000".into()));
        }
        if !(1..=64).contains(&t.envs_per_actor) {
            return Err(("training.envs_per_actor".into(), "1..=64".into()));
        }
        if t.addr.parse::<std::net::SocketAddr>().is_err() {
            return Err((
                "training.addr".into(),
                format!("a socket address such as 127.0.0.1:50051 (got {:?})", t.addr),
            ));
        }
        if !t.metrics_addr.is_empty() && t.metrics_addr.parse::<std::net::SocketAddr>().is_err() {
            return Err((
                "training.metrics_addr".into(),
                format!("\"\" or a socket address (got {:?})", t.metrics_addr),
            ));
        }
        let url_ok = |u: &str| u.is_empty() || u.starts_with("http://") || u.starts_with("https://");
        if !url_ok(&t.replay_url) {
            return Err((
                "training.replay_url".into(),
                format!("\"\" or an http:// URL (got {:?})", t.replay_url),
            ));
        }
        for (key, h) in [("sac.hidden", &s.hidden), ("icm.hidden", &i.hidden)] {
            if h.is_empty() || h.iter().any(|w| *w == 0 || *w > 8192) {
                return Err((key.into(), "1 to n layers of 1..=8192 units".into()));
            }
        }
        Ok(())
    }
}
