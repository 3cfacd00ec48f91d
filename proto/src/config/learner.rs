//! The learner's tables: `[sac]`, `[icm]` (docs/METHOD.md §7) and `[training]` (the service).

use serde::{Deserialize, Serialize};

use super::{in_range, off_or_in_range, Invalid};
use crate::spaces::Action;

/// The training service (`learner --config`): pacing, weights, checkpoints, addresses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingConfig {
    /// Seed of the networks, the update noise and the actors' episode seeds. Default 0.
    pub seed: u64,
    /// Publish the policies to actors every this many updates, 1..=1e6. Default 10.
    pub weights_every: u64,
    /// Seconds between checkpoints (and on SIGINT/SIGTERM); 0 = only at exit, else 1..=1e6.
    /// Default 120.
    pub checkpoint_every_s: f64,
    /// Complete checkpoint sets kept in `RUN/checkpoints/` (older ones are removed), 1..=1000.
    /// Default 3.
    pub checkpoints_kept: usize,
    /// End the run after this many updates (0: no limit). Default 0.
    pub max_updates: u64,
    /// End the run after this many episodes (0: no limit). Default 0.
    pub max_episodes: u64,
    /// The learner's gRPC address (actors, status, health, reflection). Default 127.0.0.1:50051.
    pub addr: String,
    /// The learner's URL as actors elsewhere reach it (told to them for the embedded replay),
    /// e.g. "http://learner:50051" on a compose network; "" = from `addr`, with this host's name
    /// in place of an unspecified address (0.0.0.0, [::]). Default "".
    pub advertise_url: String,
    /// Prometheus metrics over HTTP, e.g. 127.0.0.1:9091; "" = off. Default "127.0.0.1:9091".
    pub metrics_addr: String,
    /// The live dashboard over HTTP (`http://ADDR/`): curves, figures, actors, and the newest
    /// and best policies' jumps in 3D; its data needs the cluster token when the services do.
    /// "" = off; an address in use is warned about and skipped. Default "127.0.0.1:8080".
    pub web_addr: String,
    /// A standalone replay server (`replay serve`), e.g. http://10.0.0.2:50052; "" = the
    /// replay runs inside the learner (default).
    pub replay_url: String,
    /// Environments per local actor (`--local-actors`), 1..=64. Default 1.
    pub envs_per_actor: usize,
    /// Seconds without a report after which the learner counts an actor as lost and drops it
    /// from the status, 1..=3600. Default 30.
    pub actor_timeout_s: f64,
    /// Finished episodes an actor keeps for a replay that is away (restarting, unreachable),
    /// 0..=100000; beyond it the oldest are dropped and counted. Default 256 (~3 MB).
    pub actor_buffer_episodes: usize,
    /// **[reading]** Seconds between validations of the newest policy by the evaluator actor:
    /// `validate_jumps` mean-action jumps from seeds `validate_seed…`, scored by landed jumps'
    /// distance to the target; the best-scoring weights are kept (docs/METHOD.md §7).
    /// 0 = keep the best 100-episode training window's weights instead. Default 5; else 1..=1e6.
    pub validate_every_s: f64,
    /// **[reading]** Training episodes between validations, 0..=1e6 (docs/METHOD.md §7): when
    /// set, the evaluator validates the newest policy each time the run has trained this many
    /// more episodes, whatever the machine's speed, and `validate_every_s` only says that the
    /// evaluator keeps the best (any value above 0). Default 0: every `validate_every_s` of
    /// wall-clock.
    pub validate_every_episodes: u64,
    /// Test jumps per validation, 1..=1000. Default 10.
    pub validate_jumps: usize,
    /// The first validation seed. Default 500000 (`actor eval` starts at 1000000).
    pub validate_seed: u64,
    /// **[reading]** Validation jumps beyond `validate_jumps` made in a world drawn from
    /// `[perturb]`'s ranges, each from its seed (seeds `validate_seed + validate_jumps…`), so
    /// that the kept policy is one that lands under variation (docs/METHOD.md §9); 0..=1000.
    /// Default 10.
    pub validate_perturbed_jumps: usize,
    /// **[reading]** How those worlds are drawn (docs/METHOD.md §9): `"independent"`
    /// (default): each world every perturbation uniformly from its range, from the jump's seed;
    /// `"stratified"`: the worlds a Latin hypercube over the ranges, so that each tenth (for
    /// ten worlds) of every range, both ends included, is drawn from once.
    pub validate_worlds: ValidateWorlds,
    /// **[reading]** How validations are ranked (docs/METHOD.md §7): `"bar_first"`: a
    /// validation that passes `[training.bar]` beats one that does not, then the higher score
    /// wins; `"target_first"` (default): past the bar, the smaller shortfall from the target
    /// wins (σ_x·max(0, x_d − x̄) + σ_z·max(0, z_d − z̄): 0 at or beyond it), then the score;
    /// `"score"`: the score alone.
    pub judge: Judge,
    /// **[reading]** Which of a validation's jumps the bar and the target's shortfall read
    /// (docs/METHOD.md §7): `"nominal"` (default): the nominal jumps' mean displacement and
    /// height, and the share standing in the nominal and in the drawn-world jumps, each; the
    /// test jumps of `actor eval` are nominal, and the drawn ones guard the landing. `"all"`:
    /// one mean over every jump (the reading until 2026-12-24).
    pub bar_reads: BarReads,
    /// Keep every validated policy that passes the bar as
    /// `RUN/checkpoints/passing/v<VERSION>.safetensors` (~180 KB each), beside the judge's one
    /// best, so that another judge can be applied afterwards (`validation.csv` has the figures).
    /// Default false.
    pub keep_passing: bool,
    /// Evaluators (each its own credential) that must report the same score for a policy
    /// version (within 0.001) before it can be kept (docs/SECURITY.md "Identity"): with 2 or
    /// more, one evaluator's claim alone keeps nothing. The learner starts this many local
    /// evaluators. 1..=16; default 1.
    pub validation_quorum: usize,
    /// The bar a validation, an `actor eval` and `learner ablate` hold a policy to.
    pub bar: Bar,
}

