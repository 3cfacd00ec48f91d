//! The task of Algorithm 1: phases, their switching rules, step limit, rewards fixed at the end.

mod common;

use common::*;
use tgpo_actor::task::env::{Episode, Failure, JumpEnv, Phase};
use tgpo_actor::{task::reward, task::scripted};
use tgpo_proto::config::{Config, FallCharge};

struct Trace {
    phases: Vec<Phase>,
    contacts: Vec<[bool; 4]>,
    z: Vec<f32>,
    v_z: Vec<f32>,
    episode: Episode,
}

fn scripted_jump(env: &mut JumpEnv) -> Trace {
    let (mut phases, mut contacts, mut z, mut v_z) = (vec![], vec![], vec![], vec![]);
    let episode = scripted::run(env, |r, c| {
        phases.push(r.phase);
        contacts.push(c);
        z.push(r.obs.z);
        v_z.push(r.obs.v_z);
    });
    Trace { phases, contacts, z, v_z, episode }
}

#[test]
fn a_scripted_jump_lifts_off_switches_phase_and_ends_at_touch_down() {
    let mut env = quiet_env(false);
    let z_s = env.config().task.z_s;
    let g = env.config().sim.gravity;
    let t = scripted_jump(&mut env);
    let s = &t.episode.summary;
    let lo = s.lift_off.expect("the scripted jump lifts off");
    let td = s.touch_down.expect("and lands");
    println!(
        "scripted jump: x_i {:.3} m, z_i {:.3} m above stance, lift-off at step {} (v_x {:.2}, v_z {:.2} m/s, pitch {:.1}°), touch-down at step {} (pitch {:.1}°)",
        s.jump[0], s.jump[1], lo.step, lo.v_x, lo.v_z, lo.pitch.to_degrees(), td.step, td.pitch.to_degrees()
    );
    // Lift-off is the first step with all four feet unloaded while above z_s and rising.
    let k = lo.step - 1;
    let first_airborne = (0..t.contacts.len())
        .find(|&i| t.contacts[i].iter().all(|c| !c) && t.z[i] > z_s && t.v_z[i] > 0.0)
        .expect("an airborne step");
    assert_eq!(k, first_airborne);
    assert!(t.phases[..=k].iter().all(|p| *p == Phase::TakeOff));
    assert!(t.phases[k + 1..].iter().all(|p| *p == Phase::FlightLanding));
    // Touch-down: the episode ends on the first step with all four feet loaded after lift-off.
    let last = t.phases.len() - 1;
    assert_eq!(td.step, last + 1);
    assert!(t.contacts[last].iter().all(|c| *c));
    assert!(t.contacts[k + 1..last].iter().all(|c| !c.iter().all(|x| *x)));
    // Transitions: one per step, each phase's last one terminal.
    assert_eq!(t.episode.take_off.len(), k + 1);
    assert_eq!(t.episode.flight_landing.len(), last - k);
    assert!(t.episode.take_off.last().is_some_and(|tr| tr.terminal && !tr.truncated));
    assert!(t.episode.flight_landing.last().is_some_and(|tr| tr.terminal));
    assert!(t.episode.take_off.iter().rev().skip(1).all(|tr| !tr.terminal && !tr.truncated));
    // Proof that Aliengo can jump under the Table 1 limits, near the paper's best (0.30, 0.36).
    assert!(s.jump[1] > 0.25 && s.jump[0] > 0.2, "jump {:?}", s.jump);
    // The flight is ballistic: the apex is where v_z²/2g from lift-off puts it (±2 cm; the
    // legs' swing shifts the trunk against the whole-body COM a little).
    let apex = z_s + s.jump[1];
    let lo_z = t.z[k];
    let predicted = lo_z + lo.v_z * lo.v_z / (2.0 * g);
    assert!((apex - predicted).abs() < 0.02, "apex {apex} vs ballistic {predicted}");
}

