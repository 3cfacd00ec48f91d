//! One episode's world (docs/METHOD.md §9): the nominal model, one perturbation set by name
//! (`actor eval --perturb`), or every perturbation drawn from `[perturb]` (randomized training).

use rand::seq::SliceRandom;
use rand::Rng;
use serde::Serialize;

use crate::config::{Config, PerturbConfig};
use crate::sim::world::Physics;

/// Control steps over which a push may come: the first 0.5 s.
const PUSH_WINDOW_S: f32 = 0.5;

/// The values of every perturbation for one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Variation {
    pub friction: f32,
    pub contact_hz: f32,
    pub(crate) contact_damping: f32,
    pub(crate) restitution: f32,
    pub payload_kg: f32,
    pub(crate) payload_x_m: f32,
    pub motor_strength: f32,
    pub latency_steps: usize,
    pub(crate) joint_damping: f32,
    pub(crate) joint_friction: f32,
    pub pose_noise_rad: f32,
    pub height_noise_m: f32,
    pub push_ns: f32,
    /// The push's direction in the ground plane, rad from +x, and its control step.
    pub(crate) push_dir_rad: f32,
    pub(crate) push_step: usize,
}

impl Variation {
    /// The config's own world: nothing perturbed.
    pub fn nominal(cfg: &Config) -> Self {
        let ph = Physics::nominal(&cfg.sim);
        Self {
            friction: ph.friction,
            contact_hz: ph.contact_hz,
            contact_damping: ph.contact_damping,
            restitution: ph.restitution,
            payload_kg: ph.payload_kg,
            payload_x_m: ph.payload_x_m,
            motor_strength: 1.0,
            latency_steps: 0,
            joint_damping: 0.0,
            joint_friction: 0.0,
            pose_noise_rad: cfg.task.reset_joint_noise,
            height_noise_m: cfg.task.reset_height_noise,
            push_ns: 0.0,
            push_dir_rad: 0.0,
            push_step: 0,
        }
    }

    /// Every perturbation drawn uniformly from its `[perturb]` range (latency: a whole number
    /// of steps), and the push's direction and time.
    pub(crate) fn sample(cfg: &Config, rng: &mut impl Rng) -> Self {
        Self::drawn(cfg, rng, |rng, _, [lo, hi]| rng.random_range(lo..=hi))
    }

    /// World `j` of a Latin hypercube over `strata.n` worlds (docs/METHOD.md §9): each
    /// perturbation drawn uniformly within the `strata.of(p, j)`-th of `n` equal parts of its
    /// range, so that over the `n` worlds every part of every range, both ends included, is
    /// visited once.
    pub(crate) fn sample_stratum(cfg: &Config, strata: &Strata, j: usize, rng: &mut impl Rng) -> Self {
        let n = strata.n as f32;
        Self::drawn(cfg, rng, |rng, p, [lo, hi]| {
            lo + (hi - lo) * (strata.of(p, j) as f32 + rng.random::<f32>()) / n
        })
    }

    /// The nominal world with every perturbation `p` of its range `[lo, hi]` (lo < hi) set to
    /// `value(rng, p, range)`, then the push's direction and time.
    fn drawn<R: Rng>(
        cfg: &Config,
        rng: &mut R,
        mut value: impl FnMut(&mut R, usize, [f32; 2]) -> f32,
    ) -> Self {
        let mut v = Self::nominal(cfg);
        for (p, s) in cfg.perturb.specs().into_iter().enumerate() {
            let [lo, hi] = s.range;
            let x = if lo < hi { value(rng, p, s.range) } else { lo };
            let x = if s.name == "latency_steps" { x.round() } else { x };
            v.set(s.name, x).expect("PerturbConfig::NAMES are Variation's fields");
        }
        v.draw_push(cfg, rng);
        v
    }