/// How the validation judge ranks the newest policy against the best so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Judge {
    BarFirst,
    TargetFirst,
    Score,
}

impl Judge {
    pub const ALL: [Judge; 3] = [Judge::BarFirst, Judge::TargetFirst, Judge::Score];

    /// The config's spelling, e.g. "bar_first".
    pub fn as_str(self) -> &'static str {
        match self {
            Judge::BarFirst => "bar_first",
            Judge::TargetFirst => "target_first",
            Judge::Score => "score",
        }
    }
}

impl std::str::FromStr for Judge {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Judge::ALL.into_iter().find(|j| j.as_str() == s).ok_or_else(|| {
            let names: Vec<_> = Judge::ALL.iter().map(|j| j.as_str()).collect();
            format!("unknown judge {s:?}: expected one of {}", names.join(", "))
        })
    }
}

/// How the drawn validation worlds are drawn ([`TrainingConfig::validate_worlds`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValidateWorlds {
    Independent,
    Stratified,
}

/// Which validation jumps the bar reads ([`TrainingConfig::bar_reads`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BarReads {
    Nominal,
    All,
}

/// Jumps good enough to count: mean forward displacement and height above stance over the
/// test jumps, and the share that landed and stood (the 0.30 m, 0.35 m, 90 %).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bar {
    /// Mean forward displacement x_i, 0..=10 m. Default 0.30.
    pub displacement_m: f64,
    /// Mean height z_i above stance, 0..=10 m. Default 0.35.
    pub height_m: f64,
    /// Share of jumps landed and standing, 0..=1. Default 0.90.
    pub success: f64,
    /// **[reading]** Share of a validation's drawn-world jumps (`validate_perturbed_jumps`)
    /// landed and standing under `bar_reads = "nominal"`, 0..=1 (docs/METHOD.md §9). Default
    /// 0.90.
    pub drawn_success: f64,
}

