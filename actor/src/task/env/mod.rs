//! The two-phase jumping task of Algorithm 1: reset, the take-off and flight-landing phases and
//! their switching rules, rewards (fixed for take-off when the episode ends), episode summaries.
//!
//! - `episode`: what an episode produces: transitions, lift-off and touch-down, the summary.
//! - `phases`: the stage machine, its switching rules and deadlines, the settle window.
//! - `measure`: the physics substeps, the observation, contacts and r_traj's errors.
//! - `finish`: the take-off rewards fixed at the episode's end, and the summary.
//! - `pose`: the stance and reset poses.

mod episode;
mod finish;
mod measure;
mod phases;
mod pose;

use std::collections::VecDeque;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Pose, Vector};

use crate::config::Config;
use crate::sim::actuator::Actuator;
use crate::sim::robot::RobotModel;
use crate::sim::spaces::{Action, ActionMap, Observation};
use crate::sim::variation::Variation;
use crate::sim::world::{foot_bottom, JointState, RobotPose, Sim};
use crate::task::reward::{self, Point, TrajNorm};

pub use episode::{Episode, EpisodeSummary, Failure, LiftOff, StepResult, TouchDown, Transition};
pub use pose::stance_pose;
pub use tgpo_proto::spaces::Phase;
pub(crate) use tgpo_proto::terms::RewardTerms;

use phases::{Stage, StepContext};
use pose::rest_pose;

/// Mixed into the episode seed for its variation's stream.
const VARIATION_SALT: u64 = 0x9e37_79b9_7f4a_7c15;
/// Mixed into the episode seed for its target's stream (docs/METHOD.md §10).
const TARGET_SALT: u64 = 0x2545_f491_4f6c_dd1d;

/// One Aliengo on flat ground performing jump episodes.
pub struct JumpEnv {
    cfg: Config,
    model: Arc<RobotModel>,
    sim: Sim,
    actuator: Actuator,
    amap: ActionMap,
    norm: TrajNorm,
    /// This episode's target p_d and its ballistic lift-off velocity (eq. 11, 12).
    p_d: Point,
    v_d: Point,
    /// The target of every reset when set (`set_target`).
    fixed_target: Option<Point>,
    /// The reset pose: where the stance command comes to rest under the robot's weight.
    rest: RobotPose,
    /// Torques applied in the last physics step, `[leg][hip, thigh, calf]`, and the joint
    /// states they were computed from.
    last_torques: [[f32; 3]; 4],
    last_states: [[JointState; 3]; 4],
    /// This episode's world, and the one every reset uses when set (`set_variation`).
    variation: Variation,
    fixed_variation: Option<Variation>,
    /// Commands not yet acted on (actuation latency, docs/METHOD.md §9).
    pending: VecDeque<Action>,
    eval: bool,
    seed: u64,
    stage: Stage,
    step: usize,
    settle_left: usize,
    settle_ok: bool,
    /// The first reason the settle window's standing test failed.
    fall: Option<Failure>,
    x0: f32,
    obs: Observation,
    lift_off: Option<LiftOff>,
    lift_off_x: f32,
    touch_down: Option<TouchDown>,
    /// Running p_i and the unconditional maxima.
    jump: Point,
    max_height: f32,
    max_forward: f32,
    take_off: Vec<Transition>,
    flight_landing: Vec<Transition>,
    /// p_{i−1} of this environment instance (eq. 23), and the target it was aimed at.
    history: Option<(Point, Point)>,
    finished: Option<Episode>,
}

