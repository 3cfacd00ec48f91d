//! The environment's TOML schema: robot, timing, actuator, task and reward values.
//!
//! Every field's default equals `shared/SPEC.md`; fields marked **[reading]** fix a choice the paper
//! leaves open (SPEC §n names the place). `EnvConfig::paper()` is the literal reading of the paper
//! (`assets/configs/paper.toml`); `EnvConfig::default()` carries the repairs of SPEC §6A.
//! Unknown keys and out-of-range values are errors naming the file, the key and the allowed range.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// The top-level tables of a tgpo config file that this schema reads.
pub const ENV_SECTIONS: [&str; 4] = ["sim", "actuator", "task", "reward"];
/// The tables the learner process reads from the same file: `[sac]`, `[icm]`, `[training]`
/// (`tgpo_learner::config`) and `[replay]` (`tgpo_replay::config`, embedded by the learner).
pub const LEARNER_SECTIONS: [&str; 4] = ["sac", "icm", "replay", "training"];

/// The whole environment configuration, one TOML table per section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    pub sim: SimConfig,
    pub actuator: ActuatorConfig,
    pub task: TaskConfig,
    pub reward: RewardConfig,
}

/// Physics: world, timing and solver (SPEC §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Robot description, relative paths from the working directory. Default `assets/aliengo.urdf`
    /// (resolved against the workspace root when not found in the working directory).
    pub urdf: PathBuf,
    /// Physics step in seconds, 1e-4..=0.01. Default 0.001 (**[reading]**, SPEC §1).
    pub dt: f32,
    /// Control period in seconds, a whole multiple of `dt`, ..=0.1. Default 0.01 (**[reading]**).
    pub control_dt: f32,
    /// Gravity, m/s², 0.1..=20. Default 9.81.
    pub gravity: f32,
    /// Coulomb friction coefficient of ground and robot, 0..=3. Default 0.8 (**[reading]**: the
    /// paper is silent; rapier averages the two colliders' values, so both get this one).
    pub friction: f32,
    /// Velocity-solver iterations per physics step, 1..=50. Default 4 (rapier's default).
    pub solver_iterations: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            urdf: PathBuf::from("assets/aliengo.urdf"),
            dt: 0.001,
            control_dt: 0.01,
            gravity: 9.81,
            friction: 0.8,
            solver_iterations: 4,
        }
    }
}

impl SimConfig {
    /// Physics steps per control step.
    pub fn substeps(&self) -> usize {
        (self.control_dt / self.dt).round() as usize
    }
}

/// The actuator law, eq. (1), and the motor's torque–speed envelope (SPEC §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// K_p of the thigh and calf joints, N·m/rad, 0..=1000. Default 100 (**[reading]**: with K_d 4
    /// the stance settles within 0.2 s and tracks a 0.3 rad step in ~40 ms; measured, README).
    pub kp: f32,
    /// K_d of the thigh and calf joints, N·m·s/rad, 0..=50. Default 4.
    pub kd: f32,
    /// K_p of the PD loop that holds the hip abduction joints (not policy-controlled), 0..=1000.
    pub kp_hip: f32,
    /// K_d of the hip abduction PD loop, 0..=50.
    pub kd_hip: f32,
    /// DC-motor envelope: torque in the direction of motion ≤ `tau_sat_ratio`·τ_max·(1 − |q̇|/q̇_max)
    /// (**[reading]**, SPEC §2). 0 turns the envelope off (clip to ±τ_max only), else 1..=10.
    /// Default 2.
    pub tau_sat_ratio: f32,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self { kp: 100.0, kd: 4.0, kp_hip: 100.0, kd_hip: 2.0, tau_sat_ratio: 2.0 }
    }
}

/// How the policy's [−1, 1] outputs become eq. (1)'s q_d, q̇_d, τ_ff (SPEC §4, §6A item 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMapping {
    /// Around the stance pose: q_d = q_stance + a·Δq, q̇_d = a·q̇_max·s_v, τ_ff = a·τ_max·s_τ.
    Stance,
    /// Literal: linear onto the joint range, ±q̇_max and ±τ_max of Table 1.
    Paper,
}

