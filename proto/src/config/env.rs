//! The environment's tables: `[sim]`, `[actuator]`, `[task]`, `[reward]`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{in_range, Config, Invalid};

/// Physics: world, timing and solver (docs/METHOD.md §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Robot description, relative paths from the working directory. Default `assets/aliengo.urdf`
    /// (resolved against the workspace root when not found in the working directory).
    pub urdf: PathBuf,
    /// Physics step in seconds, 1e-4..=0.01. Default 0.001 (**[reading]**, docs/METHOD.md §1).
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
    /// Projected Gauss–Seidel passes inside each solver iteration, 1..=50. Default 1 (rapier's
    /// default). One iteration of two passes is 2.2× faster than the default and keeps the
    /// physics tests (docs/BENCHMARKS.md); the seeds tables were measured on the default.
    pub pgs_iterations: usize,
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
            pgs_iterations: 1,
        }
    }
}

impl SimConfig {
    /// Physics steps per control step.
    pub fn substeps(&self) -> usize {
        (self.control_dt / self.dt).round() as usize
    }
}

/// The actuator law, eq. (1), and the motor's torque–speed envelope (docs/METHOD.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// K_p of eq. (1) for the thigh and calf joints, N·m/rad, 0..=1000. Default 100
    /// (**[reading]**, docs/METHOD.md §2).
    pub kp: f32,
    /// K_d of eq. (1) for the thigh and calf joints, N·m·s/rad, 0..=50. Default 4 (**[reading]**, §2).
    pub kd: f32,
    /// K_p of the PD loop that holds the hip abduction joints (not policy-controlled),
    /// N·m/rad, 0..=1000. Default 100.
    pub kp_hip: f32,
    /// K_d of the hip abduction PD loop, N·m·s/rad, 0..=50. Default 2.
    pub kd_hip: f32,
    /// DC-motor envelope: torque in the direction of motion ≤ `tau_sat_ratio`·τ_max·(1 − |q̇|/q̇_max)
    /// (**[reading]**, docs/METHOD.md §2). 0 turns the envelope off (clip to ±τ_max only), else 1..=10.
    /// Default 2.
    pub tau_sat_ratio: f32,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self { kp: 100.0, kd: 4.0, kp_hip: 100.0, kd_hip: 2.0, tau_sat_ratio: 2.0 }
    }
}

/// How the policy's [−1, 1] outputs become eq. (1)'s q_d, q̇_d, τ_ff (docs/METHOD.md §4, §6A.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMapping {
    /// Around the stance pose: q_d = q_stance + a·Δq, q̇_d = a·q̇_max·s_v, τ_ff = a·τ_max·s_τ.
    Stance,
    /// Literal: linear onto the joint range, ±q̇_max and ±τ_max of Table 1.
    Paper,
}

/// When the take-off phase ends (docs/METHOD.md §5, §6A.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LiftOffRule {
    /// All four feet unloaded while the trunk COM is above z_s and rising.
    Rising,
    /// Literal: all four feet unloaded.
    Paper,
}

/// What p_i = (x_i, z_i) measures (docs/METHOD.md §6 r_pos, §6A.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JumpMeasure {
    /// What happens from lift-off to touch-down, counted only when the robot touches down on
    /// its four feet with the pitch inside `task.landed_pitch_deg`: a flight that ends
    /// nose-down, in a tumble or on the back is no jump (x_i = z_i = 0).
    Landed,
    /// Only what happens from lift-off on; no lift-off, no jump (x_i = z_i = 0).
    FromLiftOff,
    /// Literal: the episode's largest forward COM displacement and height above z_s.
    Paper,
}

/// Who acts in the evaluation's settle window after touch-down (docs/METHOD.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SettleAction {
    /// π_fl keeps acting (docs/METHOD.md §5 literally).
    Policy,
    /// The stance command holds (a stand controller takes over after landing).
    Stance,
}

/// Who pays for a fall in training's settle window (`task.train_fall_charges`,
/// docs/METHOD.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FallCharge {
    /// The take-off: the jump is not landed (p_i = 0).
    TakeOff,
    /// π_fl alone: the take-off keeps its jump; π_fl loses r_stand (and, acting through the
    /// window, is charged r_comx of a tumble).
    FlightLanding,
}

/// What running out of steps in a phase means (docs/METHOD.md §6A.5; the flight-landing phase by
/// the same reasoning).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhaseDeadline {
    /// A terminal failure of the phase, charged the once-per-phase terms of no jump.
    Terminal,
    /// Literal reading of docs/METHOD.md §5: a truncation (bootstrapped) that still gets its once terms.
    Truncate,
}

