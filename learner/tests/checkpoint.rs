//! Checkpoints resume bit for bit; other shapes and malformed blobs are clear errors.

use candle_core::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tgpo_learner::algo::agent::{Agent, Phase};
use tgpo_learner::algo::checkpoint;
use tgpo_learner::algo::sac::first_columns;
use tgpo_learner::error::LearnerError;
use tgpo_learner::tools::bench::{random_batch, ACT_DIM, OBS_DIM};
use tgpo_proto::config::{Config, IcmConfig, SacConfig};
use tgpo_proto::policy::PolicySet;

fn small(hidden: Vec<usize>) -> Config {
    Config {
        sac: SacConfig { hidden, batch_size: 32, ..SacConfig::default() },
        icm: IcmConfig { hidden: vec![16], ..IcmConfig::default() },
        ..Config::default()
    }
}

fn train(agent: &mut Agent, rng: &mut ChaCha8Rng, n: usize) {
    for _ in 0..n {
        let (a, b) = (random_batch(rng, 32).unwrap(), random_batch(rng, 32).unwrap());
        agent.update(&a, &b).unwrap();
    }
}

fn all_values(agent: &mut Agent, dir: &std::path::Path) -> Vec<(String, Vec<u32>)> {
    // The checkpoint itself lists everything the agent holds.
    let path = dir.join("dump.safetensors");
    checkpoint::save(agent, &path).unwrap();
    let mut map: Vec<_> = candle_core::safetensors::load(&path, &Device::Cpu)
        .unwrap()
        .into_iter()
        .map(|(k, t)| {
            let bits = match t.dtype() {
                candle_core::DType::U8 => t.to_vec1::<u8>().unwrap().into_iter().map(u32::from).collect(),
                _ => {
                    t.flatten_all().unwrap().to_vec1::<f32>().unwrap().into_iter().map(f32::to_bits).collect()
                }
            };
            (k, bits)
        })
        .collect();
    map.sort();
    map
}

#[test]
fn resume_continues_bit_for_bit() {
    let dir = tempdir();
    let cfg = small(vec![32, 32]);
    // N + M in one go.
    let mut one = Agent::new(&cfg, 9).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    train(&mut one, &mut rng, 5);
    let data_rng = rng.clone();
    train(&mut one, &mut rng, 7);
    // N, save, load into a fresh agent of another seed, M more.
    let mut first = Agent::new(&cfg, 9).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    train(&mut first, &mut rng, 5);
    let path = dir.join("ckpt.safetensors");
    checkpoint::save(&mut first, &path).unwrap();
    let mut resumed = Agent::new(&cfg, 12345).unwrap();
    checkpoint::load(&mut resumed, &path).unwrap();
    assert_eq!(resumed.updates, 5);
    let mut rng = data_rng;
    train(&mut resumed, &mut rng, 7);
    let (a, b) = (all_values(&mut one, &dir), all_values(&mut resumed, &dir));
    assert_eq!(a.len(), b.len());
    for ((ka, va), (kb, vb)) in a.iter().zip(&b) {
        assert_eq!(ka, kb);
        assert!(va == vb, "tensor `{ka}` differs after resume");
    }
}

#[test]
fn a_checkpoint_of_another_shape_names_the_tensor_and_both_shapes() {
    let dir = tempdir();
    let path = dir.join("small.safetensors");
    let mut a = Agent::new(&small(vec![32, 32]), 1).unwrap();
    checkpoint::save(&mut a, &path).unwrap();
    let mut b = Agent::new(&small(vec![48, 32]), 1).unwrap();
    let before = b.take_off.actor.net.params()[0].var.as_tensor().to_vec2::<f32>().unwrap();
    let err = checkpoint::load(&mut b, &path).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, LearnerError::Shape { .. }), "{msg}");
    assert!(
        msg.contains("take_off/actor/l0/weight") && msg.contains("[48, 17]") && msg.contains("[32, 17]"),
        "{msg}"
    );
    let after = b.take_off.actor.net.params()[0].var.as_tensor().to_vec2::<f32>().unwrap();
    assert_eq!(before, after, "a refused checkpoint changes nothing");
    let err = checkpoint::load(&mut b, &dir.join("missing.safetensors")).unwrap_err();
    assert!(err.to_string().contains("missing.safetensors"), "{err}");
}

