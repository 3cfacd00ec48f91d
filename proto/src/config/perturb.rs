//! `[perturb]`: how an episode's world may differ from the nominal model (docs/METHOD.md §9),
//! for randomized training and for `actor eval --perturb`.

use serde::{Deserialize, Serialize};

use super::{in_range, Config, Invalid};

/// A closed range `[lo, hi]` of one perturbation.
pub type Range = [f32; 2];

/// Each perturbation's range. The nominal model is the value the rest of the config gives
/// (`sim.friction`, the actuator's gains, …) or 0 for what it does not have (a payload, a push);
/// each range's documented default spans what a real Aliengo or another simulator may show.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerturbConfig {
    /// **[reading]** Draw every perturbation uniformly from its range in each training episode
    /// (domain randomization), seeded by the episode. Default true (docs/METHOD.md §9: with it,
    /// the kept policies land under every perturbation); false: training sees the nominal model.
    /// Evaluations and `actor bench` stay on the nominal model.
    pub train: bool,
    /// Coulomb friction of ground and robot. Default [0.4, 1.2] (nominal `sim.friction` 0.8).
    pub friction: Range,
    /// Stiffness of the ground contact: the natural frequency of rapier's contact spring, Hz.
    /// Default [8, 60] (60 = rapier's default for contacts with a fixed body: stiff, the feet
    /// sink 2.3 mm standing; at 8 Hz they sink 4.0 cm standing, more under a landing).
    /// (rapier 0.36's allowed penetration is no deadzone, so there is no such perturbation:
    /// 2 cm of it left the standing sink unchanged.)
    pub contact_hz: Range,
    /// Damping ratio of that contact spring. Default [1, 10] (10 = rapier's default).
    pub contact_damping: Range,
    /// Restitution of ground and robot. Default [0, 0.3] (nominal 0).
    pub restitution: Range,
    /// Extra mass on the trunk, kg. Default [0, 3] (nominal 0; the trunk is 9.04 kg).
    pub payload_kg: Range,
    /// Where that mass sits along the trunk's x axis from its COM, m. Default [−0.1, 0.1].
    pub payload_x_m: Range,
    /// Motor strength: τ_max and K_p (both groups and the hips) scaled by this. Default
    /// [0.8, 1.1] (nominal 1).
    pub motor_strength: Range,
    /// Actuation latency, whole control steps: the command acted on is this many steps old.
    /// Default [0, 2] (nominal 0).
    pub latency_steps: Range,
    /// Viscous joint damping, N·m·s/rad, every joint. Default [0, 0.5] (nominal 0).
    pub joint_damping: Range,
    /// Coulomb joint friction, N·m, every joint. Default [0, 0.5] (nominal 0).
    pub joint_friction: Range,
    /// Joint-angle noise of the reset pose, rad (uniform ±). Default [0.03, 0.1] (nominal
    /// `task.reset_joint_noise` 0.03).
    pub pose_noise_rad: Range,
    /// Height noise of the reset pose, m (uniform in [0, this]). Default [0.005, 0.02]
    /// (nominal `task.reset_height_noise` 0.005).
    pub height_noise_m: Range,
    /// A horizontal push on the trunk, N·s, in a random direction at a random time of the
    /// first 0.5 s. Default [0, 5] (nominal 0; 5 N·s changes the robot's speed by ~0.2 m/s).
    pub push_ns: Range,
}

impl Default for PerturbConfig {
    fn default() -> Self {
        Self {
            train: true,
            friction: [0.4, 1.2],
            contact_hz: [8.0, 60.0],
            contact_damping: [1.0, 10.0],
            restitution: [0.0, 0.3],
            payload_kg: [0.0, 3.0],
            payload_x_m: [-0.1, 0.1],
            motor_strength: [0.8, 1.1],
            latency_steps: [0.0, 2.0],
            joint_damping: [0.0, 0.5],
            joint_friction: [0.0, 0.5],
            pose_noise_rad: [0.03, 0.1],
            height_noise_m: [0.005, 0.02],
            push_ns: [0.0, 5.0],
        }
    }
}

/// One perturbation by name: its key, the range and the allowed bounds.
pub struct PerturbSpec {
    pub name: &'static str,
    pub range: Range,
    pub bounds: [f64; 2],
}

impl PerturbConfig {
    /// Every perturbation's name, in the order of [`Self::specs`].
    pub const NAMES: [&'static str; 13] = [
        "friction",
        "contact_hz",
        "contact_damping",
        "restitution",
        "payload_kg",
        "payload_x_m",
        "motor_strength",
        "latency_steps",
        "joint_damping",
        "joint_friction",
        "pose_noise_rad",
        "height_noise_m",
        "push_ns",
    ];

    /// Every perturbation with its range and the bounds a range must lie in.
    pub fn specs(&self) -> [PerturbSpec; 13] {
        let b = [
            (self.friction, [0.0, 3.0]),
            (self.contact_hz, [1.0, 1000.0]),
            (self.contact_damping, [0.0, 100.0]),
            (self.restitution, [0.0, 1.0]),
            (self.payload_kg, [0.0, 20.0]),
            (self.payload_x_m, [-0.3, 0.3]),
            (self.motor_strength, [0.1, 2.0]),
            (self.latency_steps, [0.0, 10.0]),
            (self.joint_damping, [0.0, 10.0]),
            (self.joint_friction, [0.0, 10.0]),
            (self.pose_noise_rad, [0.0, 0.5]),
            (self.height_noise_m, [0.0, 0.1]),
            (self.push_ns, [0.0, 100.0]),
        ];
        std::array::from_fn(|i| PerturbSpec { name: Self::NAMES[i], range: b[i].0, bounds: b[i].1 })
    }
}

/// `[perturb]`'s checks: each range ordered and within its bounds.
pub(super) fn validate(c: &Config) -> Result<(), Invalid> {
    for s in c.perturb.specs() {
        let key = format!("perturb.{}", s.name);
        let [lo, hi] = s.range;
        in_range(&key, lo, s.bounds[0], s.bounds[1])?;
        in_range(&key, hi, s.bounds[0], s.bounds[1])?;
        if lo > hi {
            return Err(Invalid::new(&key, format!("[{lo}, {hi}] is not a range (low ≤ high)")));
        }
    }
    Ok(())
}