/// Episode, phases and targets (docs/METHOD.md §5, §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Stance trunk-COM height z_s, m, 0.2..=0.5. Default 0.35.
    pub z_s: f32,
    /// Target forward displacement x_d, m, 0..=2. Default 0.4.
    pub x_d: f32,
    /// Target height above stance z_d, m, 0.01..=2. Default 0.4.
    pub z_d: f32,
    /// **[reading]** The target-conditioned reading (docs/METHOD.md §10): each training
    /// episode draws its target (x_d, z_d) uniformly from `x_d_range` × `z_d_range`, both
    /// phases' networks read it (the observation's last two values), and the rewards and λ use
    /// it. `x_d`, `z_d` stay the target of `actor eval` without `--target`. Default false: the
    /// paper's one target, and networks that read the robot's 17 values only.
    pub target_conditioned: bool,
    /// The range of x_d drawn per episode under `target_conditioned`, m, [low, high] within
    /// `x_d`'s bounds. Default [0.10, 0.50].
    pub x_d_range: [f32; 2],
    /// The range of z_d, m, [low, high] within `z_d`'s bounds. Default [0.15, 0.40].
    pub z_d_range: [f32; 2],
    /// Episode step limit N in control steps, both phases together, 1..=10000. Default 150.
    pub max_steps: usize,
    /// The take-off phase's deadline: control steps without lift-off before the phase fails,
    /// 1..=10000, capped by `max_steps` (**[reading]**, docs/METHOD.md §6A.5). Default 50; the
    /// paper: 150 (= N).
    pub take_off_max_steps: usize,
    /// Evaluation only: settle window after touch-down, seconds, 0..=10. Default 1.0.
    pub settle_s: f32,
    /// **[reading]** Who acts in the settle window, in evaluation and in training's
    /// (`train_settle_s`): `policy` (π_fl) or `stance` (the stance command, as a stand
    /// controller would). Default `stance`; the paper: `policy` (docs/METHOD.md §5).
    pub settle_action: SettleAction,
    /// **[reading]** Training's settle window, s, 0..=10: after touch-down, whoever
    /// `settle_action` names acts this long, and falling (trunk below 0.2 m, |pitch| ≥ 30°, or
    /// anything but the feet on the ground) ends it. Held by the stance command, it is no
    /// one's transitions; who pays for a fall is `train_fall_charges`. With π_fl acting, it is
    /// π_fl's landing subphase (per-step r_traj, a fall charged r_comx of a tumble). Default
    /// 1.0 (held by the stance command as `settle_action` says); the paper: 0, the phase ends at
    /// touch-down and nothing after it is seen (docs/METHOD.md §5).
    pub train_settle_s: f32,
    /// **[reading]** Who pays for a fall in training's settle window: `take_off` (the jump is
    /// not landed, p_i = 0) or `flight_landing` (default: the take-off keeps its jump and only
    /// π_fl pays: no r_stand, and with π_fl acting a tumble's r_comx), so that a take-off can
    /// learn a higher jump while π_fl learns to stand it (docs/METHOD.md §5).
    pub train_fall_charges: FallCharge,
    /// Stance thigh angle, rad, within the thigh's limits (the PD target of a zero action, and
    /// the reset pose's source). Default 0.80 (its loaded equilibrium puts the COM at z_s).
    pub stance_thigh: f32,
    /// Stance calf angle, rad, within the calf's limits. Default −1.60.
    pub stance_calf: f32,
    /// Stance hip abduction angle, rad, within the hip's limits (held by PD). Default 0.
    pub stance_hip: f32,
    /// Reset randomization: joint angles uniformly within ± this, rad, 0..=0.3. Default 0.03.
    pub reset_joint_noise: f32,
    /// Reset randomization: trunk height uniformly within ± this above the standing height, m,
    /// 0..=0.05 (only upward offsets are used so that feet never start inside the ground).
    /// Default 0.005.
    pub reset_height_noise: f32,
    /// A foot is in contact when its normal force exceeds this, N, 0..=50. Default 0.5
    /// (**[reading]**: "zero" in the paper, §5).
    pub contact_threshold: f32,
    /// **[reading]** How actions map onto eq. (1) (docs/METHOD.md §4, §6A.4). Default `stance`;
    /// the paper: `paper`.
    pub action_mapping: ActionMapping,
    /// Δq of the `stance` mapping, rad, 0..=3. Default 1.0.
    pub delta_q: f32,
    /// s_v of the `stance` mapping (q̇_d = a·q̇_max·s_v), 0..=1. Default 0.25.
    pub s_v: f32,
    /// s_τ of the `stance` mapping (τ_ff = a·τ_max·s_τ), 0..=1. Default 1.0.
    pub s_tau: f32,
    /// **[reading]** When the take-off ends (docs/METHOD.md §6A.2). Default `rising`; the paper:
    /// `paper`.
    pub lift_off: LiftOffRule,
    /// **[reading]** What p_i measures (docs/METHOD.md §6A.5). Default `landed`; the paper:
    /// `paper`.
    pub jump_measure: JumpMeasure,
    /// **[reading]** The touch-down pitch, degrees, [low, high], that counts a flight as landed
    /// under `jump_measure = "landed"` (docs/METHOD.md §6A.5). Default [−10, 30]: a jump that
    /// touches down nose-up still earns its r_pos; r_φfl still charges a landing outside eq.
    /// (17)'s interval [−10, 20]. The paper is silent (its p_i needs no landing).
    pub landed_pitch_deg: [f32; 2],
    /// **[reading]** A take-off without lift-off by its deadline (docs/METHOD.md §6A.5).
    /// Default `terminal`; the paper: `truncate`.
    pub take_off_deadline: PhaseDeadline,
    /// **[reading]** A flight-landing phase without touch-down by N: a terminal failure charged
    /// r_comx of a tumble (`terminal`, default) or a bootstrapped truncation (`truncate`, the
    /// paper) (docs/METHOD.md §6A.5).
    pub landing_deadline: PhaseDeadline,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            z_s: 0.35,
            x_d: 0.4,
            z_d: 0.4,
            target_conditioned: false,
            x_d_range: [0.10, 0.50],
            z_d_range: [0.15, 0.40],
            max_steps: 150,
            take_off_max_steps: 50,
            settle_s: 1.0,
            settle_action: SettleAction::Stance,
            train_settle_s: 1.0,
            train_fall_charges: FallCharge::FlightLanding,
            stance_thigh: 0.80,
            stance_calf: -1.60,
            stance_hip: 0.0,
            reset_joint_noise: 0.03,
            reset_height_noise: 0.005,
            contact_threshold: 0.5,
            action_mapping: ActionMapping::Stance,
            landed_pitch_deg: [-10.0, 30.0],
            delta_q: 1.0,
            s_v: 0.25,
            s_tau: 1.0,
            lift_off: LiftOffRule::Rising,
            jump_measure: JumpMeasure::Landed,
            take_off_deadline: PhaseDeadline::Terminal,
            landing_deadline: PhaseDeadline::Terminal,
        }
    }
}

