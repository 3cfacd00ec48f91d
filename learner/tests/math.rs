//! The learner's mathematics against values computed by hand in float64.

use candle_core::{Device, Tensor, Var};
use tgpo_learner::algo::adam::Adam;
use tgpo_learner::algo::nn::{normal, tanh_gaussian_log_prob, Param};
use tgpo_learner::algo::sac::{polyak_update, Batch, Sac};
use tgpo_learner::config::SacConfig;

fn v2(t: &Tensor) -> Vec<Vec<f32>> {
    t.to_vec2::<f32>().expect("a 2-d f32 tensor")
}

#[test]
fn tanh_gaussian_log_prob_includes_the_jacobian() {
    let dev = Device::Cpu;
    let u = [0.3f64, -1.2, 2.5];
    let eps = [0.5f64, -0.7, 1.1];
    let log_std = [-0.2f64, 0.4, -1.0];
    let f =
        |x: &[f64]| Tensor::from_vec(x.iter().map(|v| *v as f32).collect::<Vec<_>>(), (1, 3), &dev).unwrap();
    let got = v2(&tanh_gaussian_log_prob(&f(&u), &f(&eps), &f(&log_std)).unwrap())[0][0] as f64;
    let mut want = 0.0;
    for i in 0..3 {
        let gauss = -0.5 * eps[i] * eps[i] - log_std[i] - 0.5 * (2.0 * std::f64::consts::PI).ln();
        want += gauss - (1.0 - u[i].tanh().powi(2)).ln();
    }
    assert!((got - want).abs() < 1e-4, "log π {got} vs {want}");
}

#[test]
fn adam_matches_the_update_rule() {
    let dev = Device::Cpu;
    let var = Var::from_vec(vec![1.0f32, -2.0], 2, &dev).unwrap();
    let mut opt = Adam::new(vec![Param { name: "w".into(), var: var.clone() }], 0.1).unwrap();
    // Gradients of L = Σ c_i w_i are c.
    let (mut w, mut m, mut v) = ([1.0f64, -2.0], [0.0f64; 2], [0.0f64; 2]);
    for (t, c) in [[0.5f64, -3.0], [2.0, 1.0], [-1.0, 0.25]].iter().enumerate() {
        let ct = Tensor::from_vec(c.iter().map(|x| *x as f32).collect::<Vec<_>>(), 2, &dev).unwrap();
        let loss = (var.as_tensor() * ct).unwrap().sum_all().unwrap();
        opt.step(&loss.backward().unwrap()).unwrap();
        let t = (t + 1) as i32;
        for i in 0..2 {
            m[i] = 0.9 * m[i] + 0.1 * c[i];
            v[i] = 0.999 * v[i] + 0.001 * c[i] * c[i];
            let (mh, vh) = (m[i] / (1.0 - 0.9f64.powi(t)), v[i] / (1.0 - 0.999f64.powi(t)));
            w[i] -= 0.1 * mh / (vh.sqrt() + 1e-8);
        }
    }
    let got = var.as_tensor().to_vec1::<f32>().unwrap();
    for i in 0..2 {
        assert!((got[i] as f64 - w[i]).abs() < 1e-5, "w[{i}] {} vs {}", got[i], w[i]);
    }
    assert_eq!(opt.t, 3);
}

#[test]
fn polyak_mixes_online_into_target() {
    let dev = Device::Cpu;
    let p = |name: &str, x: Vec<f32>| Param { name: name.into(), var: Var::from_vec(x, 3, &dev).unwrap() };
    let online = p("o", vec![1.0, 2.0, 3.0]);
    let target = p("t", vec![0.0, -2.0, 10.0]);
    polyak_update(&[&online], &[&target], 0.1).unwrap();
    let got = target.var.as_tensor().to_vec1::<f32>().unwrap();
    let want = [0.1, 0.2 - 1.8, 0.3 + 9.0];
    for i in 0..3 {
        assert!((got[i] - want[i]).abs() < 1e-6, "{got:?} vs {want:?}");
    }
}

