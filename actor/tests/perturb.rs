//! The perturbations of `[perturb]` (docs/METHOD.md §9) do to the physics what they say, and the
//! nominal model is left as it was.

mod common;

use common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tgpo_actor::sim::variation::Variation;
use tgpo_actor::task::env::JumpEnv;
use tgpo_actor::task::scripted;
use tgpo_proto::config::{Config, PerturbConfig};

fn long_cfg() -> Config {
    let mut cfg = nominal_cfg();
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    cfg.task.max_steps = 10_000;
    cfg.task.take_off_max_steps = 10_000;
    cfg
}

/// An environment whose every episode has `name` at `value`, the rest nominal.
fn env_with(cfg: &Config, name: &str, value: f32) -> JumpEnv {
    let mut env = JumpEnv::new(cfg, model(cfg), false);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut v = Variation::one(cfg, name, value, &mut rng).expect("a known perturbation");
    v.pose_noise_rad = 0.0;
    v.height_noise_m = 0.0;
    env.set_variation(Some(v));
    env.reset(0);
    env
}

/// Holds the stance for `steps` control steps; the mean ΣF_z of the last 10 and the mean foot
/// height (sphere centres) at the end.
fn stand(env: &mut JumpEnv, steps: usize) -> (f32, f32) {
    let mut fz = Vec::new();
    for _ in 0..steps {
        let r = env.step(&HOLD);
        assert!(!r.done);
        fz.push(r.obs.fore_fz + r.obs.rear_fz);
    }
    let feet = env.sim().foot_positions();
    (fz[steps - 10..].iter().sum::<f32>() / 10.0, feet.iter().map(|f| f.z).sum::<f32>() / 4.0)
}

#[test]
fn the_nominal_variation_is_the_config_itself() {
    let cfg = nominal_cfg();
    let v = Variation::nominal(&cfg);
    assert_eq!(v.friction, cfg.sim.friction);
    assert_eq!(
        (v.pose_noise_rad, v.height_noise_m),
        (cfg.task.reset_joint_noise, cfg.task.reset_height_noise)
    );
    assert_eq!((v.payload_kg, v.push_ns, v.latency_steps, v.motor_strength), (0.0, 0.0, 0, 1.0));
    // Training draws nothing unless asked; an evaluation never does.
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    env.reset(7);
    assert_eq!(*env.variation(), v);
}

#[test]
fn a_payload_adds_its_weight_and_an_offset_pitches_the_stance() {
    let cfg = long_cfg();
    let mut plain = env_with(&cfg, "payload_kg", 0.0);
    let (fz0, _) = stand(&mut plain, 200);
    let mut loaded = env_with(&cfg, "payload_kg", 3.0);
    let (fz, _) = stand(&mut loaded, 200);
    let m = loaded.sim().total_mass();
    println!("ΣF_z {fz0:.1} N without, {fz:.1} N with 3 kg");
    assert!(((fz - fz0) - 3.0 * cfg.sim.gravity).abs() < 0.05 * 3.0 * cfg.sim.gravity, "{fz0} → {fz}");
    assert!((fz - m * cfg.sim.gravity).abs() < 0.02 * m * cfg.sim.gravity, "ΣF_z {fz} vs (m + 3 kg)·g");
    // The same 3 kg 0.1 m ahead of the COM: statics move 2·m·g·x / L from the rear feet to the
    // front (L: the fore-rear distance of the feet).
    let mut ahead = env_with(&cfg, "payload_x_m", 0.1);
    stand(&mut ahead, 200);
    let (o, p) = (ahead.observation(), loaded.observation());
    let feet = ahead.sim().foot_positions();
    let l = 0.5 * ((feet[0].x + feet[1].x) - (feet[2].x + feet[3].x));
    let expected = 2.0 * 3.0 * cfg.sim.gravity * 0.1 / l;
    let moved = (o.fore_fz - o.rear_fz) - (p.fore_fz - p.rear_fz);
    println!(
        "fore/rear F_z with 3 kg: {:.1}/{:.1} N at the COM, {:.1}/{:.1} N 0.1 m ahead; moved {moved:.1} N, statics {expected:.1} N",
        p.fore_fz, p.rear_fz, o.fore_fz, o.rear_fz
    );
    assert!((moved - expected).abs() < 0.25 * expected, "{moved} N vs {expected} N");
}

#[test]
fn softer_contacts_let_the_feet_sink() {
    let cfg = long_cfg();
    let (_, stiff) = stand(&mut env_with(&cfg, "contact_hz", 60.0), 100);
    let (_, soft) = stand(&mut env_with(&cfg, "contact_hz", 8.0), 100);
    let (_, mid) = stand(&mut env_with(&cfg, "contact_hz", 20.0), 100);
    let r = cfg.perturb.contact_hz;
    println!(
        "foot centre height at rest: {stiff:.4} m at 60 Hz, {mid:.4} m at 20 Hz, {soft:.4} m at 8 Hz ({r:?})"
    );
    assert!(stiff > mid && mid > soft, "softer sinks deeper");
    assert!(stiff - soft > 0.02, "the soft end of the range sinks the feet centimetres: {stiff} vs {soft}");
}