impl TaskConfig {
    /// The literal reading (docs/METHOD.md §6A).
    pub fn paper() -> Self {
        let d = Self::default();
        Self {
            action_mapping: ActionMapping::Paper,
            lift_off: LiftOffRule::Paper,
            jump_measure: JumpMeasure::Paper,
            take_off_deadline: PhaseDeadline::Truncate,
            landing_deadline: PhaseDeadline::Truncate,
            train_settle_s: 0.0,
            train_fall_charges: FallCharge::TakeOff,
            settle_action: SettleAction::Policy,
            take_off_max_steps: d.max_steps,
            ..d
        }
    }

    /// The config's fixed target p_d = (x_d, z_d).
    pub fn target(&self) -> [f32; 2] {
        [self.x_d, self.z_d]
    }

    /// How many of the observation's values the networks read: the robot's 17, or all 19
    /// with the target under `target_conditioned` (docs/METHOD.md §10).
    pub fn policy_inputs(&self) -> usize {
        if self.target_conditioned {
            crate::spaces::Observation::DIM
        } else {
            crate::spaces::Observation::ROBOT_DIM
        }
    }

    /// Fixes the target of every episode (`actor eval --target`, a grid cell): a range of one
    /// point, and the fixed target.
    pub fn fix_target(&mut self, p_d: [f32; 2]) {
        self.set_target_ranges([[p_d[0]; 2], [p_d[1]; 2]]);
    }

    /// The ranges targets are drawn from (`actor --target`); when both are one point, that
    /// point is also the fixed target `x_d`, `z_d`.
    pub fn set_target_ranges(&mut self, [x, z]: [[f32; 2]; 2]) {
        (self.x_d_range, self.z_d_range) = (x, z);
        if x[0] == x[1] && z[0] == z[1] {
            (self.x_d, self.z_d) = (x[0], z[0]);
        }
    }
}

