//! The robot description: `assets/aliengo.urdf` loaded with rapier3d-urdf and checked for the
//! links, joints and feet the environment needs (docs/METHOD.md §1).

use std::path::Path;

use rapier3d::math::{Real, Vector};
use rapier3d::prelude::*;
use rapier3d_urdf::{urdf_rs, UrdfLoaderOptions, UrdfRobot};

use crate::error::RobotError;

/// The four legs, in the Unitree order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Leg {
    FR,
    FL,
    RR,
    RL,
}

impl Leg {
    pub(crate) const ALL: [Leg; 4] = [Leg::FR, Leg::FL, Leg::RR, Leg::RL];

    pub(crate) fn name(self) -> &'static str {
        match self {
            Leg::FR => "FR",
            Leg::FL => "FL",
            Leg::RR => "RR",
            Leg::RL => "RL",
        }
    }

    pub(crate) fn is_fore(self) -> bool {
        matches!(self, Leg::FR | Leg::FL)
    }
}

/// The three joints of a leg, in kinematic order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum JointKind {
    Hip,
    Thigh,
    Calf,
}

impl JointKind {
    pub(crate) const ALL: [JointKind; 3] = [JointKind::Hip, JointKind::Thigh, JointKind::Calf];

    fn suffix(self) -> &'static str {
        match self {
            JointKind::Hip => "hip",
            JointKind::Thigh => "thigh",
            JointKind::Calf => "calf",
        }
    }
}

/// One revolute joint: where it sits, about which axis it turns, and its Table 1 limits.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpec {
    pub(crate) name: String,
    /// Joint origin in the parent link's frame (URDF `<origin xyz>`; every `rpy` is 0).
    pub(crate) origin: Vector,
    /// Unit rotation axis, in the parent's (and, at q = 0, the child's) frame.
    pub(crate) axis: Vector,
    pub lower: Real,
    pub upper: Real,
    /// τ_max, N·m.
    pub effort: Real,
    /// q̇_max, rad/s.
    pub velocity: Real,
}

impl JointSpec {
    /// Wraps an angle into [mid − π, mid + π) around the middle of the limits, so that the
    /// thigh's full-turn range −120°..240° reads continuously.
    pub(crate) fn wrap(&self, q: Real) -> Real {
        let mid = 0.5 * (self.lower + self.upper);
        let two_pi = std::f32::consts::TAU;
        (q - (mid - std::f32::consts::PI)).rem_euclid(two_pi) + mid - std::f32::consts::PI
    }
}

/// One leg's links (indices into the loaded robot) and joints.
#[derive(Debug, Clone)]
pub struct LegSpec {
    pub(crate) leg: Leg,
    /// Link indices of hip, thigh and calf in the loaded robot.
    pub(crate) links: [usize; 3],
    pub joints: [JointSpec; 3],
    /// Index of the foot sphere among the calf link's colliders.
    pub(crate) foot_collider: usize,
    /// Foot sphere centre in the calf frame, and its radius.
    pub(crate) foot_offset: Vector,
    pub foot_radius: Real,
}

/// The loaded description: a rapier template cloned into every new world, plus what the
/// environment reads from it.
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub(crate) template: UrdfRobot,
    pub(crate) trunk_link: usize,
    pub legs: [LegSpec; 4],
    /// Sum of all link masses, kg.
    pub total_mass: Real,
}

impl RobotModel {
    /// The robot as rapier bodies, colliders and joints, before it is placed in a world.
    pub fn template(&self) -> &UrdfRobot {
        &self.template
    }

    /// Loads and checks a URDF file. Errors name the file and the offending element.
    pub fn load(file: &Path) -> Result<Self, RobotError> {
        let text = std::fs::read_to_string(file)
            .map_err(|e| RobotError::Io { file: file.to_path_buf(), source: e })?;
        Self::from_urdf_str(&text, file)
    }

    /// Parses URDF text; `file` names the source in errors and anchors relative mesh paths.
    pub fn from_urdf_str(text: &str, file: &Path) -> Result<Self, RobotError> {
        let malformed = |message: String| RobotError::Malformed { file: file.to_path_buf(), message };
        let robot: urdf_rs::Robot = urdf_rs::read_from_string(text).map_err(|e| malformed(e.to_string()))?;
        let options = UrdfLoaderOptions {
            // Every link carries its own mass properties (fixed links are merged in the file).
            apply_imported_mass_props: true,
            // The trunk is the root: keep every link even if it has no shape (pitfall 2).
            squeeze_empty_fixed_links: false,
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..UrdfLoaderOptions::default()
        };
        let mesh_dir = file.parent().unwrap_or(Path::new("."));
        let (mut template, robot) = UrdfRobot::from_str(text, options, mesh_dir)
            .map_err(|e| malformed(e.to_string()))
            .map(|(t, _)| (t, robot))?;

        let check = Check { file, robot: &robot, template: &template };
        let trunk_link = check.link_index("trunk")?;
        check.masses()?;
        let mut legs = Vec::with_capacity(4);
        for leg in Leg::ALL {
            legs.push(check.leg(leg)?);
        }
        drop_full_turn_limits(&mut template);

        let total_mass = robot.links.iter().map(|l| l.inertial.mass.value as Real).sum();
        let legs: [LegSpec; 4] = legs.try_into().expect("four legs were pushed");
        Ok(Self { template, trunk_link, legs, total_mass })
    }
}

