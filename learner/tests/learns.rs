//! SAC learns: a 2-D point mass driven to the origin, solved on a fixed seed.

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tgpo_learner::algo::nn::normal;
use tgpo_learner::algo::sac::{Batch, Sac};
use tgpo_learner::config::SacConfig;

/// (state, action, reward, next state).
type Sample = ([f32; 4], [f32; 2], f32, [f32; 4]);

const DT: f32 = 0.1;
const HORIZON: usize = 40;

/// State (x, y, v_x, v_y); action = acceleration in [−1, 1]², ×2 m/s²; reward −‖p‖ − 0.1‖a‖².
fn step(s: [f32; 4], a: [f32; 2]) -> ([f32; 4], f32) {
    let (vx, vy) = (s[2] + 2.0 * a[0] * DT, s[3] + 2.0 * a[1] * DT);
    let next = [s[0] + vx * DT, s[1] + vy * DT, vx, vy];
    let r = -(next[0].hypot(next[1])) - 0.1 * (a[0] * a[0] + a[1] * a[1]);
    (next, r)
}

fn start(rng: &mut ChaCha8Rng) -> [f32; 4] {
    [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0, 0.0]
}

fn final_distance(sac: &Sac, seeds: std::ops::Range<u64>, dev: &Device) -> f32 {
    let mut total = 0.0;
    let n = seeds.end - seeds.start;
    for seed in seeds {
        let mut s = start(&mut ChaCha8Rng::seed_from_u64(seed));
        for _ in 0..HORIZON {
            let o = Tensor::from_slice(&s, (1, 4), dev).unwrap();
            let a = sac.actor.mean_action(&o).unwrap().to_vec2::<f32>().unwrap()[0].clone();
            s = step(s, [a[0], a[1]]).0;
        }
        total += s[0].hypot(s[1]);
    }
    total / n as f32
}

#[test]
fn sac_drives_a_point_mass_to_its_goal() {
    let dev = Device::Cpu;
    let cfg =
        SacConfig { hidden: vec![64, 64], batch_size: 128, target_entropy: -2.0, ..SacConfig::default() };
    let mut sac = Sac::new("pm", 4, 2, &cfg, 1, &dev).unwrap();
    let before = final_distance(&sac, 1000..1020, &dev);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut buf: Vec<Sample> = Vec::new();
    let mut s = start(&mut rng);
    let total_steps = 6000;
    for t in 0..total_steps {
        let a = if t < 500 {
            [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]
        } else {
            let o = Tensor::from_slice(&s, (1, 4), &dev).unwrap();
            let eps = normal(&mut rng, 1, 2, &dev).unwrap();
            let a = sac.actor.sample(&o, &eps).unwrap().action.to_vec2::<f32>().unwrap()[0].clone();
            [a[0], a[1]]
        };
        let (next, r) = step(s, a);
        buf.push((s, a, r, next));
        // Episodes end by time (truncation): nothing is terminal.
        s = if (t + 1) % HORIZON == 0 { start(&mut rng) } else { next };
        if t >= 500 {
            let n = cfg.batch_size;
            let (mut o, mut ac, mut rw, mut o2) = (vec![], vec![], vec![], vec![]);
            for _ in 0..n {
                let (a0, a1, a2, a3) = buf[rng.random_range(0..buf.len())];
                o.extend(a0);
                ac.extend(a1);
                rw.push(a2);
                o2.extend(a3);
            }
            let b = Batch::from_slices(&o, &ac, &rw, &o2, &vec![false; n], &dev).unwrap();
            sac.update(&b).unwrap();
        }
    }
    let after = final_distance(&sac, 1000..1020, &dev);
    println!(
        "mean final distance to the goal: {before:.3} m untrained, {after:.3} m after {total_steps} steps"
    );
    assert!(after < 0.1, "not solved: final distance {after}");
    assert!(after < 0.3 * before, "no real improvement: {before} → {after}");
}
