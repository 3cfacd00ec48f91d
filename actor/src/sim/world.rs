//! The rapier3d world: flat ground, gravity and the robot on impulse joints (docs/METHOD.md §1).
//!
//! Joints are impulse joints between one rigid body per moving link: ~5× faster than rapier's
//! multibody joints on this robot (docs/METHOD.md §1), at the price of a
//! few millimetres of anchor drift under impacts, which `Sim::max_anchor_error` measures.
//! Joint angles and rates are read from the bodies' relative poses; joint torques are applied as
//! equal and opposite torques on the two bodies, so the same code would drive multibody joints.

use rapier3d::math::{Pose, Real, Rotation, Vector};
use rapier3d::prelude::*;

use crate::config::SimConfig;
use crate::sim::robot::{JointSpec, Leg, RobotModel};

/// Collision group of the ground; robot colliders only meet the ground (no self-contacts).
const GROUND_GROUP: Group = Group::GROUP_1;
const ROBOT_GROUP: Group = Group::GROUP_2;
/// A non-foot collider closer to the ground than this counts as touching it, m.
pub(crate) const TOUCH_DISTANCE: Real = 1e-3;

/// The contact and mass parameters of one world: the nominal model (`Physics::nominal`) or an
/// episode's perturbation of it (`crate::sim::variation`, docs/METHOD.md §9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Physics {
    /// Coulomb friction of ground and robot (rapier averages the two; both get this).
    pub(crate) friction: Real,
    pub(crate) restitution: Real,
    /// The ground contact's spring: natural frequency, Hz, and damping ratio.
    pub(crate) contact_hz: Real,
    pub(crate) contact_damping: Real,
    /// Extra mass on the trunk, kg, at this x offset from the trunk's COM, m.
    pub(crate) payload_kg: Real,
    pub(crate) payload_x_m: Real,
}

impl Physics {
    /// The config's world: `sim.friction`, no restitution, rapier's default contacts, no payload.
    pub(crate) fn nominal(cfg: &SimConfig) -> Self {
        let p = IntegrationParameters::default();
        Self {
            friction: cfg.friction,
            restitution: 0.0,
            contact_hz: p.static_contact_softness.natural_frequency,
            contact_damping: p.static_contact_softness.damping_ratio,
            payload_kg: 0.0,
            payload_x_m: 0.0,
        }
    }
}

/// Position and rate of one joint.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointState {
    pub q: Real,
    pub qd: Real,
}

/// Initial configuration: the trunk's pose and every joint's angle (`[leg][hip, thigh, calf]`).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotPose {
    pub trunk: Pose,
    pub q: [[Real; 3]; 4],
}

#[derive(Debug, Clone)]
struct LegHandles {
    /// Bodies of trunk (parent of the hip), hip, thigh, calf.
    bodies: [RigidBodyHandle; 4],
    foot: ColliderHandle,
    foot_radius: Real,
}

/// A collider's shape as drawn: the robot description's boxes, cylinders and spheres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolidShape {
    Cuboid {
        half: [Real; 3],
    },
    /// Along the collider's local y axis (rapier's cylinder axis).
    Cylinder {
        half_height: Real,
        radius: Real,
    },
    Ball {
        radius: Real,
    },
}

/// One recorded control step of a jump: every collider and the acting phase (what
/// `actor eval --gif` and the dashboard's player draw).
#[derive(Debug, Clone)]
pub struct Moment {
    pub(crate) solids: Vec<Solid>,
    /// The acting phase; `None` once the episode is over.
    pub(crate) phase: Option<tgpo_proto::spaces::Phase>,
}

/// One robot collider where it is now.
#[derive(Debug, Clone, Copy)]
pub struct Solid {
    pub shape: SolidShape,
    pub pose: Pose,
    pub trunk: bool,
    pub foot: bool,
}

/// One simulated robot on flat ground.
pub struct Sim {
    world: PhysicsWorld,
    ground: ColliderHandle,
    trunk: RigidBodyHandle,
    legs: [LegHandles; 4],
    joints: [[JointSpec; 3]; 4],
    joint_handles: Vec<(ImpulseJointHandle, RigidBodyHandle, RigidBodyHandle)>,
    dt: Real,
}

impl Sim {
    /// Builds a new world of the nominal model with the robot placed at `pose`, at rest.
    pub fn new(model: &RobotModel, cfg: &SimConfig, pose: &RobotPose) -> Self {
        Self::with_physics(model, cfg, pose, &Physics::nominal(cfg))
    }

