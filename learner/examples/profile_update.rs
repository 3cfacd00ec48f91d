use std::time::Instant;
use rand::SeedableRng;
use tgpo_learner::bench::{random_batch, ACT_DIM, OBS_DIM};
use tgpo_learner::config::LearnerConfig;
use tgpo_learner::nn::normal;
use tgpo_learner::sac::Sac;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    let cfg = LearnerConfig::paper();
    let dev = candle_core::Device::Cpu;
    let mut sac = Sac::new("x", OBS_DIM, ACT_DIM, &cfg.sac, 0, &dev).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let b = random_batch(&mut rng, 1024).unwrap();
    let mut t = [0.0f64; 8];
    let n = 10;
    for i in 0..n + 2 {
        let s = Instant::now();
        let y = sac.target_value(&b).unwrap();
        let t0 = s.elapsed().as_secs_f64();
        let q1 = sac.q1.forward(&b.obs, &b.action).unwrap();
        let q2 = sac.q2.forward(&b.obs, &b.action).unwrap();
        let loss = ((&q1 - &y).unwrap().sqr().unwrap().mean_all().unwrap() + (&q2 - &y).unwrap().sqr().unwrap().mean_all().unwrap()).unwrap();
        let t1 = s.elapsed().as_secs_f64();
        let g = loss.backward().unwrap();
        let t2 = s.elapsed().as_secs_f64();
        sac.opt_critic.step(&g).unwrap();
        let t3 = s.elapsed().as_secs_f64();
        let eps = normal(&mut sac.rng, 1024, ACT_DIM, &dev).unwrap();
        let pi = sac.actor.sample(&b.obs, &eps).unwrap();
        let qa = sac.q1.forward_detached(&b.obs, &pi.action).unwrap().minimum(&sac.q2.forward_detached(&b.obs, &pi.action).unwrap()).unwrap();
        let al = (pi.log_prob - &qa).unwrap().mean_all().unwrap();
        let t4 = s.elapsed().as_secs_f64();
        let g = al.backward().unwrap();
        let t5 = s.elapsed().as_secs_f64();
        sac.opt_actor.step(&g).unwrap();
        let t6 = s.elapsed().as_secs_f64();
        sac.polyak().unwrap();
        let t7 = s.elapsed().as_secs_f64();
        if i >= 2 {
            let d = [t0, t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6];
            for k in 0..8 { t[k] += d[k] / n as f64; }
        }
    }
    let names = ["target", "critic fwd", "critic bwd", "critic adam", "actor fwd", "actor bwd", "actor adam", "polyak"];
    for k in 0..8 { println!("{:12} {:7.1} ms", names[k], t[k] * 1e3); }
    println!("total {:.1} ms", t.iter().sum::<f64>() * 1e3);
}
