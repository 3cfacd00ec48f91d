//! What sharing one rapier world between several robots would save (docs/BENCHMARKS.md): N
//! robots standing side by side in one world (robot–ground contacts only, the joints held by
//! rapier's joint motors), physics steps/s per robot, against one robot per world.
//! `cargo run --release -p tgpo-actor --example world_share -- [SECONDS] [N ...]`
use std::time::Instant;

use rapier3d::prelude::*;
use tgpo_actor::robot::RobotModel;
use tgpo_proto::config::Config;

fn world(model: &RobotModel, cfg: &Config, n: usize) -> PhysicsWorld {
    let mut w = PhysicsWorld::new();
    w.gravity = Vector::new(0.0, 0.0, -cfg.sim.gravity);
    w.integration_parameters.dt = cfg.sim.dt;
    w.integration_parameters.num_solver_iterations = cfg.sim.solver_iterations;
    let (ground, robot) = (Group::GROUP_1, Group::GROUP_2);
    w.colliders.insert(
        ColliderBuilder::cuboid(50.0, 50.0, 0.5)
            .translation(Vector::new(0.0, 0.0, -0.5))
            .friction(cfg.sim.friction)
            .collision_groups(InteractionGroups::new(ground, robot, InteractionTestMode::And)),
    );
    for i in 0..n {
        let mut r = model.template().clone();
        // Legs straight (every joint at 0): the feet 0.5 m below the trunk; rows 1 m apart.
        let at = Vector::new(0.0, i as Real * 1.0, 0.52);
        for link in &mut r.links {
            let p = *link.body.position();
            link.body.set_position(Pose::from_translation(at) * p, false);
            for c in &mut link.colliders {
                c.collider.set_collision_groups(InteractionGroups::new(
                    robot,
                    ground,
                    InteractionTestMode::And,
                ));
            }
        }
        let h = r.insert_using_impulse_joints(&mut w.bodies, &mut w.colliders, &mut w.impulse_joints);
        for j in &h.joints {
            if let Some(joint) = w.impulse_joints.get_mut(j.joint, true) {
                joint.data.set_motor_position(JointAxis::AngX, 0.0, 100.0, 4.0);
            }
        }
    }
    w
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seconds: f64 = args.first().map_or(Ok(3.0), |s| s.parse())?;
    let ns: Vec<usize> = if args.len() > 1 {
        args[1..].iter().map(|s| s.parse()).collect::<Result<_, _>>()?
    } else {
        vec![1, 2, 4, 8, 16, 32, 64]
    };
    let cfg = Config::default();
    let model = RobotModel::load(&cfg.urdf_path())?;
    for n in ns {
        let mut w = world(&model, &cfg, n);
        for _ in 0..500 {
            w.step();
        }
        let (t0, mut steps) = (Instant::now(), 0u64);
        while t0.elapsed().as_secs_f64() < seconds {
            for _ in 0..100 {
                w.step();
            }
            steps += 100;
        }
        let per_robot = (steps * n as u64) as f64 / t0.elapsed().as_secs_f64();
        let z: Real = w.bodies.iter().map(|(_, b)| b.translation().z).sum::<Real>() / w.bodies.len() as Real;
        println!(
            "{{\"robots_per_world\": {n}, \"robot_steps_per_s\": {per_robot:.0}, \"mean_body_z_m\": {z:.3}}}"
        );
    }
    Ok(())
}