/// The checks of a loaded description against what the environment needs; errors name `file`
/// and the offending element.
struct Check<'a> {
    file: &'a Path,
    robot: &'a urdf_rs::Robot,
    template: &'a UrdfRobot,
}

impl Check<'_> {
    fn element(&self, element: String, message: &str) -> RobotError {
        RobotError::Element { file: self.file.to_path_buf(), element, message: message.to_string() }
    }

    /// The index of the link `name` in the loaded robot.
    fn link_index(&self, name: &str) -> Result<usize, RobotError> {
        self.template
            .links
            .iter()
            .position(|l| self.robot.links[l.urdf_link_index].name == name)
            .ok_or_else(|| self.element(format!("link `{name}`"), "missing"))
    }

    /// Every link has a positive, finite mass.
    fn masses(&self) -> Result<(), RobotError> {
        for link in &self.robot.links {
            if !(link.inertial.mass.value > 0.0 && link.inertial.mass.value.is_finite()) {
                return Err(self.element(
                    format!("link `{}` <inertial><mass>", link.name),
                    "every link needs a positive mass (a massless body freezes the robot)",
                ));
            }
        }
        Ok(())
    }

    /// One leg: its three links and joints, and the foot sphere on its calf.
    fn leg(&self, leg: Leg) -> Result<LegSpec, RobotError> {
        let mut links = [0; 3];
        let mut joints = Vec::with_capacity(3);
        for (k, kind) in JointKind::ALL.iter().enumerate() {
            let link_name = format!("{}_{}", leg.name(), kind.suffix());
            links[k] = self.link_index(&link_name)?;
            joints.push(self.joint(leg, k, &link_name)?);
        }
        let calf = &self.template.links[links[2]];
        let foot_collider =
            calf.colliders.iter().position(|c| c.collider.shape().as_ball().is_some()).ok_or_else(|| {
                self.element(format!("link `{}_calf`", leg.name()), "needs a <sphere> collision (the foot)")
            })?;
        let foot = &calf.colliders[foot_collider].collider;
        let foot_radius = foot.shape().as_ball().map(|b| b.radius).unwrap_or_default();
        // Not attached yet: the collider's own pose is its pose in the link frame.
        let foot_offset = foot.position_wrt_parent().unwrap_or(foot.position()).translation;
        let joints: [JointSpec; 3] = joints.try_into().expect("three joints were pushed");
        Ok(LegSpec { leg, links, joints, foot_collider, foot_offset, foot_radius })
    }

    /// The `k`-th joint of `leg` (hip, thigh, calf), moving the link `link_name`: revolute,
    /// connecting the leg's chain, unrotated, with sane limits and a unit axis.
    fn joint(&self, leg: Leg, k: usize, link_name: &str) -> Result<JointSpec, RobotError> {
        let joint_name = format!("{}_{}_joint", leg.name(), JointKind::ALL[k].suffix());
        let joint = self
            .robot
            .joints
            .iter()
            .find(|j| j.name == joint_name)
            .ok_or_else(|| self.element(format!("joint `{joint_name}`"), "missing"))?;
        if !matches!(joint.joint_type, urdf_rs::JointType::Revolute) {
            return Err(self.element(format!("joint `{joint_name}`"), "must be revolute"));
        }
        let parent = if k == 0 {
            "trunk".to_string()
        } else {
            format!("{}_{}", leg.name(), JointKind::ALL[k - 1].suffix())
        };
        if joint.parent.link != parent || joint.child.link != link_name {
            return Err(self.element(
                format!("joint `{joint_name}`"),
                &format!("must connect parent `{parent}` to child `{link_name}`"),
            ));
        }
        if joint.origin.rpy.iter().any(|r| *r != 0.0) {
            return Err(self.element(format!("joint `{joint_name}` <origin rpy>"), "must be 0 0 0"));
        }
        let l = &joint.limit;
        if !(l.lower < l.upper
            && l.effort > 0.0
            && l.velocity > 0.0
            && l.effort.is_finite()
            && l.velocity.is_finite())
        {
            return Err(self.element(
                format!("joint `{joint_name}` <limit>"),
                "needs lower < upper and positive effort and velocity",
            ));
        }
        let axis =
            Vector::new(joint.axis.xyz[0] as Real, joint.axis.xyz[1] as Real, joint.axis.xyz[2] as Real);
        if !axis.is_finite() || (axis.length() - 1.0).abs() > 1e-3 {
            return Err(self.element(format!("joint `{joint_name}` <axis>"), "must be a unit vector"));
        }
        let o = &joint.origin.xyz;
        Ok(JointSpec {
            name: joint_name,
            origin: Vector::new(o[0] as Real, o[1] as Real, o[2] as Real),
            axis,
            lower: l.lower as Real,
            upper: l.upper as Real,
            effort: l.effort as Real,
            velocity: l.velocity as Real,
        })
    }
}

/// A full-turn limit (the thigh's −120°..240°) cannot be enforced by rapier's angular limit,
/// which reads angles in (−π, π]: drop it; the action mapping clips q_d instead.
fn drop_full_turn_limits(template: &mut UrdfRobot) {
    for joint in &mut template.joints {
        if let Some(lim) = joint.joint.limits(JointAxis::AngX) {
            if lim.max - lim.min >= std::f32::consts::TAU - 1e-4 {
                joint.joint.limit_axes.remove(JointAxesMask::ANG_X);
            }
        }
    }
}