#[test]
fn standing_on_soft_ground_the_calf_ends_inside_the_sunk_feet_touch_nothing() {
    let cfg = long_cfg();
    let mut env = env_with(&cfg, "contact_hz", 8.0);
    stand(&mut env, 100);
    let radius = model(&cfg).legs[0].foot_radius;
    let sink = env.sim().foot_sink();
    // The calf's box runs to the sphere's centre, so its end is under the surface.
    assert!(sink > radius, "sink {sink:.4} m, radius {radius:.4} m");
    assert_eq!(env.sim().non_foot_ground_contact(), None, "standing still is not a calf touching");
}

#[test]
fn latency_delays_the_command_by_whole_control_steps() {
    let cfg = long_cfg();
    let calf = |env: &JumpEnv| env.sim().joint_states()[0][2].q;
    let mut now = env_with(&cfg, "latency_steps", 0.0);
    let mut late = env_with(&cfg, "latency_steps", 2.0);
    let (q0, q0_late) = (calf(&now), calf(&late));
    let mut moved = Vec::new();
    for _ in 0..3 {
        now.step(&scripted::CROUCH);
        late.step(&scripted::CROUCH);
        moved.push(((calf(&now) - q0).abs(), (calf(&late) - q0_late).abs()));
    }
    println!("|Δq_calf| per step, no latency vs 2 steps: {moved:?}");
    assert!(moved[0].0 > 0.02, "without latency the crouch starts at once");
    assert!(moved[1].1 < 0.005, "two steps late it has not started after two steps");
    assert!(moved[2].1 > 0.02, "and starts on the third");
}

#[test]
fn a_weaker_motor_and_joint_friction_jump_lower() {
    let cfg = long_cfg();
    let jump = |name: &str, value: f32| {
        let mut c = cfg.clone();
        c.task.max_steps = 150;
        c.task.take_off_max_steps = 50;
        let mut env = env_with(&c, name, value);
        scripted::run(&mut env, |_, _| {}).summary.max_height
    };
    let nominal = jump("motor_strength", 1.0);
    let weak = jump("motor_strength", 0.8);
    let lossy = jump("joint_friction", 0.5);
    let damped = jump("joint_damping", 0.5);
    println!("scripted jump height: {nominal:.3} m nominal, {weak:.3} m at 80 % strength, {lossy:.3} m with 0.5 N·m friction, {damped:.3} m with 0.5 N·m·s damping");
    assert!(weak < nominal - 0.01 && lossy < nominal && damped < nominal);
}

#[test]
fn a_push_changes_the_robots_momentum_by_its_impulse() {
    let cfg = long_cfg();
    let mut env = env_with(&cfg, "push_ns", 0.0);
    stand(&mut env, 50);
    let before = env.sim().robot_momentum_x();
    env.sim_mut().push_trunk(rapier3d::math::Vector::new(5.0, 0.0, 0.0));
    env.sim_mut().step();
    let after = env.sim().robot_momentum_x();
    println!("momentum x {before:.3} → {after:.3} N·s after a 5 N·s push");
    // One 1 ms step of ground friction takes little of it.
    assert!((after - before - 5.0).abs() < 0.5, "{before} → {after}");
}

#[test]
fn randomized_training_draws_each_episode_from_the_ranges() {
    let cfg = Config::default();
    assert!(cfg.perturb.train, "the default trains in drawn worlds (docs/METHOD.md §9)");
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    env.reset(1);
    let a = *env.variation();
    env.reset(2);
    let b = *env.variation();
    env.reset(1);
    assert_eq!(*env.variation(), a, "the episode seed fixes its world");
    assert_ne!(a, b);
    let p = &cfg.perturb;
    for v in [a, b] {
        let inside = |x: f32, [lo, hi]: [f32; 2]| x >= lo && x <= hi;
        assert!(inside(v.friction, p.friction) && inside(v.contact_hz, p.contact_hz));
        assert!(inside(v.payload_kg, p.payload_kg) && inside(v.motor_strength, p.motor_strength));
        assert!(v.latency_steps <= 2 && inside(v.push_ns, p.push_ns));
    }
    // An evaluation environment stays nominal under the same config.
    let mut eval = JumpEnv::new(&cfg, model(&cfg), true);
    eval.reset(1);
    assert_eq!(*eval.variation(), Variation::nominal(&cfg));
}