impl Default for Bar {
    fn default() -> Self {
        Self { displacement_m: 0.30, height_m: 0.35, success: 0.90, drawn_success: 0.90 }
    }
}

/// Slack for figures measured in f32: 9 of 10 jumps is 0.9f32, which is 0.8999999761 as f64.
const BAR_SLACK: f64 = 1e-6;

impl Bar {
    pub fn passes(&self, displacement_m: f64, height_m: f64, success: f64) -> bool {
        at_least(displacement_m, self.displacement_m)
            && at_least(height_m, self.height_m)
            && self.stands(success)
    }

    /// Whether `success` of the jumps landed and stood is as many as the bar asks.
    pub fn stands(&self, success: f64) -> bool {
        at_least(success, self.success)
    }

    /// Whether `success` of the drawn-world validation jumps stood as many as the bar asks.
    pub fn stands_drawn(&self, success: f64) -> bool {
        at_least(success, self.drawn_success)
    }
}

/// `figure` reaches `floor`, within [`BAR_SLACK`].
fn at_least(figure: f64, floor: f64) -> bool {
    figure + BAR_SLACK >= floor
}

impl Default for TrainingConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            weights_every: 10,
            checkpoint_every_s: 120.0,
            checkpoints_kept: 3,
            max_updates: 0,
            max_episodes: 0,
            addr: "127.0.0.1:50051".into(),
            advertise_url: String::new(),
            metrics_addr: "127.0.0.1:9091".into(),
            web_addr: "127.0.0.1:8080".into(),
            replay_url: String::new(),
            envs_per_actor: 1,
            actor_timeout_s: 30.0,
            actor_buffer_episodes: 256,
            validate_every_s: 5.0,
            validate_every_episodes: 0,
            validate_jumps: 10,
            validate_seed: 500_000,
            validate_perturbed_jumps: 10,
            validate_worlds: ValidateWorlds::Independent,
            judge: Judge::TargetFirst,
            bar_reads: BarReads::Nominal,
            keep_passing: false,
            validation_quorum: 1,
            bar: Bar::default(),
        }
    }
}