/// When the take-off phase ends (SPEC §5, §6A item 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LiftOffRule {
    /// All four feet unloaded while the trunk COM is above z_s and rising.
    Rising,
    /// Literal: all four feet unloaded.
    Paper,
}

/// What p_i = (x_i, z_i) measures (SPEC §6 r_pos, §6A item 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JumpMeasure {
    /// What happens from lift-off to touch-down, counted only when the robot touches down on
    /// its four feet with the pitch inside eq. (17)'s interval [−10°, 20°]: a flight that ends
    /// nose-down, in a tumble or on the back is no jump (x_i = z_i = 0).
    Landed,
    /// Only what happens from lift-off on; no lift-off, no jump (x_i = z_i = 0).
    FromLiftOff,
    /// Literal: the episode's largest forward COM displacement and height above z_s.
    Paper,
}

/// Who acts in the evaluation's settle window after touch-down (SPEC §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SettleAction {
    /// π_fl keeps acting (SPEC §5 literally).
    Policy,
    /// The stance command holds (a stand controller takes over after landing).
    Stance,
}

/// What running out of steps in a phase means (SPEC §6A item 5; the flight-landing phase by
/// the same reasoning).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TakeOffDeadline {
    /// A terminal failure of the phase, charged the once-per-phase terms of no jump.
    Terminal,
    /// Literal reading of SPEC §5: a truncation (bootstrapped) that still gets its once terms.
    Truncate,
}

