//! The target-conditioned reading (docs/METHOD.md §10): each episode's target, drawn or fixed,
//! is in both phases' observations and in the rewards that use p_d.

mod common;

use common::*;
use tgpo_actor::task::env::JumpEnv;
use tgpo_actor::{task::reward, task::scripted};
use tgpo_proto::config::Config;
use tgpo_proto::spaces::Observation;

fn conditioned() -> Config {
    let mut cfg = nominal_cfg();
    cfg.task.target_conditioned = true;
    cfg
}

fn target_of(o: &Observation) -> [f32; 2] {
    [o.x_d, o.z_d]
}

#[test]
fn the_fixed_target_default_observes_its_one_target() {
    let cfg = nominal_cfg();
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    for seed in 0..5 {
        let o = env.reset(seed);
        assert_eq!(target_of(&o), [0.4, 0.4]);
        assert_eq!(env.target(), [0.4, 0.4]);
    }
    assert_eq!(cfg.task.policy_inputs(), Observation::ROBOT_DIM);
}

#[test]
fn conditioned_episodes_draw_their_targets_from_the_ranges_by_seed() {
    let cfg = conditioned();
    let (xr, zr) = (cfg.task.x_d_range, cfg.task.z_d_range);
    let mut env = JumpEnv::new(&cfg, model(&cfg), false);
    let mut plain = JumpEnv::new(&nominal_cfg(), model(&cfg), false);
    let mut seen = Vec::new();
    for seed in 0..200 {
        let o = env.reset(seed);
        let p = target_of(&o);
        assert!((xr[0]..=xr[1]).contains(&p[0]) && (zr[0]..=zr[1]).contains(&p[1]), "{p:?}");
        // The target has its own stream: the robot's reset is the seed's, as without targets.
        let q = plain.reset(seed);
        assert_eq!(o.to_array()[..Observation::ROBOT_DIM], q.to_array()[..Observation::ROBOT_DIM]);
        seen.push(p);
    }
    // Repeatable per seed, and spread over the range (each quarter of both ranges is hit).
    assert_eq!(target_of(&env.reset(7)), seen[7]);
    for (k, range) in [(0, xr), (1, zr)] {
        for q in 0..4 {
            let lo = range[0] + (range[1] - range[0]) * q as f32 / 4.0;
            let hi = lo + (range[1] - range[0]) / 4.0;
            assert!(seen.iter().any(|p| (lo..hi).contains(&p[k])), "nothing drawn in [{lo}, {hi}) of {k}");
        }
    }
    // A fixed target overrides the draw until released.
    env.set_target(Some([0.25, 0.2]));
    assert_eq!(target_of(&env.reset(3)), [0.25, 0.2]);
    env.set_target(None);
    assert_eq!(target_of(&env.reset(7)), seen[7]);
}

#[test]
fn the_rewards_use_the_episodes_target() {
    let mut cfg = conditioned();
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    let w = cfg.reward.clone();
    let mut episodes = Vec::new();
    for p_d in [[0.2, 0.2], [0.5, 0.4]] {
        let mut env = JumpEnv::new(&cfg, model(&cfg), false);
        env.set_target(Some(p_d));
        env.reset(0);
        let ep = scripted::run(&mut env, |_, _| {});
        let s = &ep.summary;
        assert_eq!(s.target, p_d);
        // Every observation of both phases carries it.
        for tr in ep.take_off.iter().chain(&ep.flight_landing) {
            assert_eq!([tr.obs[17], tr.obs[18]], p_d);
            assert_eq!([tr.next_obs[17], tr.next_obs[18]], p_d);
        }
        // r_pos of eq. (11) against this target, and r_vel of eq. (12) against its ballistic
        // lift-off velocity.
        let last = ep.take_off.last().expect("take-off transitions");
        let r_pos = w.w_pos * (reward::r_pos(s.jump, p_d, &w) - reward::r_pos([0.0, 0.0], p_d, &w));
        assert!((last.terms.pos - r_pos).abs() < 1e-5, "r_pos {} vs {r_pos}", last.terms.pos);
        let lo = s.lift_off.expect("the scripted jump lifts off");
        let v_d = reward::ballistic_velocity(p_d[0], p_d[1], cfg.sim.gravity);
        let r_vel = w.w_vel * reward::r_vel([lo.v_x, lo.v_z], v_d, w.rho_x, w.rho_z);
        assert!((last.terms.vel - r_vel).abs() < 1e-5, "r_vel {} vs {r_vel}", last.terms.vel);
        episodes.push(ep);
    }
    // The same open-loop jump, two targets: the same flight, other take-off rewards.
    let (a, b) = (&episodes[0].summary, &episodes[1].summary);
    assert_eq!(a.flight, b.flight);
    assert!(
        (a.return_take_off - b.return_take_off).abs() > 0.1,
        "{} vs {}",
        a.return_take_off,
        b.return_take_off
    );
}