/// One phase's soft actor-critic, eq. (3)–(7). Both phases use the same values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Hidden layer widths of the actor and of each critic (ReLU): 1 to 8 layers of 1..=8192
    /// units, at most 16 M parameters a network.
    /// Default [128, 128]; the paper: [512, 512, 512].
    pub hidden: Vec<usize>,
    /// Transitions per update, 1..=65536. Default 128; the paper: 1024.
    pub batch_size: usize,
    /// Adam learning rate of the actor, 0..=1. Default 3e-4; the paper: 5e-4 (docs/METHOD.md §7).
    pub lr_actor: f64,
    /// Adam learning rate of the critics, 0..=1. Default 3e-4; the paper: 1e-3.
    pub lr_critic: f64,
    /// Adam learning rate of the temperature α, 0..=1. Default 3e-4; the paper: 5e-4.
    pub lr_alpha: f64,
    /// Discount γ, 0..=1 (**[reading]**, §7). Default 0.99.
    pub gamma: f64,
    /// **[reading]** The flight-landing phase's own discount, 0..=1 (docs/METHOD.md §7). Every
    /// reward of that phase is a penalty, so under γ < 1 a touch-down put off, or never made,
    /// is charged less the later it comes. Default 0.99, the same as `gamma`.
    pub gamma_fl: f64,
    /// Polyak factor τ of the target critics, 0..=1 (**[reading]**, §7). Default 0.005.
    pub tau: f64,
    /// Target entropy H̄ of the temperature loss, eq. (7), −1000..=1000 (**[reading]**, §7).
    /// Default −dim(action) = −12.
    pub target_entropy: f64,
    /// Initial temperature α, 1e-8..=1000. Default 1.0.
    pub init_alpha: f64,
    /// **[reading]** Whether the critics' target carries the entropy bonus −α log π of eq. (6)
    /// (`true`, the paper) or not (`false`, default) (docs/METHOD.md §7).
    pub backup_entropy: bool,
    /// **[reading]** LayerNorm (no learned scale or shift) on the critics' hidden layers
    /// (`true`, default); the paper's critics are plain MLPs (`false`) (docs/METHOD.md §7).
    pub critic_layer_norm: bool,
    /// **[reading]** Dropout on the critics' hidden units, 0..=0.5 (docs/METHOD.md §7, DroQ):
    /// every critic pass of an update, the targets' included, zeroes each hidden unit after its
    /// ReLU with this probability. Default 0 (off, the paper).
    pub critic_dropout: f64,
    /// **[reading]** Policy averaging, 0..=1 (docs/METHOD.md §7): with τ_π > 0 each phase keeps
    /// an exponential moving average of its actor's weights, π̄ ← τ_π π + (1 − τ_π) π̄ after
    /// every update, and that average is the policy the actors run, the validations judge and
    /// the checkpoints export. The SAC losses still train the actor itself. Default 0 (off: the
    /// actor is the policy, as in the paper).
    pub policy_average_tau: f64,
    /// **[reading]** n-step returns, 1..=64 (docs/METHOD.md §7): each stored transition carries
    /// the discounted sum of its phase's next n rewards and the observation n steps on (fewer at
    /// the phase's end, which is then terminal), and the critics bootstrap with γⁿ. Needs both
    /// deadlines `"terminal"` (a truncated phase end would need γ^m for m < n). Default 3; the
    /// paper: 1 (eq. 6's one-step target).
    pub n_step: usize,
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
            gamma_fl: 0.99,
            tau: 0.005,
            target_entropy: -(Action::DIM as f64),
            init_alpha: 1.0,
            backup_entropy: false,
            critic_layer_norm: true,
            critic_dropout: 0.0,
            policy_average_tau: 0.0,
            n_step: 3,
        }
    }
}

impl TrainingConfig {
    /// The URL actors elsewhere are told (`advertise_url`, else from the bound address), and the
    /// one local actors use (loopback when bound to an unspecified address); `scheme` is
    /// "https" when the server speaks TLS.
    pub fn urls(&self, bound: std::net::SocketAddr, hostname: &str, scheme: &str) -> (String, String) {
        let local = if bound.ip().is_unspecified() {
            format!("{scheme}://127.0.0.1:{}", bound.port())
        } else {
            format!("{scheme}://{bound}")
        };
        let advertised = if !self.advertise_url.is_empty() {
            self.advertise_url.clone()
        } else if bound.ip().is_unspecified() && !hostname.is_empty() {
            format!("{scheme}://{hostname}:{}", bound.port())
        } else {
            local.clone()
        };
        (advertised, local)
    }
}

impl SacConfig {
    /// The paper's sizes and rates (§7).
    pub fn paper() -> Self {
        Self {
            hidden: vec![512, 512, 512],
            batch_size: 1024,
            lr_actor: 5e-4,
            lr_critic: 1e-3,
            lr_alpha: 5e-4,
            backup_entropy: true,
            critic_layer_norm: false,
            n_step: 1,
            ..Self::default()
        }
    }
}

/// The intrinsic curiosity module, eq. (18)–(22), on take-off transitions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcmConfig {
    /// Off: r_c ≡ 0 and no ICM update (ablation "without ICM", Fig. 11). Default on.
    pub enabled: bool,
    /// Hidden widths of the forward and of the inverse model, 1..=8192 units each. Default
    /// [128, 128]; the paper: [256, 256].
    pub hidden: Vec<usize>,
    /// Adam learning rate of both models, 0..=1. Default 1e-3 (the paper's).
    pub lr: f64,
    /// r_cmax of eq. (22), 0..=1e6. Default 100 (Table 2).
    pub r_cmax: f64,
    /// ω_c of eq. (8), 0..=1e4. Default 1 (Table 2).
    pub w_c: f64,
    /// Scale of the per-step r_c, 0..=1 (**[reading]**, docs/METHOD.md §6A.5). Default 0.01 (the
    /// control period, like every per-step term); the paper: 1.
    pub reward_scale: f64,
}