#[test]
fn the_soft_bellman_target_is_eq_6() {
    for backup_entropy in [true, false] {
        soft_bellman_target(backup_entropy);
    }
}

/// Eq. (6) with the entropy bonus (the paper) or without it (`backup_entropy = false`).
fn soft_bellman_target(backup_entropy: bool) {
    let dev = Device::Cpu;
    let cfg = SacConfig { hidden: vec![8, 8], backup_entropy, ..SacConfig::default() };
    let mut sac = Sac::new("t", 3, 2, &cfg, 5, &dev).unwrap();
    let obs = vec![0.1f32, 0.2, 0.3, -0.4, 0.5, 0.6];
    let next = vec![0.3f32, -0.1, 0.2, 0.0, 0.9, -0.6];
    let b =
        Batch::from_slices(&obs, &[0.1, 0.2, 0.3, 0.4], &[1.5, -2.0], &next, &[false, true], &dev).unwrap();
    let (y, want) = bellman_targets(&mut sac, &b, &[1.5, -2.0]);
    assert!((y[0] - want[0]).abs() < 1e-4, "y {} vs {}", y[0], want[0]);
    assert_eq!(y[1], -2.0, "a terminal transition does not bootstrap");
}

/// `sac`'s Bellman targets of `b`, and eq. (6) recomputed by hand for every row as if none
/// were terminal: r + γ (min Q′(s′, a′) − α log π(a′|s′) if the config backs up entropy).
fn bellman_targets(sac: &mut Sac, b: &Batch, reward: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let dev = Device::Cpu;
    let (n, act_dim) = (reward.len(), sac.actor.act_dim);
    // The same noise the agent will draw.
    let mut rng = sac.rng.clone();
    let eps = normal(&mut rng, n, act_dim, &dev).unwrap();
    let y = v2(&sac.target_value(b).unwrap()).iter().map(|r| r[0] as f64).collect();
    let s = sac.actor.sample(&b.next_obs, &eps).unwrap();
    let q1 = v2(&sac.q1_target.forward(&b.next_obs, &s.action).unwrap());
    let q2 = v2(&sac.q2_target.forward(&b.next_obs, &s.action).unwrap());
    let logp = v2(&s.log_prob);
    let alpha = sac.alpha().unwrap() as f64;
    let want = (0..n)
        .map(|i| {
            let bonus = if sac.cfg.backup_entropy { alpha * logp[i][0] as f64 } else { 0.0 };
            reward[i] + sac.cfg.gamma * (q1[i][0].min(q2[i][0]) as f64 - bonus)
        })
        .collect();
    (y, want)
}

fn max_rel_diff(a: &[&Param], b: &[&Param]) -> f32 {
    let mut worst = 0.0f32;
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (x.var.as_tensor().flatten_all().unwrap(), y.var.as_tensor().flatten_all().unwrap());
        let (x, y) = (x.to_vec1::<f32>().unwrap(), y.to_vec1::<f32>().unwrap());
        let scale = x.iter().map(|v| v.abs()).fold(0.0, f32::max).max(1e-6);
        worst = worst.max(x.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0, f32::max) / scale);
    }
    worst
}

#[test]
fn hand_written_gradients_match_autograd() {
    hand_written_gradients_match_autograd_with(false);
}

#[test]
fn hand_written_gradients_match_autograd_with_critic_layer_norm() {
    hand_written_gradients_match_autograd_with(true);
}