impl JumpEnv {
    /// A new environment; `eval` adds the settle window and success judgement.
    pub fn new(cfg: &Config, model: Arc<RobotModel>, eval: bool) -> Self {
        let amap = ActionMap::new(&cfg.task, &model);
        let norm = TrajNorm {
            range: std::array::from_fn(|g| amap.upper[g] - amap.lower[g]),
            qd_max: amap.qd_max,
            tau_max: amap.tau_max,
        };
        let p_d = cfg.task.target();
        let v_d = reward::ballistic_velocity(p_d[0], p_d[1], cfg.sim.gravity);
        let rest = rest_pose(cfg, &model);
        let sim = Sim::new(&model, &cfg.sim, &rest);
        let mut env = Self {
            cfg: cfg.clone(),
            actuator: Actuator::new(&cfg.actuator),
            model,
            sim,
            amap,
            norm,
            p_d,
            v_d,
            fixed_target: None,
            rest,
            last_torques: [[0.0; 3]; 4],
            last_states: [[JointState::default(); 3]; 4],
            variation: Variation::nominal(cfg),
            fixed_variation: None,
            pending: VecDeque::new(),
            eval,
            seed: 0,
            stage: Stage::Done,
            step: 0,
            settle_left: 0,
            settle_ok: true,
            fall: None,
            x0: 0.0,
            obs: Observation::default(),
            lift_off: None,
            lift_off_x: 0.0,
            touch_down: None,
            jump: [0.0; 2],
            max_height: 0.0,
            max_forward: 0.0,
            take_off: Vec::new(),
            flight_landing: Vec::new(),
            history: None,
            finished: None,
        };
        env.reset(0);
        env
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    pub fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    /// This episode's world (docs/METHOD.md §9).
    pub fn variation(&self) -> &Variation {
        &self.variation
    }

    /// The world of every following episode: `Some` fixes it (evaluation under one
    /// perturbation), `None` goes back to the config's rule (nominal, or drawn per episode
    /// with `perturb.train` in training).
    pub fn set_variation(&mut self, v: Option<Variation>) {
        self.fixed_variation = v;
    }

    /// This episode's target p_d.
    pub fn target(&self) -> Point {
        self.p_d
    }

    /// The target of every following episode: `Some` fixes it (`actor eval --target`, a grid
    /// cell), `None` goes back to the config's rule (drawn per episode from the ranges under
    /// `task.target_conditioned`, else `task.x_d`, `task.z_d`).
    pub fn set_target(&mut self, p_d: Option<Point>) {
        self.fixed_target = p_d;
    }

    /// The target of the episode of `seed` (docs/METHOD.md §10): fixed, drawn from its own
    /// stream (so that the reset noise stays the seed's), or the config's.
    fn draw_target(&self, seed: u64) -> Point {
        let t = &self.cfg.task;
        match self.fixed_target {
            Some(p) => p,
            None if t.target_conditioned => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ TARGET_SALT);
                let mut draw = |[lo, hi]: [f32; 2]| if hi > lo { rng.random_range(lo..=hi) } else { lo };
                [draw(t.x_d_range), draw(t.z_d_range)]
            }
            None => t.target(),
        }
    }

    /// The phase whose policy acts next, or `None` when the episode is over.
    pub fn phase(&self) -> Option<Phase> {
        match self.stage {
            Stage::TakeOff => Some(Phase::TakeOff),
            Stage::FlightLanding | Stage::Settle => Some(Phase::FlightLanding),
            Stage::Done => None,
        }
    }

    /// Torques of the last physics step, `[leg][hip, thigh, calf]`, N·m, and the joint states
    /// the actuator computed them from.
    pub fn last_torques(&self) -> ([[f32; 3]; 4], [[JointState; 3]; 4]) {
        (self.last_torques, self.last_states)
    }

    pub fn observation(&self) -> Observation {
        self.obs
    }

    /// Starts a new episode from a seeded, slightly randomized stance. The unfinished episode,
    /// if any, is dropped; the λ history is kept.
    pub fn reset(&mut self, seed: u64) -> Observation {
        self.variation = match self.fixed_variation {
            Some(v) => v,
            None if self.cfg.perturb.train && !self.eval => {
                // Its own stream, so that the reset noise below stays the seed's.
                Variation::sample(&self.cfg, &mut ChaCha8Rng::seed_from_u64(seed ^ VARIATION_SALT))
            }
            None => Variation::nominal(&self.cfg),
        };
        let v = self.variation;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut q = self.rest.q;
        if v.pose_noise_rad > 0.0 {
            for leg in q.iter_mut() {
                for x in leg.iter_mut() {
                    *x += rng.random_range(-v.pose_noise_rad..=v.pose_noise_rad);
                }
            }
        }
        let lift = if v.height_noise_m > 0.0 { rng.random_range(0.0..=v.height_noise_m) } else { 0.0 };
        let z = -foot_bottom(&self.model, &q) + lift;
        let pose = RobotPose { trunk: Pose::from_translation(Vector::new(0.0, 0.0, z)), q };
        self.sim = Sim::with_physics(&self.model, &self.cfg.sim, &pose, &v.physics());
        self.actuator.strength = v.motor_strength;
        self.actuator.joint_damping = v.joint_damping;
        self.actuator.joint_friction = v.joint_friction;
        self.pending.clear();
        self.p_d = self.draw_target(seed);
        self.v_d = reward::ballistic_velocity(self.p_d[0], self.p_d[1], self.cfg.sim.gravity);
        let t = &self.cfg.task;
        self.x0 = self.sim.trunk_com().x;
        self.seed = seed;
        self.stage = Stage::TakeOff;
        self.step = 0;
        self.settle_left = 0;
        self.settle_ok = true;
        self.fall = None;
        self.lift_off = None;
        self.touch_down = None;
        self.jump = [0.0; 2];
        self.max_height = self.sim.trunk_com().z - t.z_s;
        self.max_forward = 0.0;
        self.take_off.clear();
        self.flight_landing.clear();
        self.finished = None;
        self.obs = self.observe(&self.sim.foot_forces());
        self.obs
    }

    /// One control step with the policy output `a` in [−1, 1]: the action is held for
    /// `control_dt / dt` physics steps of eq. (1), then the stage's rules (Algorithm 1) decide
    /// the rewards, the phase switch and the end.
    pub fn step(&mut self, a: &[f32; Action::DIM]) -> StepResult {
        let Some(phase) = self.phase() else {
            return StepResult { obs: self.obs, phase: Phase::FlightLanding, done: true };
        };
        let obs_before = self.obs;
        let cmd = if self.stage == Stage::Settle && self.stance_settles() {
            self.amap.stance()
        } else {
            self.amap.from_unit(a)
        };
        // Latency: the command acted on is `latency_steps` old; before there is one, the stance.
        self.pending.push_back(cmd);
        let acted =
            if self.pending.len() > self.variation.latency_steps { self.pending.pop_front() } else { None };
        let acted = acted.unwrap_or_else(|| self.amap.stance());
        let v = self.variation;
        if v.push_ns > 0.0 && self.step == v.push_step && self.stage != Stage::Settle {
            let (s, c) = v.push_dir_rad.sin_cos();
            self.sim.push_trunk(Vector::new(c, s, 0.0) * v.push_ns);
        }
        let tau_mean = self.run_physics(&acted);
        let forces = self.sim.foot_forces();
        self.obs = self.observe(&forces);
        let t = &self.cfg.task;
        let ctx = StepContext {
            obs_before,
            contacts: self.contact_flags(&forces),
            com: self.sim.trunk_com(),
            errors: self.traj_errors(&cmd, &tau_mean),
            last_step: self.step + 1 >= t.max_steps,
            // The take-off phase's own deadline (docs/METHOD.md §6A.5), never later than N.
            take_off_due: self.step + 1 >= t.max_steps || self.step + 1 >= t.take_off_max_steps,
        };
        self.step += 1;
        match self.stage {
            Stage::TakeOff => self.step_take_off(a, &ctx),
            Stage::FlightLanding => self.step_flight_landing(a, &ctx),
            Stage::Settle => self.step_settle(a, &ctx),
            Stage::Done => unreachable!("phase() is None when done"),
        }
        if self.stage == Stage::Done {
            self.finish();
        }
        StepResult { obs: self.obs, phase, done: self.stage == Stage::Done }
    }

    /// The finished episode, once `step` has returned `done`.
    pub fn take_episode(&mut self) -> Option<Episode> {
        self.finished.take()
    }

    /// A transition from `obs` to the current observation.
    fn transition(
        &self,
        phase: Phase,
        obs: Observation,
        a: &[f32; Action::DIM],
        terms: RewardTerms,
        terminal: bool,
        truncated: bool,
    ) -> Transition {
        Transition {
            phase,
            obs: obs.to_array(),
            action: *a,
            reward: terms.sum(),
            next_obs: self.obs.to_array(),
            terminal,
            truncated,
            terms,
        }
    }
}
