//! Physics checks: the simulated robot obeys statics, ballistics and its motor limits.

mod common;

use common::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Pose, Vector};
use tgpo_actor::sim::spaces::JointGroup;
use tgpo_actor::sim::world::{JointState, Sim};
use tgpo_actor::task::env::{stance_pose, JumpEnv};
use tgpo_proto::config::Config;

fn long_env(cfg: &mut Config) -> JumpEnv {
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    cfg.task.max_steps = 10_000;
    cfg.task.take_off_max_steps = 10_000;
    JumpEnv::new(cfg, model(cfg), false)
}

#[test]
fn standing_balances_the_weight_at_stance_height() {
    let mut cfg = nominal_cfg();
    let mut env = long_env(&mut cfg);
    // 2 s of holding the stance; forces averaged over the last 0.1 s (one instant jitters).
    let mut fz = Vec::new();
    for _ in 0..200 {
        let r = env.step(&HOLD);
        assert!(!r.done, "holding the stance must not end the episode");
        fz.push(r.obs.fore_fz + r.obs.rear_fz);
    }
    let o = env.observation();
    let m_g = env.sim().total_mass() * cfg.sim.gravity;
    let mean_fz: f32 = fz[190..].iter().sum::<f32>() / 10.0;
    println!(
        "after 2 s: z {:.4} m, pitch {:.3}°, ΣF_z {:.1} N, m·g {:.1} N",
        o.z,
        o.pitch.to_degrees(),
        mean_fz,
        m_g
    );
    assert!((o.z - cfg.task.z_s).abs() < 0.01, "trunk COM at {} m, z_s {}", o.z, cfg.task.z_s);
    assert!((mean_fz - m_g).abs() < 0.02 * m_g, "ΣF_z {mean_fz} N vs m·g {m_g} N");
    assert!(o.pitch.to_degrees().abs() < 1.0, "pitch {}°", o.pitch.to_degrees());
    assert!(o.v_x.abs() < 0.01 && o.v_z.abs() < 0.01, "still moving: {o:?}");
    assert!(env.contacts().iter().all(|c| *c), "all four feet carry load");
    assert_eq!(env.sim().non_foot_ground_contact(), None);
}

#[test]
fn friction_balances_a_horizontal_push() {
    let mut cfg = nominal_cfg();
    let mut env = long_env(&mut cfg);
    for _ in 0..50 {
        env.step(&HOLD);
    }
    let push = 40.0;
    env.sim_mut().set_trunk_force(Vector::new(push, 0.0, 0.0));
    // The trunk sways on its legs for ~2 s; average the friction over the next 2 s and compare
    // with the momentum balance over the same window too.
    for _ in 0..200 {
        env.step(&HOLD);
    }
    let v0 = env.sim().robot_momentum_x();
    let mut sum = 0.0;
    for _ in 0..200 {
        let r = env.step(&HOLD);
        sum += r.obs.fore_fx + r.obs.rear_fx;
    }
    let mean_fx = sum / 200.0;
    let from_momentum = (env.sim().robot_momentum_x() - v0) / 2.0 - push;
    println!("push {push} N forward: ground friction ΣF_x {mean_fx:.2} N; momentum balance says {from_momentum:.2} N");
    assert!((mean_fx + push).abs() < 0.02 * push, "friction {mean_fx} N must balance the push {push} N");
    assert!(
        (mean_fx - from_momentum).abs() < 0.02 * push,
        "friction {mean_fx} N vs momentum {from_momentum} N"
    );
    assert!(env.observation().v_x.abs() < 0.01, "the robot slides: v_x {}", env.observation().v_x);
}

