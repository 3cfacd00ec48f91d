//! The ICM learns repeated data: its losses fall and its curiosity reward fades there, while
//! novel data stays curious.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tgpo_learner::algo::icm::Icm;
use tgpo_learner::config::IcmConfig;
use tgpo_learner::tools::bench::{random_batch, ACT_DIM, OBS_DIM};

fn mean(t: &candle_core::Tensor) -> f32 {
    t.mean_all().unwrap().to_scalar::<f32>().unwrap()
}

#[test]
fn curiosity_fades_on_repeated_data() {
    let dev = candle_core::Device::Cpu;
    let cfg = IcmConfig { hidden: vec![64, 64], ..IcmConfig::default() };
    let mut icm = Icm::new(OBS_DIM, ACT_DIM, &cfg, 0, &dev).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let seen = random_batch(&mut rng, 128).unwrap();
    let r0 = mean(&icm.curiosity_reward(&seen.obs, &seen.action, &seen.next_obs).unwrap());
    let first = icm.update(&seen.obs, &seen.action, &seen.next_obs).unwrap();
    for _ in 0..400 {
        icm.update(&seen.obs, &seen.action, &seen.next_obs).unwrap();
    }
    let last = icm.update(&seen.obs, &seen.action, &seen.next_obs).unwrap();
    let r1 = mean(&icm.curiosity_reward(&seen.obs, &seen.action, &seen.next_obs).unwrap());
    let novel = random_batch(&mut rng, 128).unwrap();
    let r_novel = mean(&icm.curiosity_reward(&novel.obs, &novel.action, &novel.next_obs).unwrap());
    println!(
        "L_o {:.3} → {:.4}, L_a {:.3} → {:.4}; r_c on seen data {r0:.3} → {r1:.4}, on novel data {r_novel:.3}",
        first.loss_o, last.loss_o, first.loss_a, last.loss_a
    );
    assert!(last.loss_o < 0.1 * first.loss_o && last.loss_a < 0.1 * first.loss_a);
    assert!(r1 < 0.1 * r0, "r_c fades on what was learned");
    assert!(r_novel > 5.0 * r1, "novel transitions stay curious");
}