#[test]
fn a_checkpoint_with_other_critic_normalization_is_refused() {
    let dir = tempdir();
    let path = dir.join("ln.safetensors");
    let mut cfg = small(vec![32, 32]);
    cfg.sac.critic_layer_norm = true;
    let mut a = Agent::new(&cfg, 1).unwrap();
    checkpoint::save(&mut a, &path).unwrap();
    // Same shapes, another function: refused, naming the setting.
    let mut plain = small(vec![32, 32]);
    plain.sac.critic_layer_norm = false;
    let mut b = Agent::new(&plain, 1).unwrap();
    let err = checkpoint::load(&mut b, &path).unwrap_err().to_string();
    assert!(err.contains("critic_layer_norm = true") && err.contains("ln.safetensors"), "{err}");
    let mut c = Agent::new(&cfg, 2).unwrap();
    checkpoint::load(&mut c, &path).unwrap();
}

#[test]
fn the_weights_blob_carries_both_policies_and_nothing_else() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut agent = Agent::new(&small(vec![32, 32]), 2).unwrap();
    train(&mut agent, &mut rng, 2);
    let blob = checkpoint::policy_blob(&agent, 42, 0, "").unwrap();
    let set = PolicySet::from_blob(&blob).unwrap();
    assert_eq!(set.version, 42);
    // The actors' evaluation (plain loops) and the learner's (candle) are the same function.
    let obs = random_batch(&mut rng, 8).unwrap().obs;
    let eps = tgpo_learner::algo::nn::normal(&mut rng, 8, ACT_DIM, &Device::Cpu).unwrap();
    let rows = obs.to_vec2::<f32>().unwrap();
    let eps_rows = eps.to_vec2::<f32>().unwrap();
    for (phase, policy) in [(Phase::TakeOff, &set.take_off), (Phase::FlightLanding, &set.flight_landing)] {
        let want = agent.mean_action(phase, &obs).unwrap().to_vec2::<f32>().unwrap();
        let sac = if phase == Phase::TakeOff { &agent.take_off } else { &agent.flight_landing };
        let inputs = first_columns(&obs, agent.inputs).unwrap();
        let want_sample = sac.actor.sample(&inputs, &eps).unwrap().action.to_vec2::<f32>().unwrap();
        for i in 0..8 {
            let o: [f32; OBS_DIM] = rows[i].clone().try_into().unwrap();
            let e: [f32; ACT_DIM] = eps_rows[i].clone().try_into().unwrap();
            for (a, b) in policy.mean_action(&o).iter().zip(&want[i]) {
                assert!((a - b).abs() < 1e-5, "mean {a} vs {b}");
            }
            for (a, b) in policy.sample_with(&o, &e).iter().zip(&want_sample[i]) {
                assert!((a - b).abs() < 1e-5, "sample {a} vs {b}");
            }
        }
    }
    // Actor weights only: 2 × (17·32 + 32 + 32·32 + 32 + 32·24 + 24) floats, plus the header.
    let floats = 2 * (17 * 32 + 32 + 32 * 32 + 32 + 32 * 24 + 24);
    assert!(blob.len() < floats * 4 + 2048, "blob {} bytes for {floats} floats", blob.len());
    assert!(PolicySet::from_blob(&blob[..blob.len() / 2]).is_err());
    assert!(PolicySet::from_blob(b"not a blob").is_err());
    // Networks of another observation layout are refused.
    let other = Agent::with_dims(18, ACT_DIM, &small(vec![32, 32]), 2).unwrap();
    let e = PolicySet::from_blob(&checkpoint::policy_blob(&other, 1, 0, "").unwrap()).unwrap_err();
    assert!(e.to_string().contains("takes 18 inputs, expected 17 (a fixed-target policy) or 19"), "{e}");
}

