mod common;
use common::*;
use rapier3d::math::Vector;
use tgpo_actor::config::EnvConfig;
use tgpo_actor::env::JumpEnv;

#[test]
fn diag_push() {
    for fric in [0.8f32] {
        let mut cfg = EnvConfig::default();
        cfg.task.reset_joint_noise = 0.0; cfg.task.reset_height_noise = 0.0; cfg.task.max_steps = 10000;
        cfg.sim.friction = fric;
        let mut env = JumpEnv::new(&cfg, model(&cfg), false);
        for _ in 0..50 { env.step(&HOLD); }
        env.sim_mut().set_trunk_force(Vector::new(40.0, 0.0, 0.0));
        let mut acc = 0.0; let mut vx0 = 0.0;
        for i in 0..400 {
            let r = env.step(&HOLD);
            if i == 199 { vx0 = r.obs.v_x; } if i >= 200 { acc += r.obs.fore_fx + r.obs.rear_fx; }
            if i % 40 == 0 { let f = env.sim().foot_forces(); println!("fric {fric} {i}: x {:.4} vx {:.4} fx {:.2} feet {:?}", r.obs.x, r.obs.v_x, r.obs.fore_fx + r.obs.rear_fx, f.map(|v| (v.x, v.y, v.z))); }
        }
        let v1 = env.observation().v_x;
        println!("mean fx over 2 s {} ; momentum change implies {}", acc / 200.0, (v1 - vx0) * 24.937 / 2.0 - 40.0);
    }
}
