//! The reward terms of the paper, one function per symbol (docs/METHOD.md §6). Each returns the term
//! before its weight; the weights live in [`crate::config::RewardConfig`] (Table 2).

use crate::config::{AngleUnit, LambdaMode, RewardConfig};

/// A point or vector in the sagittal plane: (x, z).
pub type Point = [f32; 2];

/// Eq. (11): r_pos = −(ς_x |x_i − x_d| + ς_z |z_i − z_d|), an excess past the target weighted
/// by `reward.overshoot_weight` ([`RewardConfig::target_distance`]).
pub fn r_pos(p_i: Point, p_d: Point, w: &RewardConfig) -> f32 {
    -w.target_distance(p_i, p_d)
}

/// Eq. (12): r_vel = −(ϱ_x |v_x − v_xd| + ϱ_z |v_z − v_zd|), at lift-off.
pub fn r_vel(v: Point, v_d: Point, rho_x: f32, rho_z: f32) -> f32 {
    -(rho_x * (v[0] - v_d[0]).abs() + rho_z * (v[1] - v_d[1]).abs())
}

/// The lift-off velocity (v_xd, v_zd) of a ballistic flight that reaches height z_d above the
/// lift-off point and lands x_d ahead (**[reading]**, docs/METHOD.md §6): v_zd = √(2 g z_d),
/// v_xd = x_d·g / (2 v_zd).
pub fn ballistic_velocity(x_d: f32, z_d: f32, g: f32) -> Point {
    let v_zd = (2.0 * g * z_d).sqrt();
    [x_d * g / (2.0 * v_zd), v_zd]
}

/// Tracking errors and torques of one control step, per joint group (absolute values).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct TrajErrors {
    /// |q_d − q|, rad.
    pub(crate) q: [f32; 4],
    /// |q̇_d − q̇|, rad/s.
    pub(crate) qd: [f32; 4],
    /// |τ|, N·m.
    pub(crate) tau: [f32; 4],
}

/// Normalizers of [`r_traj`] (docs/METHOD.md §6A.1): joint range, q̇_max, τ_max per group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TrajNorm {
    pub(crate) range: [f32; 4],
    pub(crate) qd_max: [f32; 4],
    pub(crate) tau_max: [f32; 4],
}