fn hand_written_gradients_match_autograd_with(critic_layer_norm: bool) {
    use rand::SeedableRng;
    let dev = Device::Cpu;
    let cfg = SacConfig { hidden: vec![64, 48], critic_layer_norm, ..SacConfig::default() };
    let mut fast = Sac::new("s", tgpo_proto::OBS_DIM, 12, &cfg, 3, &dev).unwrap();
    let mut reference = Sac::new("s", tgpo_proto::OBS_DIM, 12, &cfg, 3, &dev).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    for _ in 0..5 {
        let b = tgpo_learner::tools::bench::random_batch(&mut rng, 256).unwrap();
        let mf = fast.update(&b).unwrap();
        let mr = reference.update_reference(&b).unwrap();
        assert!(
            (mf.critic_loss - mr.critic_loss).abs() < 1e-4 * mr.critic_loss.abs().max(1.0),
            "{mf:?} vs {mr:?}"
        );
        assert!(
            (mf.actor_loss - mr.actor_loss).abs() < 1e-4 * mr.actor_loss.abs().max(1.0),
            "{mf:?} vs {mr:?}"
        );
        assert!((mf.alpha - mr.alpha).abs() < 1e-6, "{mf:?} vs {mr:?}");
    }
    for (name, a, b) in [
        ("actor", fast.actor.net.params(), reference.actor.net.params()),
        ("q1", fast.q1.net.params(), reference.q1.net.params()),
        ("q2", fast.q2.net.params(), reference.q2.net.params()),
        ("q1_target", fast.q1_target.net.params(), reference.q1_target.net.params()),
    ] {
        let d = max_rel_diff(&a, &b);
        assert!(d < 1e-4, "{name}: hand-written and autograd updates differ by {d}");
    }

    let icm_cfg = tgpo_learner::config::IcmConfig { hidden: vec![32, 32], ..Default::default() };
    let mut fast = tgpo_learner::algo::icm::Icm::new(tgpo_proto::OBS_DIM, 12, &icm_cfg, 1, &dev).unwrap();
    let mut reference =
        tgpo_learner::algo::icm::Icm::new(tgpo_proto::OBS_DIM, 12, &icm_cfg, 1, &dev).unwrap();
    for _ in 0..5 {
        let b = tgpo_learner::tools::bench::random_batch(&mut rng, 128).unwrap();
        let mf = fast.update(&b.obs, &b.action, &b.next_obs).unwrap();
        let mr = reference.update_reference(&b.obs, &b.action, &b.next_obs).unwrap();
        assert!((mf.loss_o - mr.loss_o).abs() < 1e-4 && (mf.r_c - mr.r_c).abs() < 1e-4, "{mf:?} vs {mr:?}");
    }
    let d = max_rel_diff(&fast.forward_model.params(), &reference.forward_model.params());
    let d2 = max_rel_diff(&fast.inverse_model.params(), &reference.inverse_model.params());
    assert!(d < 1e-4 && d2 < 1e-4, "ICM updates differ by {d}, {d2}");
}

/// `sac.gamma_fl` is the flight-landing phase's discount; the take-off keeps `sac.gamma`. Rows
/// span `sac.n_step` steps, so each bootstraps with its γⁿ.
#[test]
fn each_phase_bootstraps_with_its_own_discount() {
    use tgpo_learner::algo::agent::Agent;
    use tgpo_learner::config::Config;
    let dev = Device::Cpu;
    let mut cfg = Config::default();
    cfg.sac.hidden = vec![8, 8];
    cfg.sac.gamma_fl = 1.0;
    let mut agent = Agent::with_dims(3, 2, &cfg, 9).unwrap();
    let obs = vec![0.1f32, 0.2, 0.3];
    let next = vec![0.3f32, -0.1, 0.2];
    let b = Batch::from_slices(&obs, &[0.1, 0.2], &[1.5], &next, &[false], &dev).unwrap();
    let n = cfg.sac.n_step as i32;
    assert!(n > 1, "the default's n-step returns");
    for (sac, gamma) in [(&mut agent.take_off, 0.99f64.powi(n)), (&mut agent.flight_landing, 1.0)] {
        assert_eq!(sac.cfg.gamma, gamma, "{}", sac.name);
        let (y, want) = bellman_targets(sac, &b, &[1.5]);
        assert!((y[0] - want[0]).abs() < 1e-4, "{}: y {} vs {} (γ {gamma})", sac.name, y[0], want[0]);
    }
}