#[test]
fn a_bad_range_or_name_is_refused_by_name() {
    let e =
        Config::from_toml("[perturb]\nfriction = [1.2, 0.4]\n", std::path::Path::new("c.toml")).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("perturb.friction"), "{e}");
    let e = Config::from_toml("[perturb]\nmotor_strength = [0.0, 1.0]\n", std::path::Path::new("c.toml"))
        .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("perturb.motor_strength"), "{e}");
    let cfg = Config::default();
    let err = Variation::one(&cfg, "gravity", 1.0, &mut ChaCha8Rng::seed_from_u64(0)).unwrap_err();
    assert!(err.contains("gravity") && err.contains("friction"), "{err}");
    assert_eq!(PerturbConfig::NAMES.len(), cfg.perturb.specs().len());
}

#[test]
fn a_validation_adds_jumps_in_drawn_worlds_after_the_nominal_ones() {
    let (mut cfg, policies) = shipped();
    cfg.training.validate_jumps = 3;
    cfg.training.validate_perturbed_jumps = 0;
    let nominal = tgpo_actor::role::evaluator::validate(&policies, &cfg).unwrap();
    assert!(nominal.drawn.is_none(), "no perturbed jumps unless asked");
    assert_eq!(nominal.all().jumps.len(), 3);
    // Half the motor in every drawn world: those jumps fall short of the nominal ones.
    cfg.training.validate_perturbed_jumps = 3;
    cfg.perturb.motor_strength = [0.5, 0.5];
    let v = tgpo_actor::role::evaluator::validate(&policies, &cfg).unwrap();
    let r = v.all();
    let seeds: Vec<u64> = r.jumps.iter().map(|j| j.seed).collect();
    let first = cfg.training.validate_seed;
    assert_eq!(seeds, (first..first + 6).collect::<Vec<_>>());
    for (a, b) in nominal.nominal.jumps.iter().zip(&r.jumps) {
        assert_eq!((a.displacement_m, a.height_m), (b.displacement_m, b.height_m), "nominal jumps unchanged");
    }
    let mean_h = |js: &[tgpo_actor::tools::eval::JumpRecord]| {
        js.iter().map(|j| j.height_m).sum::<f32>() / js.len() as f32
    };
    let (h_nominal, h_drawn) = (mean_h(&r.jumps[..3]), mean_h(&r.jumps[3..]));
    assert!(h_drawn < h_nominal - 0.1, "drawn {h_drawn:.3} m, nominal {h_nominal:.3} m");
    let all = r.jumps.iter().map(|j| j.height_m).sum::<f32>() / 6.0;
    assert!((r.mean_height_m - all).abs() < 1e-6, "the combined figures cover every jump");
    // Each kind's figures apart: what the judge reads (docs/METHOD.md §7).
    let drawn = v.drawn.as_ref().expect("drawn jumps asked for");
    assert!(
        (v.nominal.mean_height_m - h_nominal).abs() < 1e-6 && (drawn.mean_height_m - h_drawn).abs() < 1e-6
    );
}

#[test]
fn a_contact_failure_names_the_body_that_touched() {
    use tgpo_actor::tools::eval::{evaluate_perturbed, World};
    let (cfg, policies) = shipped();
    // A 12 kg payload, four times the range's 3 kg (the trunk is 9 kg), folds some of the shipped
    // policy's landings until a thigh touches (3 of these 5 when it was shipped; 8 kg no longer does).
    let (r, _) = evaluate_perturbed(&policies, &cfg, 5, 1_000_000, World::One("payload_kg", 12.0)).unwrap();
    println!("failures {:?}, touched {:?}", r.failures, r.touched);
    let contacts = r.failures.get("contact").copied().unwrap_or(0);
    assert!(contacts > 0, "a 12 kg payload: {:?}", r.failures);
    assert_eq!(r.touched.values().sum::<usize>(), contacts, "each contact failure names its body");
    for j in r.jumps.iter().filter(|j| j.failure_kind == Some("contact")) {
        let body = j.touched.as_deref().expect("a contact failure names its body");
        assert!(j.failure.as_deref().is_some_and(|f| f.starts_with(body)), "{:?} vs {body}", j.failure);
    }
}

#[test]
fn on_soft_ground_the_landing_feet_sink_past_their_radius() {
    use tgpo_actor::tools::eval::{evaluate_perturbed, World};
    let (cfg, policies) = shipped();
    let radius = model(&cfg).legs[0].foot_radius;
    let sink = |world| evaluate_perturbed(&policies, &cfg, 3, 1_000_000, world).unwrap().0;
    let (stiff, soft) = (sink(World::Nominal), sink(World::One("contact_hz", 8.0)));
    println!(
        "deepest foot sink: nominal {:.4} m, 8 Hz {:.4} m",
        stiff.mean_foot_sink_m, soft.mean_foot_sink_m
    );
    // rapier's stiff default lets a landing foot in by millimetres; at 8 Hz the landing impact
    // pushes the sphere's centre under the surface, where the calf's end (it runs to the centre) is.
    let nominal = stiff.mean_foot_sink_m;
    assert!(nominal > 0.0 && nominal < 0.5 * radius, "nominal: {nominal:.4} m");
    assert!(soft.mean_foot_sink_m > radius, "8 Hz: {:.4} m", soft.mean_foot_sink_m);
}