#[test]
fn free_fall_follows_gravity_and_mass_matches_the_description() {
    let cfg = nominal_cfg();
    let model = model(&cfg);
    let mut pose = stance_pose(&cfg, &model);
    pose.trunk = Pose::from_translation(Vector::new(0.0, 0.0, 1.0));
    let mut sim = Sim::new(&model, &cfg.sim, &pose);
    let hold = |s: &JointState, target: f32| 100.0 * (target - s.q) - 4.0 * s.qd;
    let targets = pose.q;
    let z0 = sim.trunk_com().z;
    let g = cfg.sim.gravity;
    let steps = (0.3 / cfg.sim.dt).round() as usize;
    let mut worst = 0.0f32;
    for n in 1..=steps {
        let st = sim.joint_states();
        let tau = std::array::from_fn(|l| std::array::from_fn(|k| hold(&st[l][k], targets[l][k])));
        sim.set_joint_torques(&tau);
        sim.step();
        let t = n as f32 * cfg.sim.dt;
        let fallen = 0.5 * g * t * t;
        let err = (sim.trunk_com().z - (z0 - fallen)).abs();
        if t >= 0.2 {
            // Semi-implicit Euler lags the exact parabola by g·t·dt/2, i.e. dt/t of the drop.
            worst = worst.max(err / fallen);
        }
        assert!(sim.foot_forces().iter().all(|f| f.length() == 0.0), "no contact in the air");
    }
    let t = steps as f32 * cfg.sim.dt;
    println!(
        "fell {:.4} m in {t} s; worst relative error over 0.2..0.3 s {:.4}",
        z0 - sim.trunk_com().z,
        worst
    );
    assert!(worst < 0.005, "relative error {worst}");
    assert!((sim.trunk_velocity().z + g * t).abs() < 0.01 * g * t, "v_z {}", sim.trunk_velocity().z);
    assert!(
        (sim.total_mass() - model.total_mass).abs() < 1e-3,
        "{} vs {}",
        sim.total_mass(),
        model.total_mass
    );
    assert!((model.total_mass - 24.937).abs() < 1e-3, "PARAMETERS.md: 24.937 kg, got {}", model.total_mass);
}

#[test]
fn torques_and_joint_limits_hold_under_saturating_actions() {
    let mut cfg = nominal_cfg();
    cfg.task.max_steps = 300;
    let model = model(&cfg);
    let mut env = JumpEnv::new(&cfg, model.clone(), false);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst_tau = 0.0f32;
    let mut worst_envelope = 0.0f32;
    let mut worst_calf = 0.0f32;
    let mut a = [1.0f32; 12];
    let ratio = cfg.actuator.tau_sat_ratio;
    for i in 0..3000 {
        // Bang-bang: every output at ±1, switching every few steps.
        if i % 5 == 0 {
            a = std::array::from_fn(|_| if rng.random_bool(0.5) { 1.0 } else { -1.0 });
        }
        if env.step(&a).done {
            env.reset(i);
        }
        let (tau, states) = env.last_torques();
        let now = env.sim().joint_states();
        for (l, leg) in model.legs.iter().enumerate() {
            for k in 0..3 {
                let j = &leg.joints[k];
                let (t, qd) = (tau[l][k], states[l][k].qd);
                worst_tau = worst_tau.max(t.abs() / j.effort);
                if t * qd > 0.0 {
                    // Driving along the motion: within the DC envelope.
                    let envelope = (ratio * j.effort * (1.0 - qd.abs() / j.velocity)).max(0.0);
                    worst_envelope = worst_envelope.max(t.abs() - envelope);
                }
                if k == 2 {
                    let q = now[l][k].q;
                    worst_calf = worst_calf.max((j.lower - q).max(q - j.upper).max(0.0));
                }
            }
        }
    }
    println!("max |τ|/τ_max {worst_tau:.4}; envelope excess {worst_envelope:.2e} N·m; calf beyond limits by {:.2}°", worst_calf.to_degrees());
    assert!(worst_tau <= 1.0 + 1e-6, "a torque exceeded τ_max: ×{worst_tau}");
    assert!(worst_envelope <= 1e-4, "a torque left the DC envelope by {worst_envelope} N·m");
    assert!(worst_calf.to_degrees() < 3.0, "calf left its range by {}°", worst_calf.to_degrees());
}

/// Peak calf speed of a full-torque knee extension from the stance.
fn push_calf_speed(cfg: &Config) -> f32 {
    let mut env = JumpEnv::new(cfg, model(cfg), false);
    let push = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0];
    let mut peak = 0.0f32;
    while env.phase() == Some(tgpo_actor::task::env::Phase::TakeOff) {
        let r = env.step(&push);
        peak = peak
            .max(r.obs.qd[JointGroup::ForeCalf.index()].abs())
            .max(r.obs.qd[JointGroup::RearCalf.index()].abs());
    }
    peak
}

