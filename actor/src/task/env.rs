//! The two-phase jumping task of Algorithm 1: reset, the take-off and flight-landing phases and
//! their switching rules, rewards (fixed for take-off when the episode ends), episode summaries.

use std::collections::VecDeque;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Pose, Vector};
use serde::{Deserialize, Serialize};

use crate::config::{
    Config, FallCharge, JumpMeasure, LiftOffRule, PosBaseline, SettleAction, TakeOffDeadline, TrajScale,
};
use crate::sim::actuator::Actuator;
use crate::sim::robot::{Leg, RobotModel};
use crate::sim::spaces::{Action, ActionMap, JointGroup, Observation};
use crate::sim::variation::Variation;
use crate::sim::world::{foot_bottom, JointState, RobotPose, Sim};
use crate::task::reward::{self, Point, TrajErrors, TrajNorm};

pub use tgpo_proto::spaces::Phase;
pub use tgpo_proto::terms::RewardTerms;

/// One SAC transition of one phase. Observations are in physical units (see
/// [`Observation::SCALE`] for the network scaling).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub phase: Phase,
    pub obs: [f32; Observation::DIM],
    pub action: [f32; Action::DIM],
    /// The environment's reward (the take-off factor included; r_c not).
    pub reward: f32,
    pub next_obs: [f32; Observation::DIM],
    /// End of the phase: no bootstrap.
    pub terminal: bool,
    /// Cut by the step limit: bootstrap.
    pub truncated: bool,
    pub terms: RewardTerms,
}

/// The lift-off moment: the end of the take-off phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LiftOff {
    pub step: usize,
    pub v_x: f32,
    pub v_z: f32,
    /// Pitch, rad.
    pub pitch: f32,
}

/// The touch-down moment: the end of the flight-landing phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TouchDown {
    pub step: usize,
    pub x: f32,
    pub z: f32,
    /// Pitch, rad.
    pub pitch: f32,
}

/// What one episode did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    pub seed: u64,
    /// The episode's target p_d = (x_d, z_d), m (drawn per episode under
    /// `task.target_conditioned`, docs/METHOD.md §10).
    #[serde(default)]
    pub target: Point,
    /// Control steps, both phases (the settle window not counted).
    pub steps: usize,
    /// The jump p_i = (x_i, z_i) of eq. (11), (23), m, as the reward counts it.
    pub jump: Point,
    /// The flight as measured (from lift-off under every reading but `paper`), landed or not:
    /// what `actor eval` reports; `jump` may be zero for it (`jump_measure = "landed"`).
    pub flight: Point,
    /// Largest COM height above z_s over the episode, and largest forward COM displacement
    /// from the start point, m (whatever the jump measure).
    pub max_height: f32,
    pub max_forward: f32,
    pub lift_off: Option<LiftOff>,
    pub touch_down: Option<TouchDown>,
    /// λ of eq. (23) and the factor applied to the take-off penalties (λ_eff·μ-factor; for
    /// `signed`, rewards ≥ 0 get 2 − this when it is below 1).
    pub lambda: f32,
    pub take_off_factor: f32,
    pub return_take_off: f32,
    pub return_flight_landing: f32,
    pub terms_take_off: RewardTerms,
    pub terms_flight_landing: RewardTerms,
    /// Evaluation only: landed on its feet and stood through the settle window (docs/METHOD.md §5).
    pub success: Option<bool>,
    /// Evaluation only: why it did not succeed, the first cause seen.
    pub failure: Option<Failure>,
}

/// Why a test jump failed (docs/METHOD.md §5): the first cause seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Failure {
    /// The take-off deadline passed without a lift-off.
    NoLiftOff,
    /// No touch-down on four feet by step N.
    NoTouchDown,
    /// A body other than the feet touched the ground (at touch-down or in the settle window).
    Contact(String),
    /// The trunk pitched past ±30° in the settle window, degrees (the value that failed).
    Pitch(f32),
    /// The trunk's COM fell below 0.2 m, m.
    Fell(f32),
}