#[test]
fn take_off_rewards_are_fixed_with_p_i_lambda_and_mu_at_episode_end() {
    let mut env = quiet_env(false);
    let cfg = env.config().clone();
    let w = &cfg.reward;
    let p_d = [cfg.task.x_d, cfg.task.z_d];
    let first = scripted_jump(&mut env).episode;
    let s1 = &first.summary;
    assert_eq!(s1.lambda, 1.0, "first episode: no history, λ = 1");
    let last = first.take_off.last().expect("take-off transitions");
    // The default reading: r_pos against no jump (docs/METHOD.md §6A.5).
    let r_pos = w.w_pos * (reward::r_pos(s1.jump, p_d, w) - reward::r_pos([0.0, 0.0], p_d, w));
    assert!((last.terms.pos - r_pos).abs() < 1e-5, "r_pos on the take-off step");
    assert!(first.take_off[..first.take_off.len() - 1].iter().all(|tr| tr.terms.pos == 0.0));
    assert!(last.terms.vel < 0.0 && last.terms.vel > -5.0, "r_vel at lift-off: {}", last.terms.vel);
    // No previous episode: no progress, so both signs get factor 1 (`signed`).
    assert_eq!(s1.take_off_factor, 1.0);
    for tr in &first.take_off {
        assert!((tr.reward - tr.terms.sum()).abs() < 1e-5);
    }
    // p_i counts a flight only when it touched down level (`landed`).
    let td = s1.touch_down.expect("the scripted jump touches down");
    let [lo, hi] = cfg.task.landed_pitch_deg;
    if (lo..=hi).contains(&td.pitch.to_degrees()) {
        assert_eq!(s1.jump, s1.flight);
    } else {
        assert_eq!(s1.jump, [0.0, 0.0], "landed at {}°: no jump", td.pitch.to_degrees());
    }
    let ret: f32 = first.take_off.iter().map(|tr| tr.reward).sum();
    assert!((ret - s1.return_take_off).abs() < 1e-3);
    let ret_fl: f32 = first.flight_landing.iter().map(|tr| tr.reward).sum();
    assert!((ret_fl - s1.return_flight_landing).abs() < 1e-4);
    let last_fl = first.flight_landing.last().expect("flight transitions");
    assert!(
        last_fl.terms.comz != 0.0
            || last_fl.terms.comx != 0.0
            || last_fl.terms.phi_fl != 0.0
            || last_fl.terms.sum() < 0.0
    );

    // Second episode of the same instance: λ from this and the previous jump (eq. 23).
    env.reset(1);
    let second = scripted_jump(&mut env).episode;
    let s2 = &second.summary;
    let lambda = reward::lambda_guide(p_d, s2.jump, Some(s1.jump));
    assert!((s2.lambda - lambda).abs() < 1e-6);
    let g = reward::lambda_effective(lambda, w.lambda, w.lambda_min)
        * reward::mu_factor(p_d, s2.jump, w.mu, w.delta, w.lambda);
    let (neg, pos) = reward::take_off_factors(w.lambda, g, p_d, s2.jump, Some(s1.jump));
    assert!((s2.take_off_factor - neg).abs() < 1e-6);
    assert!(neg >= w.lambda_min * w.mu, "floored λ");
    for tr in &second.take_off {
        let r = tr.terms.sum();
        let want = if r < 0.0 { neg * r } else { pos * r };
        assert!((tr.reward - want).abs() < 1e-5, "reward {} for terms {r}", tr.reward);
    }
}

