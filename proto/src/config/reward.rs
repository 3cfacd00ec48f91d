//! The reward of docs/METHOD.md §6: Table 2's weights and scales, the target-guided factor
//! λ of eq. (23), and the readings that fix the literal terms (§6A).

use serde::{Deserialize, Serialize};

use super::{in_range, Config, Invalid};

/// How the target-guided factor λ of eq. (23) is applied (docs/METHOD.md §6, §6A.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LambdaMode {
    /// λ_eff = λ_min + (1 − λ_min)·λ.
    Floored,
    /// Literal eq. (23).
    Paper,
    /// Ablation "without target-guided factor" (Fig. 11): λ ≡ 1 and μ not applied.
    Off,
    /// For rewards of either sign (with `pos_baseline = "no_jump"` a jump's r_pos is > 0): when
    /// p_i is closer to p_d than p_{i−1} (progress), g = λ_eff·μ-factor (floored as `floored`)
    /// scales the take-off penalties (terms < 0) by g and its rewards (≥ 0) by 2 − g; otherwise
    /// both by 1. Progress in a steady direction and landing near the target pay most, and
    /// repeating the last outcome (no progress) earns no bonus: eq. (23)'s fixed point is gone.
    Signed,
}

/// What r_pos of eq. (11) is measured against (docs/METHOD.md §6A: every term ≤ 0 makes waiting cheap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PosBaseline {
    /// Literal: r_pos as eq. (11) writes it, ≤ 0.
    None,
    /// r_pos(p_i) − r_pos(no jump): 0 for no jump, > 0 for any jump closer to p_d, so that a
    /// discounted learner gains by jumping early rather than by waiting for the deadline.
    NoJump,
}

/// How the per-step trajectory penalty r_traj is scaled (docs/METHOD.md §6A.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajScale {
    /// Errors normalized by joint range, velocity limit and τ_max; every per-step term × control_dt.
    NormalizedDt,
    /// Literal: raw N·m and rad/s, once per control step.
    Paper,
}

/// Units of the pitch terms r_φtf, r_φfl (docs/METHOD.md §6A.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    Rad,
    Deg,
}

/// Table 2 weights and the reward readings. Names follow the paper's symbols.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// ω_pos, weight of r_pos (eq. 11) in r_tf0. Default 50.
    pub w_pos: f32,
    /// ω_vel, weight of r_vel (eq. 12). Default 1.
    pub w_vel: f32,
    /// ω_traj of the take-off phase. Default 2.
    pub w_traj_tf: f32,
    /// ω_φtf, weight of r_φtf (eq. 14). Default 1.
    pub w_phi_tf: f32,
    /// ς_x of r_pos. Default 1.5.
    pub sigma_x: f32,
    /// **[reading]** ς_z of r_pos. Default 1.5, as much as ς_x: a centimetre of height
    /// weighs as much as one of distance (docs/METHOD.md §6, eq. 11; why: §6A.5). Table 2: 1.
    pub sigma_z: f32,
    /// **[reading]** The weight of an error past the target (a longer or higher jump than
    /// x_d, z_d) in r_pos and the judge's score, relative to one short of it, 0..=1
    /// (docs/METHOD.md §6): below 1, eq. (11)'s L1 distance becomes a quantile loss whose
    /// optimum lands a share 1/(1 + w) of jumps at or past the target. Default 1 (the paper).
    pub overshoot_weight: f32,
    /// ϱ_x of r_vel. Default 1.
    pub rho_x: f32,
    /// ϱ_z of r_vel. Default 1.
    pub rho_z: f32,
    /// ε_q of the take-off r_traj (eq. 13). Default 1.
    pub eps_q_tf: f32,
    /// ε_q̇ of the take-off r_traj. Default 1.
    pub eps_qd_tf: f32,
    /// ε_τ of the take-off r_traj. Default 1.
    pub eps_tau_tf: f32,
    /// μ, the factor on r_tf0 when ‖p_d − p_i‖ ≤ δ (eq. 24). Default 0.2.
    pub mu: f32,
    /// δ of eq. (24), m. Default 0.15.
    pub delta: f32,
    /// ω_traj of the flight-landing phase. Default 2.
    pub w_traj_fl: f32,
    /// ω_comx, weight of r_comx (eq. 15). Default 2.
    pub w_comx: f32,
    /// ω_comz, weight of r_comz (eq. 16). Default 1.
    pub w_comz: f32,
    /// ω_φfl, weight of r_φfl (eq. 17). Default 1.
    pub w_phi_fl: f32,
    /// ω_stand: **[reading]**, not in the paper (docs/METHOD.md §5). Paid to the flight-landing
    /// phase when its landing stands through training's settle window (`task.train_settle_s`),
    /// the one positive reward that phase has. Default 2; 0 = off (the paper).
    pub w_stand: f32,
    /// ε_q of the flight-landing r_traj. Default 2.
    pub eps_q_fl: f32,
    /// ε_q̇ of the flight-landing r_traj. Default 1.
    pub eps_qd_fl: f32,
    /// ε_τ of the flight-landing r_traj. Default 0.5.
    pub eps_tau_fl: f32,
    /// r_comx when its interval is empty (tumble, crossed legs), m of distance, 0..=100.
    /// Default 1.0 (**[reading]**: the paper's "a large negative value", docs/METHOD.md §6).
    pub comx_empty_penalty: f32,
    /// **[reading]** How λ of eq. (23) and μ of eq. (24) apply (docs/METHOD.md §6A.3).
    /// Default `signed`; the paper: `paper`.
    pub lambda: LambdaMode,
    /// λ_min of the `floored` mode, 0..=1. Default 0.5.
    pub lambda_min: f32,
    /// **[reading]** Scale of the per-step r_traj (docs/METHOD.md §6A.1). Default
    /// `normalized_dt`; the paper: `paper`.
    pub traj_scale: TrajScale,
    /// **[reading]** Units of the pitch terms (docs/METHOD.md §6A.5). Default `rad`; the paper:
    /// `deg`.
    pub pitch_unit: AngleUnit,
    /// **[reading]** r_pos against no jump (`no_jump`, default) or as eq. (11) writes it
    /// (`none`, the paper) (docs/METHOD.md §6A.3).
    pub pos_baseline: PosBaseline,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            w_pos: 50.0,
            w_vel: 1.0,
            w_traj_tf: 2.0,
            w_phi_tf: 1.0,
            sigma_x: 1.5,
            sigma_z: 1.5,
            overshoot_weight: 1.0,
            rho_x: 1.0,
            rho_z: 1.0,
            eps_q_tf: 1.0,
            eps_qd_tf: 1.0,
            eps_tau_tf: 1.0,
            mu: 0.2,
            delta: 0.15,
            w_traj_fl: 2.0,
            w_comx: 2.0,
            w_comz: 1.0,
            w_phi_fl: 1.0,
            w_stand: 2.0,
            eps_q_fl: 2.0,
            eps_qd_fl: 1.0,
            eps_tau_fl: 0.5,
            comx_empty_penalty: 1.0,
            lambda: LambdaMode::Signed,
            lambda_min: 0.5,
            traj_scale: TrajScale::NormalizedDt,
            pitch_unit: AngleUnit::Rad,
            pos_baseline: PosBaseline::NoJump,
        }
    }
}

