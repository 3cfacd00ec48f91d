//! What sharing one rapier world between several robots would save (docs/BENCHMARKS.md): N
//! robots side by side in one world (robot–ground contacts only; every joint held at 0 by a PD
//! torque applied to its two bodies, as `Sim` drives its joints), physics steps/s per robot,
//! against one robot per world. rapier 0.36 batches joints in SIMD lanes only within colors
//! of at least 64 body-disjoint joints, and never joints with motors: hence torques, and
//! worlds of up to 64 robots.
//! `cargo run --release -p tgpo-actor --example world_share -- [SECONDS] [N ...]`
use std::time::Instant;

use rapier3d::prelude::*;
use tgpo_actor::sim::robot::RobotModel;
use tgpo_proto::config::Config;

/// A joint as the PD law sees it: its handle and its two bodies.
type Joint = (ImpulseJointHandle, RigidBodyHandle, RigidBodyHandle);

fn world(model: &RobotModel, cfg: &Config, n: usize) -> (PhysicsWorld, Vec<Joint>) {
    let mut w = PhysicsWorld::new();
    let mut joints = Vec::new();
    w.gravity = Vector::new(0.0, 0.0, -cfg.sim.gravity);
    w.integration_parameters.dt = cfg.sim.dt;
    w.integration_parameters.num_solver_iterations = cfg.sim.solver_iterations;
    w.integration_parameters.num_internal_pgs_iterations = cfg.sim.pgs_iterations;
    let (ground, robot) = (Group::GROUP_1, Group::GROUP_2);
    w.colliders.insert(
        ColliderBuilder::cuboid(50.0, 50.0, 0.5)
            .translation(Vector::new(0.0, 0.0, -0.5))
            .friction(cfg.sim.friction)
            .collision_groups(InteractionGroups::new(ground, robot, InteractionTestMode::And)),
    );
    for i in 0..n {
        let mut r = model.template().clone();
        // Legs straight (every joint at 0): the feet 0.5 m below the trunk; 8 to a row, 1.5 m apart.
        let at = Vector::new((i / 8) as Real * 1.5, (i % 8) as Real * 1.5, 0.52);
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
        joints.extend(h.joints.iter().map(|j| (j.joint, j.link1, j.link2)));
    }
    (w, joints)
}

/// τ = K_p (0 − q) − K_d q̇ about each joint's axis (its frames' x axis), equal and opposite on
/// its two bodies.
fn hold(w: &mut PhysicsWorld, joints: &[Joint]) {
    for (_, b) in w.bodies.iter_mut() {
        b.reset_torques(false);
    }
    for (h, b1, b2) in joints {
        let Some(j) = w.impulse_joints.get(*h) else { continue };
        let (f1, f2) = (j.data.local_frame1.rotation, j.data.local_frame2.rotation);
        let (r1, r2) = (*w.bodies[*b1].rotation() * f1, *w.bodies[*b2].rotation() * f2);
        let rel = r1.inverse() * r2;
        let q = 2.0 * rel.x.atan2(rel.w);
        let axis = r1 * Vector::X;
        let qd = (w.bodies[*b2].angvel() - w.bodies[*b1].angvel()).dot(axis);
        let torque = axis * (100.0 * -q - 4.0 * qd);
        w.bodies[*b2].add_torque(torque, false);
        w.bodies[*b1].add_torque(-torque, false);
    }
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
        let (mut w, joints) = world(&model, &cfg, n);
        for _ in 0..500 {
            hold(&mut w, &joints);
            w.step();
        }
        let (t0, mut steps) = (Instant::now(), 0u64);
        while t0.elapsed().as_secs_f64() < seconds {
            for _ in 0..100 {
                hold(&mut w, &joints);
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