    /// Builds a new world with the given contact and mass parameters.
    pub(crate) fn with_physics(model: &RobotModel, cfg: &SimConfig, pose: &RobotPose, ph: &Physics) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -cfg.gravity);
        let ip = &mut world.integration_parameters;
        ip.dt = cfg.dt;
        ip.num_solver_iterations = cfg.solver_iterations;
        ip.num_internal_pgs_iterations = cfg.pgs_iterations;
        // The ground is a fixed collider: its contacts use the static softness.
        ip.static_contact_softness = SpringCoefficients::new(ph.contact_hz, ph.contact_damping);

        let ground = world.colliders.insert(
            ColliderBuilder::cuboid(50.0, 50.0, 0.5)
                .translation(Vector::new(0.0, 0.0, -0.5))
                .friction(ph.friction)
                .restitution(ph.restitution)
                .collision_groups(InteractionGroups::new(
                    GROUND_GROUP,
                    ROBOT_GROUP,
                    InteractionTestMode::And,
                )),
        );

        let mut robot = model.template.clone();
        place_links(model, &mut robot, pose);
        for link in &mut robot.links {
            for c in &mut link.colliders {
                c.collider.set_friction(ph.friction);
                c.collider.set_restitution(ph.restitution);
                c.collider.set_collision_groups(InteractionGroups::new(
                    ROBOT_GROUP,
                    GROUND_GROUP,
                    InteractionTestMode::And,
                ));
            }
        }
        let handles = robot.insert_using_impulse_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.impulse_joints,
        );
        let trunk = handles.links[model.trunk_link].body;
        if ph.payload_kg > 0.0 {
            // The trunk's mass is the URDF's inertial (the body's additional mass properties,
            // `RobotModel::load`); a point mass (a 1 cm ball's inertia) is added to it on the
            // trunk's x axis, offset from its COM.
            let body = &mut world.bodies[trunk];
            let urdf = match body.mass_properties().additional_local_mprops.as_deref() {
                Some(RigidBodyAdditionalMassProps::MassProps(m)) => *m,
                _ => unreachable!("RobotModel::load gives every link its URDF mass properties"),
            };
            let at = urdf.local_com + Vector::new(ph.payload_x_m, 0.0, 0.0);
            let inertia = 0.4 * ph.payload_kg * 0.01 * 0.01;
            let payload = MassProperties::new(at, ph.payload_kg, AngVector::splat(inertia));
            body.set_additional_mass_properties(urdf + payload, true);
        }
        let legs = model.legs.clone().map(|leg| LegHandles {
            bodies: [
                trunk,
                handles.links[leg.links[0]].body,
                handles.links[leg.links[1]].body,
                handles.links[leg.links[2]].body,
            ],
            foot: handles.links[leg.links[2]].colliders[leg.foot_collider].handle,
            foot_radius: leg.foot_radius,
        });
        let joint_handles = handles.joints.iter().map(|j| (j.joint, j.link1, j.link2)).collect();
        Self {
            world,
            ground,
            trunk,
            legs,
            joints: model.legs.clone().map(|l| l.joints),
            joint_handles,
            dt: cfg.dt,
        }
    }

    /// Total mass of all bodies in the world, kg, as the physics engine sees it (rapier fills
    /// in mass properties at the first step).
    pub fn total_mass(&self) -> Real {
        self.world.bodies.iter().map(|(_, b)| b.mass()).sum()
    }

    /// Angle and rate of every joint, `[leg][hip, thigh, calf]`.
    pub fn joint_states(&self) -> [[JointState; 3]; 4] {
        std::array::from_fn(|l| {
            std::array::from_fn(|k| {
                let parent = &self.world.bodies[self.legs[l].bodies[k]];
                let child = &self.world.bodies[self.legs[l].bodies[k + 1]];
                let spec = &self.joints[l][k];
                let rel = parent.rotation().inverse() * *child.rotation();
                // Twist of the relative rotation about the joint axis.
                let s = Vector::new(rel.x, rel.y, rel.z).dot(spec.axis);
                let q = spec.wrap(2.0 * s.atan2(rel.w));
                let axis_world = *parent.rotation() * spec.axis;
                let qd = (child.angvel() - parent.angvel()).dot(axis_world);
                JointState { q, qd }
            })
        })
    }

    /// Sets the joint torques for the next physics step, `[leg][hip, thigh, calf]`, N·m.
    pub fn set_joint_torques(&mut self, tau: &[[Real; 3]; 4]) {
        for (_, body) in self.world.bodies.iter_mut() {
            body.reset_torques(false);
        }
        for ((leg, joints), leg_tau) in self.legs.iter().zip(&self.joints).zip(tau) {
            for (k, (joint, t)) in joints.iter().zip(leg_tau).enumerate() {
                let (parent, child) = (leg.bodies[k], leg.bodies[k + 1]);
                let torque = (*self.world.bodies[parent].rotation() * joint.axis) * *t;
                self.world.bodies[child].add_torque(torque, false);
                self.world.bodies[parent].add_torque(-torque, false);
            }
        }
    }

    /// One physics step of `dt`.
    pub fn step(&mut self) {
        self.world.step();
    }

    /// World position of the trunk's centre of mass.
    pub fn trunk_com(&self) -> Vector {
        self.world.bodies[self.trunk].center_of_mass()
    }

    /// Linear velocity of the trunk's centre of mass.
    pub fn trunk_velocity(&self) -> Vector {
        self.world.bodies[self.trunk].linvel()
    }

    /// Trunk pitch, rad, positive nose up: the elevation of the trunk's forward axis.
    pub(crate) fn pitch(&self) -> Real {
        let f = *self.world.bodies[self.trunk].rotation() * Vector::X;
        f.z.atan2((f.x * f.x + f.y * f.y).sqrt())
    }

    /// Forward linear momentum of the whole robot, kg·m/s.
    pub fn robot_momentum_x(&self) -> Real {
        self.world.bodies.iter().map(|(_, b)| b.mass() * b.linvel().x).sum()
    }

    /// Ground reaction force on each foot, N, world frame: normal plus friction.
    ///
    /// rapier splits a step into `num_solver_iterations` substeps. The normal impulse it stores
    /// is summed over them (force = impulse / dt); the friction impulse it stores is the last
    /// substep's (force = impulse / (dt / substeps)), and is applied with the opposite sign
    /// convention. `tests/physics.rs` checks both against gravity and a known push.
    pub fn foot_forces(&self) -> [Vector; 4] {
        let substep_dt = self.dt / self.world.integration_parameters.num_solver_iterations as Real;
        std::array::from_fn(|l| {
            let foot = self.legs[l].foot;
            let Some(pair) = self.world.narrow_phase.contact_pair(self.ground, foot) else {
                return Vector::ZERO;
            };
            let (mut normal, mut friction) = (Vector::ZERO, Vector::ZERO);
            for m in pair.manifolds() {
                for p in &m.points {
                    normal += m.data.normal * p.data.impulse;
                    friction += p.data.warmstart_tangent_world;
                }
            }
            // The normal points from collider1 to collider2.
            let sign = if pair.collider2 == foot { 1.0 } else { -1.0 };
            normal * (sign / self.dt) - friction * (sign / substep_dt)
        })
    }

    /// The first body part other than the four feet that touches the ground, by name
    /// (`trunk`, `FR_hip`, `FR_thigh`, `FR_calf`, …): a contact point closer than
    /// `TOUCH_DISTANCE` or carrying load (speculative contacts further away do not count).
    ///
    /// The calf's box runs to its foot sphere's centre, so its end lies inside the sphere; a
    /// calf contact point inside its own foot's sphere is the foot's (docs/METHOD.md §5). On
    /// stiff ground no such point reaches the ground (the box is 1.6 cm thick, the sphere's
    /// radius 2.65 cm); on soft ground, where the feet sink, it does.
    pub fn non_foot_ground_contact(&self) -> Option<String> {
        let feet = self.legs.each_ref().map(|l| l.foot);
        let other = self.world.narrow_phase.contact_pairs_with(self.ground).find_map(|pair| {
            let (other, first) =
                if pair.collider1 == self.ground { (pair.collider2, false) } else { (pair.collider1, true) };
            if feet.contains(&other) {
                return None;
            }
            let foot = self.own_foot(other);
            let touches = pair.manifolds().iter().any(|m| {
                m.points.iter().any(|p| {
                    let point = self.world.colliders[other].position().transform_point(if first {
                        p.local_p1
                    } else {
                        p.local_p2
                    });
                    let in_foot = foot.is_some_and(|(centre, r)| (point - centre).length() <= r);
                    (p.dist <= TOUCH_DISTANCE || p.data.impulse > 0.0) && !in_foot
                })
            });
            touches.then_some(other)
        })?;
        let body = self.world.colliders.get(other).and_then(|c| c.parent());
        Some(self.part_name(body))
    }

    /// The centre and radius of the foot at the end of the calf that `collider` belongs to,
    /// if it is a calf's.
    fn own_foot(&self, collider: ColliderHandle) -> Option<(Vector, Real)> {
        let body = self.world.colliders.get(collider)?.parent()?;
        let leg = self.legs.iter().find(|l| l.bodies[3] == body)?;
        Some((self.world.colliders[leg.foot].position().translation, leg.foot_radius))
    }

    /// The robot's colliders and their poses (drawing: `actor eval --gif`).
    pub fn solids(&self) -> Vec<Solid> {
        let feet = self.legs.each_ref().map(|l| l.foot);
        self.world
            .colliders
            .iter()
            .filter(|(h, _)| *h != self.ground)
            .filter_map(|(h, c)| {
                let s = c.shape();
                let shape = if let Some(b) = s.as_cuboid() {
                    SolidShape::Cuboid { half: [b.half_extents.x, b.half_extents.y, b.half_extents.z] }
                } else if let Some(b) = s.as_cylinder() {
                    SolidShape::Cylinder { half_height: b.half_height, radius: b.radius }
                } else if let Some(b) = s.as_ball() {
                    SolidShape::Ball { radius: b.radius }
                } else {
                    return None;
                };
                Some(Solid {
                    shape,
                    pose: *c.position(),
                    trunk: c.parent() == Some(self.trunk),
                    foot: feet.contains(&h),
                })
            })
            .collect()
    }

    /// The name of a robot body: `trunk` or `<leg>_<hip|thigh|calf>`.
    fn part_name(&self, body: Option<RigidBodyHandle>) -> String {
        for (leg, handles) in Leg::ALL.iter().zip(&self.legs) {
            if let Some(k) = handles.bodies[1..].iter().position(|b| Some(*b) == body) {
                return format!("{}_{}", leg.name(), ["hip", "thigh", "calf"][k]);
            }
        }
        "trunk".to_string()
    }

    /// World position of a leg's joint (`k`: 0 hip, 1 thigh, 2 calf/knee).
    pub(crate) fn joint_position(&self, leg: Leg, k: usize) -> Vector {
        let l = leg_index(leg);
        let parent = &self.world.bodies[self.legs[l].bodies[k]];
        parent.position().transform_point(self.joints[l][k].origin)
    }

    /// World position of each foot sphere's centre.
    pub fn foot_positions(&self) -> [Vector; 4] {
        std::array::from_fn(|l| self.world.colliders[self.legs[l].foot].position().translation)
    }

    /// How far the deepest foot sphere reaches below the ground's surface, m, 0 when none
    /// does: the contact model's penetration, deeper on softer ground (`perturb.contact_hz`).
    pub fn foot_sink(&self) -> Real {
        self.legs
            .iter()
            .map(|l| l.foot_radius - self.world.colliders[l.foot].position().translation.z)
            .fold(0.0, Real::max)
    }

    /// Largest distance between the two bodies' copies of a joint anchor, m: the impulse
    /// joints' constraint error.
    pub fn max_anchor_error(&self) -> Real {
        self.joint_handles
            .iter()
            .map(|(h, b1, b2)| {
                let j = &self.world.impulse_joints.get(*h).expect("joint handles are kept").data;
                let a1 = self.world.bodies[*b1].position().transform_point(j.local_frame1.translation);
                let a2 = self.world.bodies[*b2].position().transform_point(j.local_frame2.translation);
                (a1 - a2).length()
            })
            .fold(0.0, Real::max)
    }

    /// An impulse on the trunk's centre of mass, N·s (a push).
    pub fn push_trunk(&mut self, impulse: Vector) {
        self.world.bodies[self.trunk].apply_impulse(impulse, true);
    }

    /// Applies an external force to the trunk's centre of mass for the next steps (tests).
    pub fn set_trunk_force(&mut self, force: Vector) {
        let b = &mut self.world.bodies[self.trunk];
        b.reset_forces(false);
        b.add_force(force, true);
    }
}

