//! Helpers shared by the environment's integration tests.
#![allow(dead_code)]

use std::sync::Arc;

use tgpo_actor::sim::robot::RobotModel;
use tgpo_actor::task::env::JumpEnv;
use tgpo_proto::config::{Config, FallCharge};

pub fn model(cfg: &Config) -> Arc<RobotModel> {
    Arc::new(RobotModel::load(&cfg.urdf_path()).expect("the shipped URDF loads"))
}

/// The default config on the nominal model: training episodes draw no perturbation
/// (`perturb.train` off), so that a physics or task test sees one robot and one ground.
pub fn nominal_cfg() -> Config {
    let mut cfg = Config::default();
    cfg.perturb.train = false;
    cfg
}

/// An environment of the default config without reset randomization.
pub fn quiet_env(eval: bool) -> JumpEnv {
    let cfg = quiet_cfg();
    JumpEnv::new(&cfg, model(&cfg), eval)
}

/// The config of [`quiet_env`].
pub fn quiet_cfg() -> Config {
    let mut cfg = nominal_cfg();
    cfg.task.reset_joint_noise = 0.0;
    cfg.task.reset_height_noise = 0.0;
    // Algorithm 1's phases: training ends at touch-down, no settle window after it (the
    // window has its own test in task.rs).
    cfg.task.train_settle_s = 0.0;
    cfg.reward.w_stand = 0.0;
    cfg.task.train_fall_charges = FallCharge::TakeOff;
    cfg
}

/// The shipped default config and policy (`assets/configs/default.toml`,
/// `assets/policies/default.safetensors`).
pub fn shipped() -> (Config, tgpo_proto::policy::PolicySet) {
    use tgpo_proto::config::resolve_asset;
    let cfg = Config::load(&resolve_asset(std::path::Path::new("assets/configs/default.toml"))).unwrap();
    let blob =
        std::fs::read(resolve_asset(std::path::Path::new("assets/policies/default.safetensors"))).unwrap();
    (cfg, tgpo_proto::policy::PolicySet::from_blob(&blob).unwrap())
}

/// The zero action: hold the stance (default mapping).
pub const HOLD: [f32; 12] = [0.0; 12];