/// Episode, phases and targets (SPEC §5, §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Stance trunk-COM height z_s, m, 0.2..=0.5. Default 0.35.
    pub z_s: f32,
    /// Target forward displacement x_d, m, 0..=2. Default 0.4.
    pub x_d: f32,
    /// Target height above stance z_d, m, 0.01..=2. Default 0.4.
    pub z_d: f32,
    /// Episode step limit N in control steps, both phases together, 1..=10000. Default 150.
    pub max_steps: usize,
    /// The take-off phase's deadline: control steps without lift-off before the phase fails,
    /// 1..=10000, capped by `max_steps` (**[reading]**, SPEC §6A.5). Default 50: the scripted
    /// jump lifts off at step 37, and a failure charged at step 150 is discounted by
    /// γ¹⁵⁰ ≈ 0.22, so that standing still beat every jump but a near-perfect one (measured: the
    /// lift-off rate fell from 70 % to 15 % in 700 episodes). The paper reading: 150 (= N).
    pub take_off_max_steps: usize,
    /// Evaluation only: settle window after touch-down, seconds, 0..=10. Default 1.0.
    pub settle_s: f32,
    /// **[reading]** Who acts in the settle window: `policy` (π_fl, SPEC §5) or `stance` (the
    /// stance command, as a stand controller would). Default `stance`: π_fl is trained only up
    /// to touch-down (Algorithm 1), so what it does after is extrapolation; measured on one
    /// policy: 0 of 50 test jumps stood with π_fl (it hops on), 50 of 50 with the stance
    /// command. README: Results gives the success rate both ways.
    pub settle_action: SettleAction,
    /// **[reading]** Training's landing subphase, s: after touch-down π_fl keeps acting this
    /// long (per-step r_traj); falling (the settle test: trunk below 0.2 m, |pitch| ≥ 30°, or
    /// anything but the feet on the ground) ends it charged r_comx of a tumble. 0 = the paper
    /// and the default: the phase ends at touch-down. Measured with 0.5 s: the flight-landing
    /// policy had not learned to stand within 1,400 episodes and the take-off stopped learning.
    pub train_settle_s: f32,
    /// Stance thigh angle, rad (the PD target of a zero action, and the reset pose's source).
    /// Default 0.80: with the default gains its loaded equilibrium puts the COM at z_s (measured).
    pub stance_thigh: f32,
    /// Stance calf angle, rad, within the calf's limits. Default −1.60.
    pub stance_calf: f32,
    /// Stance hip abduction angle, rad (held by PD). Default 0.
    pub stance_hip: f32,
    /// Reset randomization: joint angles uniformly within ± this, rad, 0..=0.3. Default 0.03.
    pub reset_joint_noise: f32,
    /// Reset randomization: trunk height uniformly within ± this above the standing height, m,
    /// 0..=0.05 (only upward offsets are used so that feet never start inside the ground).
    /// Default 0.005.
    pub reset_height_noise: f32,
    /// A foot is in contact when its normal force exceeds this, N, 0..=50. Default 0.5
    /// (**[reading]**: "zero" in the paper; this keeps solver noise from counting).
    pub contact_threshold: f32,
    /// **[reading]** SPEC §4 / §6A.4. Default `stance`.
    pub action_mapping: ActionMapping,
    /// Δq of the `stance` mapping, rad, 0..=3. Default 1.0.
    pub delta_q: f32,
    /// s_v of the `stance` mapping (q̇_d = a·q̇_max·s_v), 0..=1. Default 0.25.
    pub s_v: f32,
    /// s_τ of the `stance` mapping (τ_ff = a·τ_max·s_τ), 0..=1. Default 1.0.
    pub s_tau: f32,
    /// **[reading]** SPEC §6A.2. Default `rising`.
    pub lift_off: LiftOffRule,
    /// **[reading]** SPEC §6A.5. Default `landed`: with `from_lift_off` the take-off learned
    /// pushes that pitch the robot nose-down through −90° in flight (measured: x_i 0.74 m, no
    /// touch-down in 50 of 50 test jumps), and counting any touch-down, jumps that land at −30°
    /// and fall on the nose (0 of 50 stood): nothing in the take-off reward sees the landing.
    pub jump_measure: JumpMeasure,
    /// **[reading]** SPEC §6A.5. Default `terminal`.
    pub take_off_deadline: TakeOffDeadline,
    /// **[reading]**: a flight-landing phase without touch-down by N is a terminal failure
    /// (`terminal`, default; it still gets the landing terms of where it is) or a bootstrapped
    /// truncation (`truncate`, SPEC §5 literally). Bootstrapped, a robot lying on its back at N
    /// looks like it could go on forever, which no landing term ever charges; measured: the
    /// flight-landing critic ran away (Q ≈ 1,800 with every reward ≤ 0) and few jumps landed.
    pub landing_deadline: TakeOffDeadline,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            z_s: 0.35,
            x_d: 0.4,
            z_d: 0.4,
            max_steps: 150,
            take_off_max_steps: 50,
            settle_s: 1.0,
            settle_action: SettleAction::Stance,
            train_settle_s: 0.0,
            stance_thigh: 0.80,
            stance_calf: -1.60,
            stance_hip: 0.0,
            reset_joint_noise: 0.03,
            reset_height_noise: 0.005,
            contact_threshold: 0.5,
            action_mapping: ActionMapping::Stance,
            delta_q: 1.0,
            s_v: 0.25,
            s_tau: 1.0,
            lift_off: LiftOffRule::Rising,
            jump_measure: JumpMeasure::Landed,
            take_off_deadline: TakeOffDeadline::Terminal,
            landing_deadline: TakeOffDeadline::Terminal,
        }
    }
}

/// How the target-guided factor λ of eq. (23) is applied (SPEC §6, §6A item 3).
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

/// What r_pos of eq. (11) is measured against (SPEC §6A: every term ≤ 0 makes waiting cheap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PosBaseline {
    /// Literal: r_pos as eq. (11) writes it, ≤ 0.
    None,
    /// r_pos(p_i) − r_pos(no jump): 0 for no jump, > 0 for any jump closer to p_d, so that a
    /// discounted learner gains by jumping early rather than by waiting for the deadline.
    NoJump,
}

/// How the per-step trajectory penalty r_traj is scaled (SPEC §6A item 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajScale {
    /// Errors normalized by joint range, velocity limit and τ_max; every per-step term × control_dt.
    NormalizedDt,
    /// Literal: raw N·m and rad/s, once per control step.
    Paper,
}

