//! The reward terms of the paper, one function per symbol (SPEC §6). Each returns the term
//! before its weight; the weights live in [`crate::config::RewardConfig`] (Table 2).

use crate::config::{AngleUnit, LambdaMode};

/// A point or vector in the sagittal plane: (x, z).
pub type Point = [f32; 2];

/// Eq. (11): r_pos = −(ς_x |x_i − x_d| + ς_z |z_i − z_d|).
pub fn r_pos(p_i: Point, p_d: Point, sigma_x: f32, sigma_z: f32) -> f32 {
    -(sigma_x * (p_i[0] - p_d[0]).abs() + sigma_z * (p_i[1] - p_d[1]).abs())
}

/// Eq. (12): r_vel = −(ϱ_x |v_x − v_xd| + ϱ_z |v_z − v_zd|), at lift-off.
pub fn r_vel(v: Point, v_d: Point, rho_x: f32, rho_z: f32) -> f32 {
    -(rho_x * (v[0] - v_d[0]).abs() + rho_z * (v[1] - v_d[1]).abs())
}

/// The lift-off velocity (v_xd, v_zd) of a ballistic flight that reaches height z_d above the
/// lift-off point and lands x_d ahead (**[reading]**, SPEC §6): v_zd = √(2 g z_d),
/// v_xd = x_d·g / (2 v_zd).
pub fn ballistic_velocity(x_d: f32, z_d: f32, g: f32) -> Point {
    let v_zd = (2.0 * g * z_d).sqrt();
    [x_d * g / (2.0 * v_zd), v_zd]
}

/// Tracking errors and torques of one control step, per joint group (absolute values).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrajErrors {
    /// |q_d − q|, rad.
    pub q: [f32; 4],
    /// |q̇_d − q̇|, rad/s.
    pub qd: [f32; 4],
    /// |τ|, N·m.
    pub tau: [f32; 4],
}

/// Normalizers of [`r_traj`] (SPEC §6A item 1): joint range, q̇_max, τ_max per group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajNorm {
    pub range: [f32; 4],
    pub qd_max: [f32; 4],
    pub tau_max: [f32; 4],
}

/// Eq. (13): r_traj = −(ε_q Σ|q_d − q| + ε_q̇ Σ|q̇_d − q̇| + ε_τ Σ|τ|) over the four groups;
/// with `norm`, each error is divided by its group's range, velocity limit or τ_max.
pub fn r_traj(e: &TrajErrors, eps_q: f32, eps_qd: f32, eps_tau: f32, norm: Option<&TrajNorm>) -> f32 {
    let mut sum = 0.0;
    for g in 0..4 {
        let (nq, nqd, ntau) = match norm {
            Some(n) => (n.range[g], n.qd_max[g], n.tau_max[g]),
            None => (1.0, 1.0, 1.0),
        };
        sum += eps_q * e.q[g] / nq + eps_qd * e.qd[g] / nqd + eps_tau * e.tau[g] / ntau;
    }
    -sum
}

/// 0 inside [lo, hi], else minus the distance to the interval.
pub fn interval_penalty(v: f32, lo: f32, hi: f32) -> f32 {
    if v < lo {
        v - lo
    } else if v > hi {
        hi - v
    } else {
        0.0
    }
}

fn in_unit(rad: f32, unit: AngleUnit) -> f32 {
    match unit {
        AngleUnit::Rad => rad,
        AngleUnit::Deg => rad.to_degrees(),
    }
}

/// The pitch interval of eq. (14) at lift-off, degrees.
pub const PHI_TF_DEG: [f32; 2] = [20.0, 50.0];
/// The pitch interval of eq. (17) at touch-down, degrees.
pub const PHI_FL_DEG: [f32; 2] = [-10.0, 20.0];

/// Eq. (14): 0 if the lift-off pitch is inside [20°, 50°], else minus the distance, in `unit`.
pub fn r_phi_tf(pitch_rad: f32, unit: AngleUnit) -> f32 {
    let [lo, hi] = PHI_TF_DEG.map(|d| in_unit(d.to_radians(), unit));
    interval_penalty(in_unit(pitch_rad, unit), lo, hi)
}

/// Eq. (17): 0 if the touch-down pitch is inside [−10°, 20°], else minus the distance.
pub fn r_phi_fl(pitch_rad: f32, unit: AngleUnit) -> f32 {
    let [lo, hi] = PHI_FL_DEG.map(|d| in_unit(d.to_radians(), unit));
    interval_penalty(in_unit(pitch_rad, unit), lo, hi)
}

/// Margin of eq. (15): the COM should lie 0.1 m inside the span of the legs' joints.
pub const COMX_MARGIN: f32 = 0.1;

/// Eq. (15): 0 if x̄_r + 0.1 ≤ x ≤ x̄_f − 0.1, else minus the distance; `−empty_penalty` when the
/// interval is empty (tumble, crossed legs).
pub fn r_comx(x: f32, xbar_r: f32, xbar_f: f32, empty_penalty: f32) -> f32 {
    let (lo, hi) = (xbar_r + COMX_MARGIN, xbar_f - COMX_MARGIN);
    if lo > hi {
        return -empty_penalty;
    }
    interval_penalty(x, lo, hi)
}

/// Eq. (16): r_comz = −|z − z_s| at touch-down.
pub fn r_comz(z: f32, z_s: f32) -> f32 {
    -(z - z_s).abs()
}

/// Eq. (22): r_c = clip(L_o + L_a, 0, r_cmax).
pub fn r_c(l_o: f32, l_a: f32, r_cmax: f32) -> f32 {
    (l_o + l_a).clamp(0.0, r_cmax)
}

/// Eq. (23): λ = angle(p_d − p_i, p_d − p_{i−1}) / π ∈ [0, 1]. 1 when there is no previous
/// episode or either vector is zero (**[reading]**, SPEC §6).
pub fn lambda_guide(p_d: Point, p_i: Point, p_prev: Option<Point>) -> f32 {
    let Some(p_prev) = p_prev else { return 1.0 };
    let u = [p_d[0] - p_i[0], p_d[1] - p_i[1]];
    let v = [p_d[0] - p_prev[0], p_d[1] - p_prev[1]];
    let (nu, nv) = ((u[0] * u[0] + u[1] * u[1]).sqrt(), (v[0] * v[0] + v[1] * v[1]).sqrt());
    if nu == 0.0 || nv == 0.0 {
        return 1.0;
    }
    let cos = ((u[0] * v[0] + u[1] * v[1]) / (nu * nv)).clamp(-1.0, 1.0);
    cos.acos() / std::f32::consts::PI
}

/// The factor actually applied: λ itself (`paper`), floored at λ_min (`floored`), or 1 (`off`).
pub fn lambda_effective(lambda: f32, mode: LambdaMode, lambda_min: f32) -> f32 {
    match mode {
        LambdaMode::Paper => lambda,
        LambdaMode::Floored => lambda_min + (1.0 - lambda_min) * lambda,
        LambdaMode::Off => 1.0,
    }
}

/// Eq. (24): μ when ‖p_d − p_i‖ ≤ δ, else 1 (always 1 with the target-guided factor off).
pub fn mu_factor(p_d: Point, p_i: Point, mu: f32, delta: f32, mode: LambdaMode) -> f32 {
    let dist = ((p_d[0] - p_i[0]).powi(2) + (p_d[1] - p_i[1]).powi(2)).sqrt();
    if mode != LambdaMode::Off && dist <= delta {
        mu
    } else {
        1.0
    }
}