    /// The nominal world with one perturbation at `value` (the push's direction and time
    /// drawn). An offset needs a mass to offset: `payload_x_m` comes with the top of the
    /// payload range.
    pub fn one(cfg: &Config, name: &str, value: f32, rng: &mut impl Rng) -> Result<Self, String> {
        let mut v = Self::nominal(cfg);
        if name == "payload_x_m" {
            v.payload_kg = cfg.perturb.payload_kg[1];
        }
        v.set(name, value)?;
        v.draw_push(cfg, rng);
        Ok(v)
    }

    fn draw_push(&mut self, cfg: &Config, rng: &mut impl Rng) {
        self.push_dir_rad = rng.random_range(0.0..std::f32::consts::TAU);
        let steps = ((PUSH_WINDOW_S / cfg.sim.control_dt).round() as usize).max(1);
        self.push_step = rng.random_range(0..steps);
    }

    /// Sets one perturbation by its `[perturb]` name.
    pub(crate) fn set(&mut self, name: &str, x: f32) -> Result<(), String> {
        match name {
            "friction" => self.friction = x,
            "contact_hz" => self.contact_hz = x,
            "contact_damping" => self.contact_damping = x,
            "restitution" => self.restitution = x,
            "payload_kg" => self.payload_kg = x,
            "payload_x_m" => self.payload_x_m = x,
            "motor_strength" => self.motor_strength = x,
            "latency_steps" => self.latency_steps = x.round().max(0.0) as usize,
            "joint_damping" => self.joint_damping = x,
            "joint_friction" => self.joint_friction = x,
            "pose_noise_rad" => self.pose_noise_rad = x,
            "height_noise_m" => self.height_noise_m = x,
            "push_ns" => self.push_ns = x,
            _ => {
                return Err(format!(
                    "unknown perturbation `{name}` (known: {})",
                    PerturbConfig::NAMES.join(", ")
                ))
            }
        }
        Ok(())
    }

    /// The world's contact and mass parameters.
    pub(crate) fn physics(&self) -> Physics {
        Physics {
            friction: self.friction,
            restitution: self.restitution,
            contact_hz: self.contact_hz,
            contact_damping: self.contact_damping,
            payload_kg: self.payload_kg,
            payload_x_m: self.payload_x_m,
        }
    }
}

/// Which of `n` equal parts of each perturbation's range each of `n` worlds draws from: one
/// permutation of 0..n per perturbation (a Latin hypercube, docs/METHOD.md §9).
pub(crate) struct Strata {
    n: usize,
    perms: Vec<Vec<usize>>,
}

impl Strata {
    pub(crate) fn new(n: usize, rng: &mut impl Rng) -> Self {
        let perms = PerturbConfig::NAMES
            .iter()
            .map(|_| {
                let mut p: Vec<usize> = (0..n).collect();
                p.shuffle(rng);
                p
            })
            .collect();
        Self { n, perms }
    }

    /// The part of perturbation `p`'s range that world `j` draws from.
    fn of(&self, p: usize, j: usize) -> usize {
        self.perms[p][j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn stratified_worlds_visit_every_tenth_of_every_range_once() {
        let cfg = Config::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let strata = Strata::new(10, &mut rng);
        let worlds: Vec<Variation> =
            (0..10).map(|j| Variation::sample_stratum(&cfg, &strata, j, &mut rng)).collect();
        let [lo, hi] = cfg.perturb.contact_hz;
        let mut parts: Vec<usize> =
            worlds.iter().map(|w| ((w.contact_hz - lo) / (hi - lo) * 10.0).floor() as usize).collect();
        parts.sort();
        assert_eq!(parts, (0..10).collect::<Vec<_>>(), "one world in each tenth of contact_hz");
        // The softest ground of the range is among them, as is the weakest motor.
        assert!(worlds.iter().any(|w| w.contact_hz < lo + 0.1 * (hi - lo)));
        let [m_lo, m_hi] = cfg.perturb.motor_strength;
        assert!(worlds.iter().any(|w| w.motor_strength < m_lo + 0.1 * (m_hi - m_lo)));
    }
}