/// Units of the pitch terms r_φtf, r_φfl (SPEC §6A item 5).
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
    /// ς_z of r_pos. Default 1.
    pub sigma_z: f32,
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
    /// ε_q of the flight-landing r_traj. Default 2.
    pub eps_q_fl: f32,
    /// ε_q̇ of the flight-landing r_traj. Default 1.
    pub eps_qd_fl: f32,
    /// ε_τ of the flight-landing r_traj. Default 0.5.
    pub eps_tau_fl: f32,
    /// r_comx when its interval is empty (tumble, crossed legs), m of distance, 0..=100.
    /// Default 1.0 (**[reading]**: "a large negative value"; 1 m exceeds any in-range distance).
    pub comx_empty_penalty: f32,
    /// **[reading]** SPEC §6A.3. Default `signed`.
    pub lambda: LambdaMode,
    /// λ_min of the `floored` mode, 0..=1. Default 0.5.
    pub lambda_min: f32,
    /// **[reading]** SPEC §6A.1. Default `normalized_dt`.
    pub traj_scale: TrajScale,
    /// **[reading]** SPEC §6A.5: units of the pitch terms. Default `rad`.
    pub pitch_unit: AngleUnit,
    /// **[reading]**: r_pos against no jump (`no_jump`) or as written (`none`). Default `no_jump`.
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
            sigma_z: 1.0,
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