/// Parses a target or a range of targets, `X,Z` with each of X and Z a value or `LOW:HIGH`, m
/// (`actor --target 0.4,0.4`, `--target 0.1:0.5,0.15:0.4`): the x and z ranges.
pub fn parse_targets(s: &str) -> Result<[[f32; 2]; 2], String> {
    let part = |p: &str, name: &str| -> Result<[f32; 2], String> {
        let num = |v: &str| {
            v.trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{name} {v:?} is not a number"))
        };
        let r = match p.split_once(':') {
            Some((lo, hi)) => [num(lo)?, num(hi)?],
            None => [num(p)?; 2],
        };
        if r[0] > r[1] {
            return Err(format!("{name} range {}:{} has low above high", r[0], r[1]));
        }
        Ok(r)
    };
    match s.split(',').collect::<Vec<_>>()[..] {
        [x, z] => Ok([part(x, "x_d")?, part(z, "z_d")?]),
        _ => Err(format!("target {s:?}: expected X,Z (each a value or LOW:HIGH, metres)")),
    }
}

/// The environment's checks.
pub(super) fn validate(c: &Config) -> Result<(), Invalid> {
    let (s, a, t) = (&c.sim, &c.actuator, &c.task);
    let checks: [(&str, f32, f64, f64); 27] = [
        ("sim.dt", s.dt, 1e-4, 0.01),
        ("sim.control_dt", s.control_dt, s.dt as f64, 0.1),
        ("sim.gravity", s.gravity, 0.1, 20.0),
        ("sim.friction", s.friction, 0.0, 3.0),
        ("sim.solver_iterations", s.solver_iterations as f32, 1.0, 50.0),
        ("sim.pgs_iterations", s.pgs_iterations as f32, 1.0, 50.0),
        ("actuator.kp", a.kp, 0.0, 1000.0),
        ("actuator.kd", a.kd, 0.0, 50.0),
        ("actuator.kp_hip", a.kp_hip, 0.0, 1000.0),
        ("actuator.kd_hip", a.kd_hip, 0.0, 50.0),
        ("actuator.tau_sat_ratio", a.tau_sat_ratio, 0.0, 10.0),
        ("task.z_s", t.z_s, 0.2, 0.5),
        ("task.x_d", t.x_d, 0.0, 2.0),
        ("task.z_d", t.z_d, 0.01, 2.0),
        ("task.max_steps", t.max_steps as f32, 1.0, 10000.0),
        ("task.take_off_max_steps", t.take_off_max_steps as f32, 1.0, 10000.0),
        ("task.settle_s", t.settle_s, 0.0, 10.0),
        ("task.train_settle_s", t.train_settle_s, 0.0, 10.0),
        ("task.stance_thigh", t.stance_thigh, -2.0943951, 4.1887902),
        ("task.stance_calf", t.stance_calf, -2.7750735, -0.6457718),
        ("task.stance_hip", t.stance_hip, -1.2217305, 1.2217305),
        ("task.reset_joint_noise", t.reset_joint_noise, 0.0, 0.3),
        ("task.reset_height_noise", t.reset_height_noise, 0.0, 0.05),
        ("task.contact_threshold", t.contact_threshold, 0.0, 50.0),
        ("task.delta_q", t.delta_q, 0.0, 3.0),
        ("task.s_v", t.s_v, 0.0, 1.0),
        ("task.s_tau", t.s_tau, 0.0, 1.0),
    ];
    for (key, value, lo, hi) in checks {
        in_range(key, value, lo, hi)?;
    }
    for (key, [lo, hi], min, max) in
        [("task.x_d_range", t.x_d_range, 0.0, 2.0), ("task.z_d_range", t.z_d_range, 0.01, 2.0)]
    {
        if !(lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max) {
            return Err(Invalid::new(
                key,
                format!("[{lo}, {hi}] is not an interval within [{min}, {max}] m (low ≤ high)"),
            ));
        }
    }
    let [lo, hi] = t.landed_pitch_deg;
    if !(lo.is_finite() && hi.is_finite() && -90.0 <= lo && lo < hi && hi <= 90.0) {
        return Err(Invalid::new(
            "task.landed_pitch_deg",
            format!("[{lo}, {hi}] is not an interval within [-90, 90] degrees (low < high)"),
        ));
    }
    if a.tau_sat_ratio != 0.0 && a.tau_sat_ratio < 1.0 {
        return Err(Invalid::new(
            "actuator.tau_sat_ratio",
            format!("{} is out of range (allowed: 0 = off, or 1..=10)", a.tau_sat_ratio),
        ));
    }
    if t.train_fall_charges == FallCharge::FlightLanding && t.train_settle_s <= 0.0 {
        return Err(Invalid::new(
            "task.train_fall_charges",
            "\"flight_landing\" charges a fall in training's settle window: it needs task.train_settle_s > 0",
        ));
    }
    let ratio = s.control_dt / s.dt;
    if (ratio - ratio.round()).abs() > 1e-3 {
        return Err(Invalid::new(
            "sim.control_dt",
            format!("{} is not a whole multiple of sim.dt = {}", s.control_dt, s.dt),
        ));
    }
    Ok(())
}