impl Default for IcmConfig {
    fn default() -> Self {
        Self { enabled: true, hidden: vec![128, 128], lr: 1e-3, r_cmax: 100.0, w_c: 1.0, reward_scale: 0.01 }
    }
}

impl IcmConfig {
    /// The paper's reading: r_c unscaled.
    pub fn paper() -> Self {
        Self { reward_scale: 1.0, ..Self::default() }
    }
}

/// The learner's checks.
pub(super) fn validate(s: &SacConfig, i: &IcmConfig, t: &TrainingConfig) -> Result<(), Invalid> {
    let checks = [
        ("sac.lr_actor", s.lr_actor, 0.0, 1.0),
        ("sac.lr_critic", s.lr_critic, 0.0, 1.0),
        ("sac.lr_alpha", s.lr_alpha, 0.0, 1.0),
        ("sac.gamma", s.gamma, 0.0, 1.0),
        ("sac.gamma_fl", s.gamma_fl, 0.0, 1.0),
        ("sac.tau", s.tau, 0.0, 1.0),
        ("sac.policy_average_tau", s.policy_average_tau, 0.0, 1.0),
        ("sac.critic_dropout", s.critic_dropout, 0.0, 0.5),
        ("sac.target_entropy", s.target_entropy, -1e3, 1e3),
        ("sac.init_alpha", s.init_alpha, 1e-8, 1e3),
        ("sac.batch_size", s.batch_size as f64, 1.0, 65536.0),
        ("sac.n_step", s.n_step as f64, 1.0, 64.0),
        ("icm.lr", i.lr, 0.0, 1.0),
        ("icm.r_cmax", i.r_cmax, 0.0, 1e6),
        ("icm.w_c", i.w_c, 0.0, 1e4),
        ("icm.reward_scale", i.reward_scale, 0.0, 1.0),
        ("training.weights_every", t.weights_every as f64, 1.0, 1e6),
        ("training.checkpoints_kept", t.checkpoints_kept as f64, 1.0, 1000.0),
        ("training.validate_jumps", t.validate_jumps as f64, 1.0, 1000.0),
        ("training.validate_every_episodes", t.validate_every_episodes as f64, 0.0, 1e6),
        ("training.validate_perturbed_jumps", t.validate_perturbed_jumps as f64, 0.0, 1000.0),
        ("training.validation_quorum", t.validation_quorum as f64, 1.0, 16.0),
        ("training.envs_per_actor", t.envs_per_actor as f64, 1.0, 64.0),
        ("training.actor_buffer_episodes", t.actor_buffer_episodes as f64, 0.0, 1e5),
        ("training.actor_timeout_s", t.actor_timeout_s, 1.0, 3600.0),
        ("training.bar.displacement_m", t.bar.displacement_m, 0.0, 10.0),
        ("training.bar.height_m", t.bar.height_m, 0.0, 10.0),
        ("training.bar.success", t.bar.success, 0.0, 1.0),
        ("training.bar.drawn_success", t.bar.drawn_success, 0.0, 1.0),
    ];
    for (key, v, lo, hi) in checks {
        in_range(key, v, lo, hi)?;
    }
    off_or_in_range("training.checkpoint_every_s", t.checkpoint_every_s, 1.0, 1e6)?;
    off_or_in_range("training.validate_every_s", t.validate_every_s, 1.0, 1e6)?;
    if t.addr.parse::<std::net::SocketAddr>().is_err() {
        return Err(Invalid::new(
            "training.addr",
            format!("{:?} is not a socket address such as 127.0.0.1:50051", t.addr),
        ));
    }
    if !t.metrics_addr.is_empty() && t.metrics_addr.parse::<std::net::SocketAddr>().is_err() {
        return Err(Invalid::new(
            "training.metrics_addr",
            format!("{:?} is neither \"\" (off) nor a socket address", t.metrics_addr),
        ));
    }
    if !t.web_addr.is_empty() && t.web_addr.parse::<std::net::SocketAddr>().is_err() {
        return Err(Invalid::new(
            "training.web_addr",
            format!("{:?} is neither \"\" (off) nor a socket address", t.web_addr),
        ));
    }
    if !(t.replay_url.is_empty()
        || t.replay_url.starts_with("http://")
        || t.replay_url.starts_with("https://"))
    {
        return Err(Invalid::new(
            "training.replay_url",
            format!("{:?} is neither \"\" (embedded) nor an http:// URL", t.replay_url),
        ));
    }
    for (key, h) in [("sac.hidden", &s.hidden), ("icm.hidden", &i.hidden)] {
        if h.is_empty() || h.len() > MAX_LAYERS || h.iter().any(|w| *w == 0 || *w > 8192) {
            return Err(Invalid::new(key, format!("{h:?}: give 1 to {MAX_LAYERS} layers of 1..=8192 units")));
        }
        let params = mlp_parameters(h);
        if params > MAX_PARAMETERS {
            return Err(Invalid::new(
                key,
                format!("{h:?}: about {params} parameters a network, over the {MAX_PARAMETERS} allowed"),
            ));
        }
    }
    Ok(())
}