impl Failure {
    /// The cause without its value: `no_lift_off`, `no_touch_down`, `contact`, `pitch`, `fell`.
    pub fn kind(&self) -> &'static str {
        match self {
            Failure::NoLiftOff => "no_lift_off",
            Failure::NoTouchDown => "no_touch_down",
            Failure::Contact(_) => "contact",
            Failure::Pitch(_) => "pitch",
            Failure::Fell(_) => "fell",
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::NoLiftOff => write!(f, "no lift-off"),
            Failure::NoTouchDown => write!(f, "no touch-down"),
            Failure::Contact(body) => write!(f, "{body} touched the ground"),
            Failure::Pitch(deg) => write!(f, "pitch {deg:.0}°"),
            Failure::Fell(z) => write!(f, "fell (trunk at {z:.2} m)"),
        }
    }
}

/// A finished episode: both phases' transitions, rewards fixed, and its summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub take_off: Vec<Transition>,
    pub flight_landing: Vec<Transition>,
    pub summary: EpisodeSummary,
}

/// What a step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    pub obs: Observation,
    /// The phase whose policy acted in this step.
    pub phase: Phase,
    /// The episode is over; [`JumpEnv::take_episode`] returns it.
    pub done: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    TakeOff,
    FlightLanding,
    /// Evaluation only: π_fl keeps acting after touch-down.
    Settle,
    Done,
}

/// Mixed into the episode seed for its variation's stream.
const VARIATION_SALT: u64 = 0x9e37_79b9_7f4a_7c15;
/// Mixed into the episode seed for its target's stream (docs/METHOD.md §10).
const TARGET_SALT: u64 = 0x2545_f491_4f6c_dd1d;

/// Success conditions of the settle window (docs/METHOD.md §5).
pub const SETTLE_MIN_HEIGHT: f32 = 0.2;
pub const SETTLE_MAX_PITCH_DEG: f32 = 30.0;