#[test]
fn a_target_conditioned_agent_reads_the_target_and_a_fixed_one_does_not() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut cfg = small(vec![32, 32]);
    cfg.task.target_conditioned = true;
    let mut agent = Agent::new(&cfg, 2).unwrap();
    let mut fixed = Agent::new(&small(vec![32, 32]), 2).unwrap();
    assert_eq!((agent.inputs, fixed.inputs), (OBS_DIM, 17));
    // Both train on batches of the stored layout (19 values); the fixed one reads 17.
    train(&mut agent, &mut rng, 2);
    train(&mut fixed, &mut rng, 2);
    let set = PolicySet::from_blob(&checkpoint::policy_blob(&agent, 7, 0, "").unwrap()).unwrap();
    let plain = PolicySet::from_blob(&checkpoint::policy_blob(&fixed, 7, 0, "").unwrap()).unwrap();
    assert!(set.target_conditioned() && !plain.target_conditioned());
    assert_eq!((set.take_off.inputs(), plain.take_off.inputs()), (OBS_DIM, 17));
    // The same robot state under two targets: the conditioned policy acts differently, the
    // fixed one the same; the actors' loops agree with the learner's networks.
    let base = random_batch(&mut rng, 1).unwrap().obs.to_vec2::<f32>().unwrap().remove(0);
    let with = |x: f32, z: f32| -> [f32; OBS_DIM] {
        let mut o: [f32; OBS_DIM] = base.clone().try_into().unwrap();
        (o[17], o[18]) = (x, z);
        o
    };
    let (a, b) = (with(0.2, 0.3), with(1.0, 0.8));
    let moved = |p: &tgpo_proto::policy::PolicyNet| {
        p.mean_action(&a).iter().zip(p.mean_action(&b)).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
    };
    assert!(moved(&set.take_off) > 1e-4 && moved(&set.flight_landing) > 1e-4);
    assert_eq!(moved(&plain.take_off), 0.0);
    let t = candle_core::Tensor::from_slice(&a, (1, OBS_DIM), &Device::Cpu).unwrap();
    let want = agent.mean_action(Phase::TakeOff, &t).unwrap().to_vec2::<f32>().unwrap();
    for (x, y) in set.take_off.mean_action(&a).iter().zip(&want[0]) {
        assert!((x - y).abs() < 1e-5, "{x} vs {y}");
    }
    // A checkpoint of one reading does not load into the other.
    let dir = tempdir();
    let path = dir.join("conditioned.safetensors");
    checkpoint::save(&mut agent, &path).unwrap();
    assert!(checkpoint::load(&mut fixed, &path).is_err());
}

#[test]
fn policy_averaging_exports_the_moving_average_and_resumes_it() {
    let dir = tempdir();
    let tau = 0.25;
    let mut cfg = small(vec![32, 32]);
    cfg.sac.policy_average_tau = tau;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut agent = Agent::new(&cfg, 2).unwrap();
    let first = |a: &Agent, avg: bool| -> Vec<f32> {
        let net = if avg { &a.take_off.actor_avg.as_ref().unwrap().net } else { &a.take_off.actor.net };
        net.params()[0].var.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap()
    };
    // π̄ starts as π; after one update it is τ_π π + (1 − τ_π) π̄.
    let before = first(&agent, false);
    assert_eq!(first(&agent, true), before);
    train(&mut agent, &mut rng, 1);
    let (actor, avg) = (first(&agent, false), first(&agent, true));
    assert!(actor.iter().zip(&before).any(|(a, b)| a != b), "the update moved the actor");
    for ((p, a), b) in actor.iter().zip(&avg).zip(&before) {
        let want = tau as f32 * p + (1.0 - tau as f32) * b;
        assert!((a - want).abs() < 1e-6, "π̄ {a} against {want}");
    }
    train(&mut agent, &mut rng, 3);
    // The weights blob carries π̄ under the actor's names; the agent's mean action is π̄'s.
    let set = PolicySet::from_blob(&checkpoint::policy_blob(&agent, 1, 0, "").unwrap()).unwrap();
    let obs = random_batch(&mut rng, 4).unwrap().obs;
    let rows = obs.to_vec2::<f32>().unwrap();
    let mean = agent.mean_action(Phase::TakeOff, &obs).unwrap().to_vec2::<f32>().unwrap();
    let inputs = first_columns(&obs, agent.inputs).unwrap();
    let online = agent.take_off.actor.mean_action(&inputs).unwrap().to_vec2::<f32>().unwrap();
    let mut apart = 0.0f32;
    for i in 0..4 {
        let o: [f32; OBS_DIM] = rows[i].clone().try_into().unwrap();
        for ((a, b), c) in set.take_off.mean_action(&o).iter().zip(&mean[i]).zip(&online[i]) {
            assert!((a - b).abs() < 1e-5, "blob {a} against π̄ {b}");
            apart = apart.max((a - c).abs());
        }
    }
    assert!(apart > 1e-4, "π̄ should differ from π after 4 updates ({apart})");
    // A checkpoint holds π̄ and restores it.
    let path = dir.join("avg.safetensors");
    checkpoint::save(&mut agent, &path).unwrap();
    let mut resumed = Agent::new(&cfg, 77).unwrap();
    checkpoint::load(&mut resumed, &path).unwrap();
    assert_eq!(first(&resumed, true), first(&agent, true));
    // Without averaging in the checkpoint, a config that asks for it is refused by name.
    let mut plain = Agent::new(&small(vec![32, 32]), 2).unwrap();
    let plain_path = dir.join("plain.safetensors");
    checkpoint::save(&mut plain, &plain_path).unwrap();
    let e = checkpoint::load(&mut resumed, &plain_path).unwrap_err();
    assert!(e.to_string().contains("take_off/actor_avg"), "{e}");
}

fn tempdir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "tgpo-learner-test-{}-{}",
        std::process::id(),
        rand::random::<u64>()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