#[test]
fn a_leg_retraction_is_not_a_lift_off_unless_read_literally() {
    // Fold all legs as fast as possible: the feet unload while the trunk falls.
    let retract = [1.0f32, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0];
    let unloaded_step = |env: &mut JumpEnv| -> Option<(usize, Phase)> {
        for i in 0..30 {
            let r = env.step(&retract);
            if env.contacts().iter().all(|c| !c) {
                return Some((i, env.phase().unwrap_or(r.phase)));
            }
            if r.done {
                break;
            }
        }
        None
    };
    let mut env = quiet_env(false);
    let (i, phase) = unloaded_step(&mut env).expect("a fast retraction unloads all feet");
    assert!(env.observation().v_z < 0.0, "falling when unloaded");
    assert_eq!(phase, Phase::TakeOff, "default reading: still take-off at step {i}");

    let mut cfg = Config::paper();
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    // The paper mapping puts q_d = -1 at the bottom of each joint's range.
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    let (_, phase) = unloaded_step(&mut env).expect("a fast retraction unloads all feet");
    assert_eq!(phase, Phase::FlightLanding, "paper reading: unloaded feet end the take-off");
}

#[test]
fn running_out_of_take_off_steps_is_a_charged_failure() {
    let mut env = quiet_env(false);
    let n = env.config().task.take_off_max_steps;
    assert!(n < env.config().task.max_steps, "the default take-off deadline comes before N");
    let mut steps = 0;
    while !env.step(&HOLD).done {
        steps += 1;
        assert!(steps <= n);
    }
    assert_eq!(steps + 1, n, "the take-off deadline ends the episode");
    let ep = env.take_episode().expect("episode");
    assert!(ep.flight_landing.is_empty());
    assert_eq!(ep.take_off.len(), n);
    let last = ep.take_off.last().expect("transitions");
    assert!(last.terminal && !last.truncated, "default: the deadline is terminal");
    assert_eq!(ep.summary.jump, [0.0, 0.0], "no lift-off, no jump");
    // r_pos against no jump (the default): 0 for no jump (the literal eq. 11 would give −50).
    assert_eq!(last.terms.pos, 0.0, "r_pos of no jump against no jump");
    // r_vel and r_φtf of no jump: at rest and level, whatever the robot did at the deadline.
    assert!((last.terms.vel + (0.7004 + 2.8014)).abs() < 1e-3, "r_vel of no jump, got {}", last.terms.vel);
    assert!(
        (last.terms.phi_tf + 20f32.to_radians()).abs() < 1e-5,
        "r_φtf of a level trunk, got {}",
        last.terms.phi_tf
    );
    assert!(ep.summary.lift_off.is_none() && ep.summary.touch_down.is_none());

    // The literal reading: no deadline but N, where the phase is truncated (bootstrap).
    let mut cfg = nominal_cfg();
    cfg.task.take_off_deadline = tgpo_proto::config::PhaseDeadline::Truncate;
    cfg.task.take_off_max_steps = cfg.task.max_steps;
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    let mut steps = 0;
    while !env.step(&HOLD).done {
        steps += 1;
    }
    assert_eq!(steps + 1, cfg.task.max_steps);
    let ep = env.take_episode().expect("episode");
    let last = ep.take_off.last().expect("transitions");
    assert!(last.truncated && !last.terminal);
    // A step after the end changes nothing.
    let o = env.observation();
    assert!(env.step(&HOLD).done);
    assert_eq!(env.observation(), o);
}

#[test]
fn evaluation_judges_the_landing_through_the_settle_window() {
    let mut env = quiet_env(true);
    let t = scripted_jump(&mut env);
    let s = &t.episode.summary;
    let settle = (env.config().task.settle_s / env.config().sim.control_dt).round() as usize;
    assert_eq!(t.phases.len(), s.steps + settle, "π_fl keeps acting through the settle window");
    assert_eq!(t.phases.len() - s.steps, settle);
    let success = s.success.expect("evaluation judges success");
    println!("scripted jump lands and stands: {success}");
    assert!(success, "the stance command lands the scripted jump on its feet");
    assert_eq!(s.failure, None, "a success has no failure cause");

    // In training mode there is no settle window and no judgement.
    let mut env = quiet_env(false);
    let s = scripted_jump(&mut env).episode.summary;
    assert!(s.success.is_none() && s.failure.is_none());

    // Standing still past the take-off deadline fails for want of a lift-off.
    let mut env = quiet_env(true);
    while !env.step(&HOLD).done {}
    let s = env.take_episode().expect("episode").summary;
    assert_eq!((s.success, s.failure), (Some(false), Some(Failure::NoLiftOff)));
}