/// Eq. (13): r_traj = −(ε_q Σ|q_d − q| + ε_q̇ Σ|q̇_d − q̇| + ε_τ Σ|τ|) over the four groups;
/// with `norm`, each error is divided by its group's range, velocity limit or τ_max.
pub(crate) fn r_traj(e: &TrajErrors, eps_q: f32, eps_qd: f32, eps_tau: f32, norm: Option<&TrajNorm>) -> f32 {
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
pub(crate) fn interval_penalty(v: f32, lo: f32, hi: f32) -> f32 {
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
pub(crate) const PHI_TF_DEG: [f32; 2] = [20.0, 50.0];
/// The pitch interval of eq. (17) at touch-down, degrees.
pub(crate) const PHI_FL_DEG: [f32; 2] = [-10.0, 20.0];

/// Eq. (14): 0 if the lift-off pitch is inside [20°, 50°], else minus the distance, in `unit`.
pub(crate) fn r_phi_tf(pitch_rad: f32, unit: AngleUnit) -> f32 {
    let [lo, hi] = PHI_TF_DEG.map(|d| in_unit(d.to_radians(), unit));
    interval_penalty(in_unit(pitch_rad, unit), lo, hi)
}

/// Eq. (17): 0 if the touch-down pitch is inside [−10°, 20°], else minus the distance.
pub(crate) fn r_phi_fl(pitch_rad: f32, unit: AngleUnit) -> f32 {
    let [lo, hi] = PHI_FL_DEG.map(|d| in_unit(d.to_radians(), unit));
    interval_penalty(in_unit(pitch_rad, unit), lo, hi)
}

/// Margin of eq. (15): the COM should lie 0.1 m inside the span of the legs' joints.
pub(crate) const COMX_MARGIN: f32 = 0.1;

/// Eq. (15): 0 if x̄_r + 0.1 ≤ x ≤ x̄_f − 0.1, else minus the distance; `−empty_penalty` when the
/// interval is empty (tumble, crossed legs).
pub(crate) fn r_comx(x: f32, xbar_r: f32, xbar_f: f32, empty_penalty: f32) -> f32 {
    let (lo, hi) = (xbar_r + COMX_MARGIN, xbar_f - COMX_MARGIN);
    if lo > hi {
        return -empty_penalty;
    }
    interval_penalty(x, lo, hi)
}

/// Eq. (16): r_comz = −|z − z_s| at touch-down.
pub(crate) fn r_comz(z: f32, z_s: f32) -> f32 {
    -(z - z_s).abs()
}

/// Eq. (23): λ = angle(p_d − p_i, p_d − p_{i−1}) / π ∈ [0, 1]. 1 when there is no previous
/// episode or either vector is zero (**[reading]**, docs/METHOD.md §6).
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

/// p_{i−1} for eq. (23) when targets change between episodes (docs/METHOD.md §10): the previous
/// jump p_{i−1}, moved with its own target onto this episode's `p_d`, so that λ compares the two
/// episodes' errors p_d − p. With the same target it is p_{i−1} itself.
pub(crate) fn previous_on_target(prev: Option<(Point, Point)>, p_d: Point) -> Option<Point> {
    prev.map(|(p, d)| if d == p_d { p } else { [p[0] + p_d[0] - d[0], p[1] + p_d[1] - d[1]] })
}

/// The factor actually applied: λ itself (`paper`), floored at λ_min (`floored`), or 1 (`off`).
pub fn lambda_effective(lambda: f32, mode: LambdaMode, lambda_min: f32) -> f32 {
    match mode {
        LambdaMode::Paper => lambda,
        LambdaMode::Floored | LambdaMode::Signed => lambda_min + (1.0 - lambda_min) * lambda,
        LambdaMode::Off => 1.0,
    }
}

/// The factors on take-off rewards below zero and at or above zero, λ·μ of eq. (8) as `mode`
/// reads it; `g` = λ_eff·μ-factor. Only `signed` tells the two apart (and needs p_{i−1}).
pub fn take_off_factors(
    mode: LambdaMode,
    g: f32,
    p_d: Point,
    p_i: Point,
    p_prev: Option<Point>,
) -> (f32, f32) {
    match mode {
        LambdaMode::Paper | LambdaMode::Floored | LambdaMode::Off => (g, g),
        LambdaMode::Signed => {
            let dist = |p: Point| ((p_d[0] - p[0]).powi(2) + (p_d[1] - p[1]).powi(2)).sqrt();
            match p_prev {
                Some(prev) if dist(p_i) < dist(prev) => (g, 2.0 - g),
                _ => (1.0, 1.0),
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f32 = 1e-5;
    const P_D: Point = [0.4, 0.4];

    #[test]
    fn lambda_compares_errors_when_the_target_moves() {
        let (a, b) = ([0.4, 0.4], [0.2, 0.3]);
        // The same target: p_{i−1} as it is.
        assert_eq!(previous_on_target(Some(([0.1, 0.2], a)), a), Some([0.1, 0.2]));
        assert_eq!(previous_on_target(None, a), None);
        // A jump 0.1 m short of both coordinates of b, then one 0.1 m short of a: the same
        // error, so λ = 0 (no progress), though p_i and p_{i−1} are far apart.
        let prev = previous_on_target(Some(([0.1, 0.2], b)), a);
        assert!(lambda_guide(a, [0.3, 0.3], prev).abs() < 1e-6);
        // Without the shift eq. (23) would see an angle between (0.1, 0.1) and (0.3, 0.2).
        assert!(lambda_guide(a, [0.3, 0.3], Some([0.1, 0.2])) > 0.05);
        // Passing a target that was fallen short of before reverses the error: λ = 1.
        assert!((lambda_guide(a, [0.5, 0.5], prev) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn r_pos_is_the_weighted_l1_distance_to_the_target() {
        // Table 2's weights, ς_x = 1.5 and ς_z = 1 (the default's ς_z is 1.5).
        let w = RewardConfig { sigma_z: 1.0, ..RewardConfig::default() };
        // p_i = (0.1, 0.3): 1.5·0.3 + 1·0.1 = 0.55.
        assert!((r_pos([0.1, 0.3], P_D, &w) + 0.55).abs() < EPS);
        assert_eq!(r_pos(P_D, P_D, &w), 0.0);
        // No jump at all: −(1.5·0.4 + 0.4) = −1.0, i.e. −50 with ω_pos = 50.
        assert!((50.0 * r_pos([0.0, 0.0], P_D, &w) + 50.0).abs() < 1e-4);
        // As written, 0.1 m past the target costs what 0.1 m short of it does.
        assert!((r_pos([0.5, 0.5], P_D, &w) - r_pos([0.3, 0.3], P_D, &w)).abs() < EPS);
    }

    #[test]
    fn overshoot_weight_charges_an_excess_past_the_target_less_than_a_shortfall() {
        let w = RewardConfig { overshoot_weight: 0.5, sigma_z: 1.0, ..RewardConfig::default() };
        // 0.1 m past in both: 0.5·(1.5·0.1 + 1·0.1) = 0.125; 0.1 m short: 0.25, unchanged.
        assert!((r_pos([0.5, 0.5], P_D, &w) + 0.125).abs() < EPS);
        assert!((r_pos([0.3, 0.3], P_D, &w) + 0.25).abs() < EPS);
        // Mixed: 0.1 m long but 0.1 m low.
        assert!((r_pos([0.5, 0.3], P_D, &w) + (0.075 + 0.1)).abs() < EPS);
        // No jump is all shortfall: the r_pos baseline of §6A.5 does not move.
        assert!((r_pos([0.0, 0.0], P_D, &w) + 1.0).abs() < EPS);
        // On the expected r_pos of a spread of outcomes, the optimum is the 1/(1 + w) quantile:
        // of jumps 0.38, 0.40, 0.42, 0.44 m high, aiming them 0.02 m higher pays more.
        let mean = |dz: f32| {
            [0.38f32, 0.40, 0.42, 0.44].iter().map(|z| r_pos([0.4, z - 0.02 + dz], P_D, &w)).sum::<f32>()
                / 4.0
        };
        assert!(mean(0.02) > mean(0.0), "{} vs {}", mean(0.02), mean(0.0));
    }

    #[test]
    fn ballistic_targets_reach_the_target() {
        let [vx, vz] = ballistic_velocity(0.4, 0.4, 9.81);
        assert!((vz - 2.8014).abs() < 1e-3, "v_zd {vz}");
        assert!((vx - 0.7004).abs() < 1e-3, "v_xd {vx}");
        // Apex height v_z²/2g = z_d; flight time 2 v_z / g covers x_d.
        assert!((vz * vz / (2.0 * 9.81) - 0.4).abs() < 1e-4);
        assert!((vx * 2.0 * vz / 9.81 - 0.4).abs() < 1e-4);
        assert!((r_vel([0.5, 2.0], [vx, vz], 1.0, 1.0) + (0.2004 + 0.8014)).abs() < 1e-3);
    }

    #[test]
    fn r_traj_sums_weighted_errors_with_and_without_normalization() {
        let e = TrajErrors { q: [0.1, 0.2, 0.0, 0.0], qd: [1.0, 0.0, 0.0, 2.0], tau: [10.0, 0.0, 5.0, 0.0] };
        // Raw: 2·0.3 + 1·3 + 0.5·15 = 11.1.
        assert!((r_traj(&e, 2.0, 1.0, 0.5, None) + 11.1).abs() < 1e-4);
        let n = TrajNorm { range: [2.0; 4], qd_max: [10.0; 4], tau_max: [50.0; 4] };
        // Normalized: 2·0.15 + 0.3 + 0.5·0.3 = 0.75.
        assert!((r_traj(&e, 2.0, 1.0, 0.5, Some(&n)) + 0.75).abs() < 1e-5);
        assert_eq!(r_traj(&TrajErrors::default(), 2.0, 1.0, 0.5, None), 0.0);
    }

    #[test]
    fn pitch_terms_penalize_the_distance_outside_their_intervals() {
        let d = |x: f32| x.to_radians();
        assert_eq!(r_phi_tf(d(30.0), AngleUnit::Deg), 0.0);
        assert!(
            (r_phi_tf(d(-14.0), AngleUnit::Deg) + 34.0).abs() < 1e-3,
            "docs/METHOD.md §6A: −14° costs −34"
        );
        assert!((r_phi_tf(d(60.0), AngleUnit::Deg) + 10.0).abs() < 1e-3);
        assert!((r_phi_tf(d(60.0), AngleUnit::Rad) + d(10.0)).abs() < 1e-5);
        assert_eq!(r_phi_fl(d(0.0), AngleUnit::Deg), 0.0);
        assert!((r_phi_fl(d(-25.0), AngleUnit::Deg) + 15.0).abs() < 1e-3);
        assert!((r_phi_fl(d(25.0), AngleUnit::Deg) + 5.0).abs() < 1e-3);
    }

    #[test]
    fn landing_terms() {
        // Legs' joints span x̄_r = −0.25 .. x̄_f = 0.25: the COM may lie in −0.15..0.15.
        assert_eq!(r_comx(0.0, -0.25, 0.25, 1.0), 0.0);
        assert!((r_comx(0.2, -0.25, 0.25, 1.0) + 0.05).abs() < EPS);
        assert!((r_comx(-0.3, -0.25, 0.25, 1.0) + 0.15).abs() < EPS);
        // Crossed legs: the interval is empty.
        assert_eq!(r_comx(0.0, 0.05, 0.1, 1.0), -1.0);
        assert!((r_comz(0.30, 0.35) + 0.05).abs() < EPS);
        assert!((r_comz(0.40, 0.35) + 0.05).abs() < EPS);
    }

    #[test]
    fn lambda_edge_cases() {
        // First episode: no history.
        assert_eq!(lambda_guide(P_D, [0.1, 0.1], None), 1.0);
        // Zero vectors: this or the previous jump hit the target exactly.
        assert_eq!(lambda_guide(P_D, P_D, Some([0.1, 0.1])), 1.0);
        assert_eq!(lambda_guide(P_D, [0.1, 0.1], Some(P_D)), 1.0);
        // Aligned: p_i on the line from p_{i−1} to p_d (progress straight at it, or repeating).
        assert!(lambda_guide(P_D, [0.2, 0.2], Some([0.1, 0.1])).abs() < 1e-3);
        assert!(lambda_guide(P_D, [0.1, 0.1], Some([0.1, 0.1])).abs() < 1e-3);
        // Opposed: p_i overshoots to the far side of the target.
        assert!((lambda_guide(P_D, [0.6, 0.6], Some([0.2, 0.2])) - 1.0).abs() < 1e-3);
        // Perpendicular: one half.
        assert!((lambda_guide(P_D, [0.4, 0.2], Some([0.2, 0.4])) - 0.5).abs() < 1e-4);
    }

    #[test]
    fn lambda_modes_and_mu() {
        assert_eq!(lambda_effective(0.0, LambdaMode::Paper, 0.5), 0.0);
        assert_eq!(lambda_effective(0.0, LambdaMode::Floored, 0.5), 0.5);
        assert_eq!(lambda_effective(1.0, LambdaMode::Floored, 0.5), 1.0);
        assert_eq!(lambda_effective(0.2, LambdaMode::Off, 0.5), 1.0);
        assert_eq!(mu_factor(P_D, [0.3, 0.3], 0.2, 0.15, LambdaMode::Paper), 0.2);
        assert_eq!(mu_factor(P_D, [0.2, 0.2], 0.2, 0.15, LambdaMode::Paper), 1.0);
        assert_eq!(mu_factor(P_D, [0.3, 0.3], 0.2, 0.15, LambdaMode::Off), 1.0);
        assert_eq!(mu_factor(P_D, [0.3, 0.3], 0.2, 0.15, LambdaMode::Signed), 0.2);
    }

    #[test]
    fn signed_factor_pays_progress_only() {
        let s = LambdaMode::Signed;
        // Closer than the previous jump: penalties shrink by g, rewards grow by 2 − g.
        assert_eq!(take_off_factors(s, 0.6, P_D, [0.2, 0.2], Some([0.1, 0.1])), (0.6, 1.4));
        // The same outcome again, a worse one, or no previous episode: no bonus either way.
        assert_eq!(take_off_factors(s, 0.5, P_D, [0.1, 0.1], Some([0.1, 0.1])), (1.0, 1.0));
        assert_eq!(take_off_factors(s, 0.5, P_D, [0.1, 0.1], Some([0.2, 0.2])), (1.0, 1.0));
        assert_eq!(take_off_factors(s, 0.5, P_D, [0.1, 0.1], None), (1.0, 1.0));
        // The other modes apply g to both signs.
        assert_eq!(take_off_factors(LambdaMode::Paper, 0.3, P_D, [0.2, 0.2], Some([0.1, 0.1])), (0.3, 0.3));
    }
}