impl EnvConfig {
    /// The literal reading of the paper (SPEC §6A: "the `paper` reading").
    pub fn paper() -> Self {
        let mut c = Self::default();
        c.task.action_mapping = ActionMapping::Paper;
        c.task.lift_off = LiftOffRule::Paper;
        c.task.jump_measure = JumpMeasure::Paper;
        c.task.take_off_deadline = TakeOffDeadline::Truncate;
        c.task.landing_deadline = TakeOffDeadline::Truncate;
        c.task.train_settle_s = 0.0;
        c.task.settle_action = SettleAction::Policy;
        c.task.take_off_max_steps = c.task.max_steps;
        c.reward.lambda = LambdaMode::Paper;
        c.reward.traj_scale = TrajScale::Paper;
        c.reward.pitch_unit = AngleUnit::Deg;
        c.reward.pos_baseline = PosBaseline::None;
        c
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Io { file: path.to_path_buf(), source: e })?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates TOML text; `file` names the source in errors. The tables of
    /// [`LEARNER_SECTIONS`] belong to the learner and are left to it.
    pub fn from_toml(text: &str, file: &Path) -> Result<Self, ConfigError> {
        /// The file: our tables, checked strictly, and the learner's, left alone.
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            #[serde(default)]
            sim: SimConfig,
            #[serde(default)]
            actuator: ActuatorConfig,
            #[serde(default)]
            task: TaskConfig,
            #[serde(default)]
            reward: RewardConfig,
            // LEARNER_SECTIONS:
            #[serde(default, rename = "sac")]
            _sac: Option<toml::Value>,
            #[serde(default, rename = "icm")]
            _icm: Option<toml::Value>,
            #[serde(default, rename = "replay")]
            _replay: Option<toml::Value>,
            #[serde(default, rename = "training")]
            _training: Option<toml::Value>,
        }
        let f: File = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { file: file.to_path_buf(), message: e.to_string() })?;
        let cfg = Self { sim: f.sim, actuator: f.actuator, task: f.task, reward: f.reward };
        cfg.validate().map_err(|(key, value, range)| ConfigError::OutOfRange {
            file: file.to_path_buf(),
            key,
            value,
            range,
        })?;
        Ok(cfg)
    }

    /// Checks every numeric value against its documented range: `Err((key, value, range))`.
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        let (s, a, t, r) = (&self.sim, &self.actuator, &self.task, &self.reward);
        let f = |x: f32| x as f64;
        let checks: Vec<(&str, f64, f64, f64)> = vec![
            ("sim.dt", f(s.dt), 1e-4, 0.01),
            ("sim.control_dt", f(s.control_dt), f(s.dt), 0.1),
            ("sim.gravity", f(s.gravity), 0.1, 20.0),
            ("sim.friction", f(s.friction), 0.0, 3.0),
            ("sim.solver_iterations", s.solver_iterations as f64, 1.0, 50.0),
            ("actuator.kp", f(a.kp), 0.0, 1000.0),
            ("actuator.kd", f(a.kd), 0.0, 50.0),
            ("actuator.kp_hip", f(a.kp_hip), 0.0, 1000.0),
            ("actuator.kd_hip", f(a.kd_hip), 0.0, 50.0),
            ("actuator.tau_sat_ratio", f(a.tau_sat_ratio), 0.0, 10.0),
            ("task.z_s", f(t.z_s), 0.2, 0.5),
            ("task.x_d", f(t.x_d), 0.0, 2.0),
            ("task.z_d", f(t.z_d), 0.01, 2.0),
            ("task.max_steps", t.max_steps as f64, 1.0, 10000.0),
            ("task.take_off_max_steps", t.take_off_max_steps as f64, 1.0, 10000.0),
            ("task.settle_s", f(t.settle_s), 0.0, 10.0),
            ("task.train_settle_s", f(t.train_settle_s), 0.0, 10.0),
            ("task.stance_thigh", f(t.stance_thigh), -2.0943951, 4.1887902),
            ("task.stance_calf", f(t.stance_calf), -2.7750735, -0.6457718),
            ("task.stance_hip", f(t.stance_hip), -1.2217305, 1.2217305),
            ("task.reset_joint_noise", f(t.reset_joint_noise), 0.0, 0.3),
            ("task.reset_height_noise", f(t.reset_height_noise), 0.0, 0.05),
            ("task.contact_threshold", f(t.contact_threshold), 0.0, 50.0),
            ("task.delta_q", f(t.delta_q), 0.0, 3.0),
            ("task.s_v", f(t.s_v), 0.0, 1.0),
            ("task.s_tau", f(t.s_tau), 0.0, 1.0),
            ("reward.mu", f(r.mu), 0.0, 1.0),
            ("reward.delta", f(r.delta), 0.0, 2.0),
            ("reward.comx_empty_penalty", f(r.comx_empty_penalty), 0.0, 100.0),
            ("reward.lambda_min", f(r.lambda_min), 0.0, 1.0),
        ];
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
            ("reward.eps_q_fl", r.eps_q_fl),
            ("reward.eps_qd_fl", r.eps_qd_fl),
            ("reward.eps_tau_fl", r.eps_tau_fl),
        ];
        let weight_checks = weights.iter().map(|(k, v)| (*k, f(*v), 0.0, 1e4));
        for (key, value, lo, hi) in checks.into_iter().chain(weight_checks) {
            if !(value.is_finite() && value >= lo && value <= hi) {
                return Err((key.to_string(), format!("{value}"), format!("{lo}..={hi}")));
            }
        }
        if a.tau_sat_ratio != 0.0 && a.tau_sat_ratio < 1.0 {
            return Err((
                "actuator.tau_sat_ratio".into(),
                format!("{}", a.tau_sat_ratio),
                "0 (off) or 1..=10".into(),
            ));
        }
        if r.pos_baseline == PosBaseline::NoJump
            && matches!(r.lambda, LambdaMode::Paper | LambdaMode::Floored)
        {
            // λ·μ of eq. (8) assume r_tf0 ≤ 0: on a positive reward they would punish progress.
            return Err((
                "reward.pos_baseline".into(),
                "\"no_jump\"".into(),
                "\"none\", or \"no_jump\" with reward.lambda = \"signed\" or \"off\"".into(),
            ));
        }
        let ratio = s.control_dt / s.dt;
        if (ratio - ratio.round()).abs() > 1e-3 {
            return Err((
                "sim.control_dt".into(),
                format!("{}", s.control_dt),
                format!("a whole multiple of sim.dt = {}", s.dt),
            ));
        }
        Ok(())
    }

    /// The URDF path: as given if it exists, else relative to the workspace root (so tests and
    /// binaries run from any crate directory find `assets/`).
    pub fn urdf_path(&self) -> PathBuf {
        resolve_asset(&self.sim.urdf)
    }
}

/// Resolves a relative asset path: the working directory first, then the workspace root.
pub fn resolve_asset(path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let candidate = root.join(path);
    if candidate.exists() {
        candidate
    } else {
        path.to_path_buf()
    }
}