/// Eq. (11)'s distance of p from the target p_d, ς_x e_x + ς_z e_z: e is the shortfall below
/// the target and `overshoot` × the excess past it (1: |p − p_d| as eq. (11) writes it; 0: the
/// shortfall alone).
pub fn target_distance(p: [f32; 2], p_d: [f32; 2], sigma: [f32; 2], overshoot: f32) -> f32 {
    let e = |v: f32, d: f32| if v > d { overshoot * (v - d) } else { d - v };
    sigma[0] * e(p[0], p_d[0]) + sigma[1] * e(p[1], p_d[1])
}

impl RewardConfig {
    /// [`target_distance`] with this config's ς_x, ς_z and overshoot weight: −r_pos of eq. (11).
    pub fn target_distance(&self, p: [f32; 2], p_d: [f32; 2]) -> f32 {
        target_distance(p, p_d, [self.sigma_x, self.sigma_z], self.overshoot_weight)
    }

    /// The literal reading (docs/METHOD.md §6A).
    pub fn paper() -> Self {
        Self {
            lambda: LambdaMode::Paper,
            traj_scale: TrajScale::Paper,
            pitch_unit: AngleUnit::Deg,
            pos_baseline: PosBaseline::None,
            w_stand: 0.0,
            sigma_z: 1.0,
            ..Self::default()
        }
    }
}

/// The reward's checks.
pub(super) fn validate(c: &Config) -> Result<(), Invalid> {
    let (t, r) = (&c.task, &c.reward);
    let checks = [
        ("reward.mu", r.mu, 0.0, 1.0),
        ("reward.delta", r.delta, 0.0, 2.0),
        ("reward.comx_empty_penalty", r.comx_empty_penalty, 0.0, 100.0),
        ("reward.lambda_min", r.lambda_min, 0.0, 1.0),
        ("reward.overshoot_weight", r.overshoot_weight, 0.0, 1.0),
    ];
    // Table 2's weights and scales: non-negative.
    let weights = [
        ("reward.w_pos", r.w_pos),
        ("reward.w_vel", r.w_vel),
        ("reward.w_traj_tf", r.w_traj_tf),
        ("reward.w_phi_tf", r.w_phi_tf),
        ("reward.sigma_x", r.sigma_x),
        ("reward.sigma_z", r.sigma_z),
        ("reward.rho_x", r.rho_x),
        ("reward.rho_z", r.rho_z),
        ("reward.eps_q_tf", r.eps_q_tf),
        ("reward.eps_qd_tf", r.eps_qd_tf),
        ("reward.eps_tau_tf", r.eps_tau_tf),
        ("reward.w_traj_fl", r.w_traj_fl),
        ("reward.w_comx", r.w_comx),
        ("reward.w_comz", r.w_comz),
        ("reward.w_phi_fl", r.w_phi_fl),
        ("reward.w_stand", r.w_stand),
        ("reward.eps_q_fl", r.eps_q_fl),
        ("reward.eps_qd_fl", r.eps_qd_fl),
        ("reward.eps_tau_fl", r.eps_tau_fl),
    ];
    for (key, value, lo, hi) in checks.into_iter().chain(weights.map(|(k, v)| (k, v, 0.0, 1e4))) {
        in_range(key, value, lo, hi)?;
    }
    if r.pos_baseline == PosBaseline::NoJump && matches!(r.lambda, LambdaMode::Paper | LambdaMode::Floored) {
        // λ·μ of eq. (8) assume r_tf0 ≤ 0: on a positive reward they would punish progress.
        return Err(Invalid::new(
            "reward.pos_baseline",
            "\"no_jump\" needs reward.lambda = \"signed\" or \"off\" (or pos_baseline = \"none\")",
        ));
    }
    if r.w_stand > 0.0 && t.train_settle_s <= 0.0 {
        return Err(Invalid::new(
            "reward.w_stand",
            "pays a landing that stands through training's settle window: it needs task.train_settle_s > 0",
        ));
    }
    Ok(())
}