#[test]
fn the_motor_envelope_bounds_joint_speed_in_a_push() {
    let cfg = nominal_cfg();
    let limited = push_calf_speed(&cfg);
    let mut unlimited_cfg = cfg.clone();
    unlimited_cfg.actuator.tau_sat_ratio = 0.0;
    let unlimited = push_calf_speed(&unlimited_cfg);
    let rated = 15.89;
    println!("peak calf speed in a full push: {limited:.1} rad/s with the envelope, {unlimited:.1} without (rated {rated})");
    assert!(limited <= 1.05 * rated, "calf reached {limited} rad/s, rated {rated}");
    assert!(unlimited > limited, "the envelope must slow the knee ({unlimited} vs {limited})");
}

#[test]
fn same_seed_and_actions_give_bit_identical_observations() {
    let cfg = nominal_cfg();
    let run = || {
        let mut env = JumpEnv::new(&cfg, model(&cfg), false);
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut out = Vec::new();
        out.push(env.reset(3).to_array());
        for i in 0..400 {
            let a: [f32; 12] = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
            let r = env.step(&a);
            out.push(r.obs.to_array());
            if r.done {
                out.push(env.reset(100 + i).to_array());
            }
        }
        out
    };
    let (a, b) = (run(), run());
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let bits = |v: &[f32; tgpo_proto::OBS_DIM]| v.map(f32::to_bits);
        assert_eq!(bits(x), bits(y), "observation {i} differs");
    }
    // And a different seed gives a different start.
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    assert_ne!(env.reset(3).to_array(), env.reset(4).to_array());
}

/// The largest joint anchor separation over the scripted jump, m, in the world of `cfg`.
fn anchor_drift(cfg: &Config) -> f32 {
    let mut env = JumpEnv::new(cfg, model(cfg), false);
    let mut worst = env.sim().max_anchor_error();
    let mut step = 0;
    while env.phase().is_some() {
        env.step(&tgpo_actor::task::scripted::action(step, env.phase()));
        worst = worst.max(env.sim().max_anchor_error());
        step += 1;
    }
    worst
}

#[test]
fn impulse_joints_hold_together_through_a_jump_and_landing() {
    let worst = anchor_drift(&quiet_cfg());
    println!("largest joint anchor separation over a scripted jump: {:.2} mm", worst * 1e3);
    assert!(worst < 0.005, "anchors drifted {worst} m apart");
}

#[test]
fn more_gauss_seidel_passes_hold_the_joints_tighter() {
    // One substep: the joints' error is visible; a second PGS pass in it (sim.pgs_iterations)
    // halves it (docs/BENCHMARKS.md).
    let mut cfg = quiet_cfg();
    cfg.sim.solver_iterations = 1;
    let one = anchor_drift(&cfg);
    cfg.sim.pgs_iterations = 2;
    let two = anchor_drift(&cfg);
    println!("anchor drift at 1 substep: {:.2} mm with 1 pass, {:.2} mm with 2", one * 1e3, two * 1e3);
    assert!(two < 0.75 * one, "1 pass {one} m, 2 passes {two} m");
}

#[test]
fn the_drawn_solids_are_the_descriptions_colliders_where_the_bodies_are() {
    use tgpo_actor::sim::world::SolidShape;
    let mut cfg = nominal_cfg();
    let env = long_env(&mut cfg);
    let solids = env.sim().solids();
    // The trunk box, and per leg a hip cylinder, thigh and calf boxes and a foot sphere.
    assert_eq!(solids.len(), 17, "{solids:?}");
    let trunk: Vec<_> = solids.iter().filter(|s| s.trunk).collect();
    assert_eq!(trunk.len(), 1);
    match trunk[0].shape {
        SolidShape::Cuboid { half } => assert!((half[0] - 0.3235).abs() < 1e-4, "{half:?}"),
        other => panic!("trunk drawn as {other:?}"),
    }
    assert_eq!(solids.iter().filter(|s| matches!(s.shape, SolidShape::Cylinder { .. })).count(), 4);
    let feet: Vec<_> = solids.iter().filter(|s| s.foot).collect();
    assert_eq!(feet.len(), 4);
    for f in &feet {
        assert!(matches!(f.shape, SolidShape::Ball { radius } if (radius - 0.0265).abs() < 1e-4));
        let at = env
            .sim()
            .foot_positions()
            .iter()
            .map(|p| (*p - f.pose.translation).length())
            .fold(f32::MAX, f32::min);
        assert!(at < 1e-6, "a foot sphere {at} m from every foot");
    }
}