#[test]
fn r_pos_against_no_jump_is_zero_for_no_jump_and_positive_for_a_jump() {
    let mut cfg = nominal_cfg();
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    cfg.reward.pos_baseline = tgpo_proto::config::PosBaseline::NoJump;
    cfg.reward.lambda = tgpo_proto::config::LambdaMode::Off;
    cfg.task.jump_measure = tgpo_proto::config::JumpMeasure::FromLiftOff;
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    while !env.step(&HOLD).done {}
    let stand = env.take_episode().expect("episode");
    assert_eq!(stand.take_off.last().expect("transitions").terms.pos, 0.0);
    env.reset(0);
    let jump = scripted_jump(&mut env).episode;
    let pos = jump.take_off.last().expect("transitions").terms.pos;
    let w = &cfg.reward;
    let want = w.w_pos
        * (reward::r_pos(jump.summary.jump, [0.4, 0.4], w) - reward::r_pos([0.0, 0.0], [0.4, 0.4], w));
    assert!(pos > 0.0 && (pos - want).abs() < 1e-4, "r_pos {pos}, expected {want}");
}

#[test]
fn a_flight_counts_as_landed_only_inside_the_configured_touch_down_pitch() {
    let mut cfg = nominal_cfg();
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    let td_pitch = |cfg: &Config| {
        let mut env = JumpEnv::new(cfg, model(cfg), false);
        let s = scripted_jump(&mut env).episode.summary;
        (s.touch_down.expect("the scripted jump touches down").pitch.to_degrees(), s.jump, s.flight)
    };
    let (pitch, _, flight) = td_pitch(&cfg);
    assert!(flight[1] > 0.2, "a real flight: {flight:?}");
    // An interval around the touch-down pitch: the flight is the jump.
    cfg.task.landed_pitch_deg = [pitch - 1.0, pitch + 1.0];
    let (_, jump, flight) = td_pitch(&cfg);
    assert_eq!(jump, flight, "landed at {pitch:.1}° inside {:?}", cfg.task.landed_pitch_deg);
    // An interval that ends just below it: no jump.
    cfg.task.landed_pitch_deg = [pitch - 20.0, pitch - 0.5];
    assert_eq!(td_pitch(&cfg).1, [0.0, 0.0], "landed at {pitch:.1}° outside {:?}", cfg.task.landed_pitch_deg);
    // A reversed interval is refused by name.
    cfg.task.landed_pitch_deg = [30.0, -10.0];
    let err = cfg.validate().expect_err("a reversed interval");
    assert_eq!(err.key, "task.landed_pitch_deg", "{err:?}");
}

/// The scripted jump with another forward thigh torque (`EXTEND`'s entries 8 and 10).
fn pushed_jump(env: &mut JumpEnv, thigh_torque: f32) -> Episode {
    let mut extend = scripted::EXTEND;
    extend[8] = thigh_torque;
    extend[10] = thigh_torque;
    let mut step = 0;
    loop {
        let a = match env.phase() {
            Some(Phase::TakeOff) if step < scripted::CROUCH_STEPS => scripted::CROUCH,
            Some(Phase::TakeOff) => extend,
            _ => scripted::HOLD,
        };
        step += 1;
        if env.step(&a).done {
            break;
        }
    }
    env.take_episode().expect("a finished episode")
}