/// Hidden layers a network may have.
const MAX_LAYERS: usize = 8;
/// Parameters one network may have (each is held many times over: targets, Adam's moments,
/// two phases): 16 M, 30 times the paper's 3 × 512.
const MAX_PARAMETERS: usize = 16_000_000;

/// The weights and biases of an MLP with hidden layers `h`, from an input as wide as a
/// critic's (observation, action, target) to an output as wide as the policy's.
fn mlp_parameters(h: &[usize]) -> usize {
    let (input, output) = (crate::spaces::OBS_DIM + crate::spaces::ACT_DIM + 2, 2 * crate::spaces::ACT_DIM);
    let widths: Vec<usize> = std::iter::once(input).chain(h.iter().copied()).chain([output]).collect();
    widths.windows(2).map(|w| (w[0] + 1) * w[1]).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hidden_layers_are_bounded_in_count_and_parameters() {
        let check = |h: Vec<usize>| {
            let s = SacConfig { hidden: h, ..SacConfig::default() };
            validate(&s, &IcmConfig::default(), &TrainingConfig::default()).map_err(|e| (e.key, e.reason))
        };
        check(vec![512, 512, 512]).expect("the paper's");
        check(vec![4096, 2048]).expect("8.4 M parameters");
        let (key, why) = check(vec![8192; 10]).unwrap_err();
        assert!(key == "sac.hidden" && why.contains("1 to 8 layers"), "{key}: {why}");
        let (key, why) = check(vec![8192, 8192]).unwrap_err();
        assert!(key == "sac.hidden" && why.contains("parameters"), "{key}: {why}");
    }

    #[test]
    fn actors_are_told_a_reachable_url() {
        let mut t = TrainingConfig::default();
        let any: std::net::SocketAddr = "0.0.0.0:50051".parse().unwrap();
        let lo: std::net::SocketAddr = "127.0.0.1:7".parse().unwrap();
        assert_eq!(t.urls(lo, "h", "http"), ("http://127.0.0.1:7".into(), "http://127.0.0.1:7".into()));
        assert_eq!(
            t.urls(any, "node-3", "http"),
            ("http://node-3:50051".into(), "http://127.0.0.1:50051".into())
        );
        assert_eq!(t.urls(any, "node-3", "https").0, "https://node-3:50051");
        t.advertise_url = "http://learner:50051".into();
        assert_eq!(t.urls(any, "node-3", "http").0, "http://learner:50051");
    }
}
