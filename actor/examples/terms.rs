//! The mean take-off reward terms of a policy's mean-action jumps: which term pays for what.
//! `cargo run --release -p tgpo-actor --example terms -- POLICY [CONFIG] [JUMPS]`
use std::sync::Arc;

use tgpo_actor::sim::robot::RobotModel;
use tgpo_actor::task::env::JumpEnv;
use tgpo_proto::config::Config;
use tgpo_proto::policy::PolicySet;
use tgpo_proto::terms::RewardTerms;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let policy = args.get(1).ok_or_else(|| anyhow::anyhow!("usage: terms POLICY [CONFIG] [JUMPS]"))?;
    let cfg = match args.get(2) {
        Some(p) => Config::load(std::path::Path::new(p))?,
        None => Config::default(),
    };
    let jumps: usize = args.get(3).map_or(Ok(20), |s| s.parse())?;
    let policies = PolicySet::from_blob(&std::fs::read(policy)?)?;
    let mut env = JumpEnv::new(&cfg, Arc::new(RobotModel::load(&cfg.urdf_path())?), true);
    let (mut tf, mut fl) = ([0.0f32; RewardTerms::N], [0.0f32; RewardTerms::N]);
    let (mut lo, mut steps) = ([0.0f32; 3], 0usize);
    for j in 0..jumps {
        let mut obs = env.reset(1_000_000 + j as u64);
        while let Some(phase) = env.phase() {
            obs = env.step(&policies.get(phase).mean_action(&obs.scaled())).obs;
        }
        let s = env.take_episode().ok_or_else(|| anyhow::anyhow!("no episode"))?.summary;
        for (k, v) in s.terms_take_off.to_array().iter().enumerate() {
            tf[k] += v / jumps as f32;
        }
        for (k, v) in s.terms_flight_landing.to_array().iter().enumerate() {
            fl[k] += v / jumps as f32;
        }
        if let Some(l) = s.lift_off {
            lo = [
                lo[0] + l.v_x / jumps as f32,
                lo[1] + l.v_z / jumps as f32,
                lo[2] + l.step as f32 / jumps as f32,
            ];
        }
        steps += s.steps;
        println!(
            "jump {j}: x {:.3} z {:.3} td pitch {:?} success {:?}",
            s.flight[0],
            s.flight[1],
            s.touch_down.map(|t| t.pitch.to_degrees()),
            s.success
        );
    }
    for (k, n) in RewardTerms::NAMES.iter().enumerate() {
        println!("{n:>7}: take-off {:8.3}  flight-landing {:8.3}", tf[k], fl[k]);
    }
    println!(
        "lift-off v_x {:.2} v_z {:.2} at step {:.1}; steps {:.1}",
        lo[0],
        lo[1],
        lo[2],
        steps as f32 / jumps as f32
    );
    Ok(())
}