#[test]
fn a_stance_held_training_settle_window_counts_only_jumps_that_stand() {
    let mut cfg = nominal_cfg();
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    cfg.task.train_settle_s = cfg.task.settle_s;
    cfg.reward.w_stand = 2.0;
    cfg.task.train_fall_charges = FallCharge::TakeOff;
    cfg.validate().expect("a valid config");
    let mut eval = JumpEnv::new(&cfg, model(&cfg), true);
    let mut train = JumpEnv::new(&cfg, model(&cfg), false);
    let mut plain_cfg = cfg.clone();
    plain_cfg.task.train_settle_s = 0.0;
    plain_cfg.reward.w_stand = 0.0;
    let mut plain = JumpEnv::new(&plain_cfg, model(&plain_cfg), false);
    // The same window with the fall charged to π_fl alone (`task.train_fall_charges`).
    let mut fl_cfg = cfg.clone();
    fl_cfg.task.train_fall_charges = FallCharge::FlightLanding;
    let mut fl = JumpEnv::new(&fl_cfg, model(&fl_cfg), false);
    let (mut stood, mut fell) = (0, 0);
    for torque in [0.3f32, 0.0, 0.6, 1.0, -0.3, -1.0] {
        for env in [&mut eval, &mut train, &mut plain, &mut fl] {
            env.reset(0);
        }
        let e = pushed_jump(&mut eval, torque);
        let t = pushed_jump(&mut train, torque);
        let p = pushed_jump(&mut plain, torque);
        let f = pushed_jump(&mut fl, torque);
        let (s, ps) = (&t.summary, &p.summary);
        let success = e.summary.success.expect("evaluation judges success");
        let failure = e.summary.failure.clone();
        println!(
            "thigh torque {torque}: flight {:?}, touch-down {:?}, stands: {success}, failure: {failure:?}",
            s.flight,
            s.touch_down.map(|t| t.pitch.to_degrees())
        );
        // A failed test jump says why; a touch-down that fell names what the window saw.
        assert_eq!(failure.is_some(), !success, "{failure:?}");
        if let Some(f) = &failure {
            if e.summary.touch_down.is_some() {
                assert!(matches!(f, Failure::Contact(_) | Failure::Pitch(_) | Failure::Fell(_)), "{f:?}");
            }
            match f {
                Failure::Pitch(deg) => assert!(deg.abs() >= 30.0, "{f:?}"),
                Failure::Fell(z) => assert!(*z <= 0.2, "{f:?}"),
                Failure::Contact(body) => assert!(body == "trunk" || body.contains('_'), "{f:?}"),
                _ => {}
            }
        }
        // The same flight; the window held by the stance command is no one's transitions.
        assert_eq!(s.flight, ps.flight);
        assert_eq!(t.flight_landing.len(), p.flight_landing.len());
        assert!(t.flight_landing.last().is_none_or(|tr| tr.terminal));
        if ps.jump == [0.0, 0.0] {
            assert_eq!(s.jump, [0.0, 0.0], "no jump without the window: none with it");
            continue;
        }
        // π_fl's rewards are those without the window, plus r_stand for a landing that stood:
        // only the take-off pays for a fall.
        let last = t.flight_landing.last().expect("a touch-down transition");
        let stand = if success { cfg.reward.w_stand } else { 0.0 };
        assert_eq!(last.terms.stand, stand, "r_stand is paid exactly when it stood");
        assert_eq!(last.reward, p.flight_landing.last().expect("touch-down").reward + stand);
        assert!(e.flight_landing.iter().all(|tr| tr.terms.stand == 0.0), "evaluation pays no r_stand");
        if success {
            stood += 1;
            assert_eq!(s.jump, ps.jump, "it stood: the jump counts");
        } else {
            fell += 1;
            assert_eq!(s.jump, [0.0, 0.0], "it fell in the window: no jump");
            assert!(s.return_take_off < ps.return_take_off, "the take-off paid for the fall");
        }
        // Charged to π_fl: the take-off keeps the jump either way, π_fl's r_stand as above.
        assert_eq!(f.summary.jump, ps.jump, "the take-off keeps its jump");
        assert_eq!(f.summary.return_take_off, ps.return_take_off);
        assert_eq!(f.flight_landing.last().map(|tr| tr.reward), t.flight_landing.last().map(|tr| tr.reward));
    }
    assert!(stood > 0 && fell > 0, "both outcomes seen: {stood} stood, {fell} fell");
}
