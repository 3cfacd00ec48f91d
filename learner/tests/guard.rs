//! The training guard (docs/SECURITY.md): a batch whose loss or gradients are not finite is
//! refused before any optimizer step, so the agent's weights never become non-finite.

use candle_core::Device;
use tgpo_learner::algo::agent::Agent;
use tgpo_learner::algo::kernels::with_slice;
use tgpo_learner::algo::sac::Batch;
use tgpo_learner::config::Config;
use tgpo_learner::error::LearnerError;

/// Every parameter of the agent (both phases' actors and critics, the temperatures), flat.
fn weights(a: &Agent) -> Vec<f32> {
    let mut out = Vec::new();
    for sac in [&a.take_off, &a.flight_landing] {
        let nets = [&sac.actor.net, &sac.q1.net, &sac.q2.net, &sac.q1_target.net, &sac.q2_target.net];
        for p in nets.iter().flat_map(|n| n.params()) {
            out.extend(with_slice(p.var.as_tensor(), |v| v.to_vec()).unwrap());
        }
        out.extend(with_slice(sac.log_alpha.as_tensor(), |v| v.to_vec()).unwrap());
    }
    out
}

fn batch(b: usize, reward: f32) -> Batch {
    let (o, a) = (tgpo_proto::OBS_DIM, tgpo_proto::ACT_DIM);
    let obs: Vec<f32> = (0..b * o).map(|i| ((i % 13) as f32 - 6.0) * 0.1).collect();
    let act: Vec<f32> = (0..b * a).map(|i| ((i % 7) as f32 - 3.0) * 0.2).collect();
    let mut rew = vec![0.5f32; b];
    rew[b / 2] = reward;
    Batch::from_slices(&obs, &act, &rew, &obs, &vec![false; b], &Device::Cpu).unwrap()
}

#[test]
fn a_nan_loss_batch_is_skipped_and_the_agent_stays_finite() {
    let cfg = Config::default();
    let mut agent = Agent::new(&cfg, 3).unwrap();
    let good = batch(64, 0.5);
    agent.update(&good, &good).unwrap();
    let before = weights(&agent);
    let updates = agent.updates;
    for poison in [f32::NAN, f32::INFINITY, 3e38] {
        let bad = batch(64, poison);
        for (tf, fl) in [(Some(&bad), None), (None, Some(&bad))] {
            let e = agent.update_phases(tf, fl).expect_err("a non-finite loss");
            assert!(matches!(e, LearnerError::NonFinite(_)), "{e}");
        }
    }
    assert_eq!(weights(&agent), before, "no weight, moment or temperature moved");
    assert_eq!(agent.updates, updates, "skipped batches are not counted as updates");
    // With a good batch beside a bad one, the phases are independent: the good one's update
    // may go on, the bad one's does not, and everything stays finite.
    let bad = batch(64, f32::NAN);
    assert!(agent.update(&bad, &good).is_err() && agent.update(&good, &bad).is_err());
    assert!(weights(&agent).iter().all(|v| v.is_finite()), "the weights stayed finite");
    agent.update(&good, &good).expect("training goes on with good batches");
    assert!(weights(&agent).iter().all(|v| v.is_finite()));
}