/// One Aliengo on flat ground performing jump episodes.
/// What one control step measured, for the stage's rules.
struct StepContext {
    obs_before: Observation,
    contacts: [bool; 4],
    com: Vector,
    errors: TrajErrors,
    last_step: bool,
    take_off_due: bool,
}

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

    pub fn action_map(&self) -> &ActionMap {
        &self.amap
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

    /// p_{i−1}, the previous episode's jump of this instance, and its target.
    pub fn history(&self) -> Option<(Point, Point)> {
        self.history
    }

    pub fn set_history(&mut self, h: Option<(Point, Point)>) {
        self.history = h;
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

    /// Control steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.step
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

    /// Take-off: per-step r_traj; at lift-off (or the deadline) the once-per-phase terms.
    fn step_take_off(&mut self, a: &[f32; Action::DIM], c: &StepContext) {
        let (t, w) = (&self.cfg.task, &self.cfg.reward);
        let mut terms = RewardTerms { traj: self.traj_term(&c.errors, Phase::TakeOff), ..Default::default() };
        let (mut terminal, mut truncated) = (false, false);
        let airborne = c.contacts.iter().all(|c| !c);
        let lifted = airborne
            && match t.lift_off {
                LiftOffRule::Paper => true,
                LiftOffRule::Rising => c.com.z > t.z_s && self.obs.v_z > 0.0,
            };
        if lifted || c.take_off_due {
            // Once-per-phase terms at lift-off (or at the cut); r_pos waits for p_i.
            // A missed deadline is charged the no-jump values (at rest, level), so that
            // rearing up or moving at the deadline cannot shrink the charge (§6A.5).
            let failed = !lifted && t.take_off_deadline == TakeOffDeadline::Terminal;
            let (v, pitch) =
                if failed { ([0.0, 0.0], 0.0) } else { ([self.obs.v_x, self.obs.v_z], self.obs.pitch) };
            terms.vel = w.w_vel * reward::r_vel(v, self.v_d, w.rho_x, w.rho_z);
            terms.phi_tf = w.w_phi_tf * reward::r_phi_tf(pitch, w.pitch_unit);
        }
        if lifted {
            terminal = true;
            self.lift_off = Some(LiftOff {
                step: self.step,
                v_x: self.obs.v_x,
                v_z: self.obs.v_z,
                pitch: self.obs.pitch,
            });
            self.lift_off_x = c.com.x;
            if t.jump_measure != JumpMeasure::Paper {
                self.jump = [0.0, c.com.z - t.z_s];
            }
            // A lift-off on the episode's last step leaves no step for the flight.
            self.stage = if c.last_step { Stage::Done } else { Stage::FlightLanding };
        } else if c.take_off_due {
            match t.take_off_deadline {
                TakeOffDeadline::Terminal => terminal = true,
                TakeOffDeadline::Truncate => truncated = true,
            }
            self.stage = Stage::Done;
        }
        let tr = self.transition(Phase::TakeOff, c.obs_before, a, terms, terminal, truncated);
        self.take_off.push(tr);
    }

    /// Flight-landing: per-step r_traj; at touch-down (or N) the landing terms.
    fn step_flight_landing(&mut self, a: &[f32; Action::DIM], c: &StepContext) {
        let (t, w) = (&self.cfg.task, &self.cfg.reward);
        let mut terms =
            RewardTerms { traj: self.traj_term(&c.errors, Phase::FlightLanding), ..Default::default() };
        let (mut terminal, mut truncated) = (false, false);
        let landed = c.contacts.iter().all(|c| *c);
        if landed || c.last_step {
            let x_f = self.mean_joint_x(true);
            let x_r = self.mean_joint_x(false);
            // A missed landing deadline is charged r_comx of a tumble (§6A.5's take-off
            // deadline, by the same reasoning): staying up is no way out.
            let missed = !landed && t.landing_deadline == TakeOffDeadline::Terminal;
            terms.comx = w.w_comx
                * if missed {
                    -w.comx_empty_penalty
                } else {
                    reward::r_comx(c.com.x, x_r, x_f, w.comx_empty_penalty)
                };
            terms.comz = w.w_comz * reward::r_comz(c.com.z, t.z_s);
            terms.phi_fl = w.w_phi_fl * reward::r_phi_fl(self.obs.pitch, w.pitch_unit);
        }
        if landed {
            self.touch_down =
                Some(TouchDown { step: self.step, x: self.obs.x, z: self.obs.z, pitch: self.obs.pitch });
            let settle_s = if self.eval { t.settle_s } else { t.train_settle_s };
            if settle_s > 0.0 {
                self.stage = Stage::Settle;
                self.settle_left = (settle_s / self.cfg.sim.control_dt).round() as usize;
                self.judge_standing();
            } else {
                self.stage = Stage::Done;
            }
            // In training with π_fl acting the landing subphase goes on through the settle
            // window; held by the stance command, the phase ends here.
            terminal = self.eval || self.stance_settles() || self.stage == Stage::Done;
        } else if c.last_step {
            match t.landing_deadline {
                TakeOffDeadline::Terminal => terminal = true,
                TakeOffDeadline::Truncate => truncated = true,
            }
            self.stage = Stage::Done;
        }
        let tr = self.transition(Phase::FlightLanding, c.obs_before, a, terms, terminal, truncated);
        self.flight_landing.push(tr);
    }

    /// The settle window after touch-down: standing is judged (evaluation) or trained
    /// (training's landing subphase).
    fn step_settle(&mut self, a: &[f32; Action::DIM], c: &StepContext) {
        self.step -= 1; // the settle window is not part of the episode's N steps
        self.judge_standing();
        self.settle_left = self.settle_left.saturating_sub(1);
        let fell = !self.settle_ok;
        if self.settle_left == 0 || (fell && !self.eval) {
            self.stage = Stage::Done;
        }
        if !self.eval && !self.stance_settles() {
            // Training's landing subphase: per-step r_traj; a fall ends it, charged
            // r_comx of a tumble; standing through the window ends it.
            let w = &self.cfg.reward;
            let mut terms =
                RewardTerms { traj: self.traj_term(&c.errors, Phase::FlightLanding), ..Default::default() };
            if fell {
                terms.comx = -w.w_comx * w.comx_empty_penalty;
            }
            let done = self.stage == Stage::Done;
            let tr = self.transition(Phase::FlightLanding, c.obs_before, a, terms, done, false);
            self.flight_landing.push(tr);
        }
    }

    /// The settle window is held by the stance command (`task.settle_action = "stance"`), in
    /// evaluation and in training alike; its steps are then no one's transitions.
    fn stance_settles(&self) -> bool {
        self.cfg.task.settle_action == SettleAction::Stance
    }

    /// The finished episode, once `step` has returned `done`.
    pub fn take_episode(&mut self) -> Option<Episode> {
        self.finished.take()
    }

    fn per_step(&self, r: f32) -> f32 {
        match self.cfg.reward.traj_scale {
            TrajScale::NormalizedDt => r * self.cfg.sim.control_dt,
            TrajScale::Paper => r,
        }
    }

    fn traj_norm(&self) -> Option<&TrajNorm> {
        match self.cfg.reward.traj_scale {
            TrajScale::NormalizedDt => Some(&self.norm),
            TrajScale::Paper => None,
        }
    }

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

    /// Holds the command for one control period; returns the mean |τ| per joint group.
    fn run_physics(&mut self, cmd: &Action) -> [f32; 4] {
        let n = self.cfg.sim.substeps();
        let t = &self.cfg.task;
        let mut tau_abs = [0.0f32; 4];
        let track_jump = match t.jump_measure {
            JumpMeasure::Paper => true,
            JumpMeasure::FromLiftOff | JumpMeasure::Landed => self.stage == Stage::FlightLanding,
        };
        for _ in 0..n {
            let states = self.sim.joint_states();
            let tau = self.actuator.torques(&self.model, &states, cmd, t.stance_hip);
            for (leg, leg_tau) in self.model.legs.iter().zip(&tau) {
                for (k, v) in leg_tau.iter().enumerate().skip(1) {
                    let g = JointGroup::of(leg.leg, k).expect("thigh and calf belong to a group").index();
                    tau_abs[g] += 0.5 * v.abs();
                }
            }
            // The joints' own losses act besides the motors (zero in the nominal model).
            let applied: [[f32; 3]; 4] = std::array::from_fn(|l| {
                std::array::from_fn(|k| tau[l][k] + self.actuator.loss(states[l][k].qd))
            });
            self.sim.set_joint_torques(&applied);
            self.sim.step();
            self.last_torques = tau;
            self.last_states = states;
            let com = self.sim.trunk_com();
            self.max_height = self.max_height.max(com.z - t.z_s);
            self.max_forward = self.max_forward.max(com.x - self.x0);
            if track_jump && self.stage != Stage::Settle {
                let x_ref = if t.jump_measure == JumpMeasure::Paper { self.x0 } else { self.lift_off_x };
                self.jump[0] = self.jump[0].max(com.x - x_ref);
                self.jump[1] = self.jump[1].max(com.z - t.z_s);
            }
        }
        tau_abs.map(|v| v / n as f32)
    }

    /// The observation, given this step's foot forces.
    fn observe(&self, f: &[Vector; 4]) -> Observation {
        let com = self.sim.trunk_com();
        let v = self.sim.trunk_velocity();
        let states = self.sim.joint_states();
        let mut o = Observation {
            x: com.x - self.x0,
            z: com.z,
            v_x: v.x,
            v_z: v.z,
            pitch: self.sim.pitch(),
            x_d: self.p_d[0],
            z_d: self.p_d[1],
            ..Default::default()
        };
        for (l, leg) in Leg::ALL.iter().enumerate() {
            if leg.is_fore() {
                o.fore_fx += f[l].x;
                o.fore_fz += f[l].z;
            } else {
                o.rear_fx += f[l].x;
                o.rear_fz += f[l].z;
            }
            for (k, s) in states[l].iter().enumerate().skip(1) {
                let g = JointGroup::of(*leg, k).expect("thigh and calf belong to a group").index();
                o.q[g] += 0.5 * s.q;
                o.qd[g] += 0.5 * s.qd;
            }
        }
        o
    }

    /// Per-foot contact: normal force above the threshold.
    pub fn contacts(&self) -> [bool; 4] {
        self.contact_flags(&self.sim.foot_forces())
    }

    fn contact_flags(&self, forces: &[Vector; 4]) -> [bool; 4] {
        forces.map(|f| f.z > self.cfg.task.contact_threshold)
    }

    fn traj_errors(&self, cmd: &Action, tau_mean: &[f32; 4]) -> TrajErrors {
        TrajErrors {
            q: std::array::from_fn(|g| (cmd.q_d[g] - self.obs.q[g]).abs()),
            qd: std::array::from_fn(|g| (cmd.qd_d[g] - self.obs.qd[g]).abs()),
            tau: *tau_mean,
        }
    }

    /// ω_traj r_traj of a phase, eq. (13), scaled per step as the config reads it.
    fn traj_term(&self, errors: &TrajErrors, phase: Phase) -> f32 {
        let w = &self.cfg.reward;
        let (weight, eps) = match phase {
            Phase::TakeOff => (w.w_traj_tf, (w.eps_q_tf, w.eps_qd_tf, w.eps_tau_tf)),
            Phase::FlightLanding => (w.w_traj_fl, (w.eps_q_fl, w.eps_qd_fl, w.eps_tau_fl)),
        };
        weight * self.per_step(reward::r_traj(errors, eps.0, eps.1, eps.2, self.traj_norm()))
    }

    /// x̄_f or x̄_r of eq. (15): mean forward position of the thigh and calf joints of the pair.
    fn mean_joint_x(&self, fore: bool) -> f32 {
        let mut sum = 0.0;
        let mut n = 0.0;
        for leg in Leg::ALL.into_iter().filter(|l| l.is_fore() == fore) {
            for k in 1..3 {
                sum += self.sim.joint_position(leg, k).x;
                n += 1.0;
            }
        }
        sum / n
    }

    /// The settle window's standing test: trunk above 0.2 m, |pitch| < 30°, only feet touching.
    /// A failure is kept (the first one) and ends standing for the episode.
    fn judge_standing(&mut self) {
        if !self.settle_ok {
            return;
        }
        let (z, pitch) = (self.sim.trunk_com().z, self.sim.pitch().to_degrees());
        self.fall = if z <= SETTLE_MIN_HEIGHT {
            Some(Failure::Fell(z))
        } else if pitch.abs() >= SETTLE_MAX_PITCH_DEG {
            Some(Failure::Pitch(pitch))
        } else {
            self.sim.non_foot_ground_contact().map(Failure::Contact)
        };
        self.settle_ok = self.fall.is_none();
    }

    /// Fixes the take-off rewards with p_i, λ and μ (eq. 8, 11, 23, 24) and builds the summary.
    fn finish(&mut self) {
        let t = &self.cfg.task;
        let w = &self.cfg.reward;
        let p_d = self.p_d;
        let p_i = match (t.jump_measure, self.lift_off) {
            (JumpMeasure::FromLiftOff, None) => [0.0, 0.0],
            // Landed: on four feet, level enough to stand (`task.landed_pitch_deg`).
            // In training with a settle window, also standing through it: the jump the
            // evaluation counts (docs/METHOD.md §6A.5), unless π_fl alone pays for the fall
            // (`task.train_fall_charges`, §5).
            (JumpMeasure::Landed, _)
                if !self.touch_down.is_some_and(|td| landed_level(td.pitch, t))
                    || (!self.eval && !self.settle_ok && t.train_fall_charges == FallCharge::TakeOff) =>
            {
                [0.0, 0.0]
            }
            _ => self.jump,
        };
        // The previous jump, moved with its target onto this one's: eq. (23) compares the two
        // episodes' errors p_d − p (the same as written when the target is fixed, §10).
        let prev = reward::previous_on_target(self.history, p_d);
        let lambda = reward::lambda_guide(p_d, p_i, prev);
        let g = reward::lambda_effective(lambda, w.lambda, w.lambda_min)
            * reward::mu_factor(p_d, p_i, w.mu, w.delta, w.lambda);
        let (factor, factor_pos) = reward::take_off_factors(w.lambda, g, p_d, p_i, prev);
        if let Some(last) = self.take_off.last_mut() {
            let r_pos = reward::r_pos(p_i, p_d, w);
            let baseline = match w.pos_baseline {
                PosBaseline::None => 0.0,
                PosBaseline::NoJump => reward::r_pos([0.0, 0.0], p_d, w),
            };
            last.terms.pos = w.w_pos * (r_pos - baseline);
        }
        let mut terms_tf = RewardTerms::default();
        let mut ret_tf = 0.0;
        for tr in &mut self.take_off {
            let r = tr.terms.sum();
            tr.reward = if r < 0.0 { factor * r } else { factor_pos * r };
            terms_tf.add(&tr.terms);
            ret_tf += tr.reward;
        }
        // r_stand (docs/METHOD.md §5): a training landing that stood through the settle window
        // pays the flight-landing phase's last transition (its touch-down under the stance
        // command, the window's end under π_fl).
        if !self.eval && t.train_settle_s > 0.0 && self.touch_down.is_some() && self.settle_ok {
            if let Some(last) = self.flight_landing.last_mut() {
                last.terms.stand = w.w_stand;
                last.reward = last.terms.sum();
            }
        }
        let mut terms_fl = RewardTerms::default();
        let mut ret_fl = 0.0;
        for tr in &self.flight_landing {
            terms_fl.add(&tr.terms);
            ret_fl += tr.reward;
        }
        self.history = Some((p_i, p_d));
        let success = self.eval.then(|| self.touch_down.is_some() && self.settle_ok);
        let failure = match (success, self.lift_off, self.touch_down) {
            (Some(false), None, _) => Some(Failure::NoLiftOff),
            (Some(false), _, None) => Some(Failure::NoTouchDown),
            (Some(false), ..) => self.fall.clone(),
            _ => None,
        };
        let summary = EpisodeSummary {
            seed: self.seed,
            target: p_d,
            steps: self.step,
            jump: p_i,
            flight: self.jump,
            max_height: self.max_height,
            max_forward: self.max_forward,
            lift_off: self.lift_off,
            touch_down: self.touch_down,
            lambda,
            take_off_factor: factor,
            return_take_off: ret_tf,
            return_flight_landing: ret_fl,
            terms_take_off: terms_tf,
            terms_flight_landing: terms_fl,
            success,
            failure,
        };
        self.finished = Some(Episode {
            take_off: std::mem::take(&mut self.take_off),
            flight_landing: std::mem::take(&mut self.flight_landing),
            summary,
        });
    }
}

/// The stance pose placed on the ground (trunk level, feet touching), before any settling.
pub fn stance_pose(cfg: &Config, model: &RobotModel) -> RobotPose {
    let t = &cfg.task;
    let q = [[t.stance_hip, t.stance_thigh, t.stance_calf]; 4];
    let z = -foot_bottom(model, &q);
    RobotPose { trunk: Pose::from_translation(Vector::new(0.0, 0.0, z)), q }
}

/// The reset pose: where the stance command comes to rest under the robot's weight (legs sag
/// under finite K_p), so that episodes start at rest instead of with a sag transient.
fn rest_pose(cfg: &Config, model: &RobotModel) -> RobotPose {
    let stance = stance_pose(cfg, model);
    let mut sim = Sim::new(model, &cfg.sim, &stance);
    let actuator = Actuator::new(&cfg.actuator);
    let t = &cfg.task;
    let hold = Action { q_d: ActionMap::new(t, model).stance, ..Action::default() };
    for _ in 0..(1.0 / cfg.sim.dt).round() as usize {
        let tau = actuator.torques(model, &sim.joint_states(), &hold, t.stance_hip);
        sim.set_joint_torques(&tau);
        sim.step();
    }
    // Symmetric pose: the mean settled angle of each joint over the four legs (per pair for
    // thigh and calf, whose loads differ fore and aft).
    let s = sim.joint_states();
    let mut q = [[0.0f32; 3]; 4];
    for (l, leg) in Leg::ALL.iter().enumerate() {
        let mates: Vec<usize> = Leg::ALL
            .iter()
            .enumerate()
            .filter(|(_, m)| m.is_fore() == leg.is_fore())
            .map(|(i, _)| i)
            .collect();
        q[l][0] = t.stance_hip;
        for k in 1..3 {
            q[l][k] = mates.iter().map(|&m| s[m][k].q).sum::<f32>() / mates.len() as f32;
        }
    }
    let z = -foot_bottom(model, &q);
    RobotPose { trunk: Pose::from_translation(Vector::new(0.0, 0.0, z)), q }
}

/// A touch-down pitch (rad) inside `task.landed_pitch_deg`: the flight counts as landed.
fn landed_level(pitch: f32, t: &crate::config::TaskConfig) -> bool {
    let [lo, hi] = t.landed_pitch_deg;
    (lo..=hi).contains(&pitch.to_degrees())
}