pub(crate) fn leg_index(leg: Leg) -> usize {
    Leg::ALL.iter().position(|l| *l == leg).expect("Leg::ALL lists every leg")
}

/// Link poses from the trunk pose and the joint angles (forward kinematics).
pub(crate) fn link_poses(model: &RobotModel, pose: &RobotPose) -> [[Pose; 3]; 4] {
    std::array::from_fn(|l| {
        let spec = &model.legs[l];
        let mut parent = pose.trunk;
        std::array::from_fn(|k| {
            let j = &spec.joints[k];
            let child = parent
                * Pose::from_translation(j.origin)
                * Pose::from_rotation(Rotation::from_axis_angle(j.axis, pose.q[l][k]));
            parent = child;
            child
        })
    })
}

/// Lowest point of the feet, relative to the trunk frame origin's height, for a level trunk at
/// z = 0 with joint angles `q`: the trunk height that puts the feet on the ground is minus this.
pub(crate) fn foot_bottom(model: &RobotModel, q: &[[Real; 3]; 4]) -> Real {
    let pose = RobotPose { trunk: Pose::IDENTITY, q: *q };
    let links = link_poses(model, &pose);
    (0..4)
        .map(|l| {
            let leg = &model.legs[l];
            links[l][2].transform_point(leg.foot_offset).z - leg.foot_radius
        })
        .fold(Real::INFINITY, Real::min)
}

fn place_links(model: &RobotModel, robot: &mut rapier3d_urdf::UrdfRobot, pose: &RobotPose) {
    let links = link_poses(model, pose);
    robot.links[model.trunk_link].body.set_position(pose.trunk, false);
    for (leg, poses) in model.legs.iter().zip(links) {
        for (link, pose) in leg.links.iter().zip(poses) {
            robot.links[*link].body.set_position(pose, false);
        }
    }
}
