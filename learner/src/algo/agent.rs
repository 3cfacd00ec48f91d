//! Both phases' SAC agents and the ICM, updated together: one "update" is a take-off SAC
//! update (with r_c added to its rewards), a flight-landing SAC update and an ICM update.

use candle_core::{Device, Tensor};
use serde::Serialize;

use tgpo_proto::ACT_DIM;

use crate::algo::icm::{Icm, IcmMetrics};
use crate::algo::sac::{Batch, Sac, SacMetrics};
use crate::config::{Config, SacConfig};
use crate::error::Result;

/// Which policy a transition belongs to (paper §4.1): the environment's phases.
pub use tgpo_proto::spaces::Phase;

/// Metrics of one combined update, with stable keys.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct UpdateMetrics {
    pub take_off: SacMetrics,
    pub flight_landing: SacMetrics,
    pub(crate) icm: IcmMetrics,
}

pub struct Agent {
    pub(crate) cfg: Config,
    pub take_off: Sac,
    pub flight_landing: Sac,
    /// `None` with the ICM off (ablation).
    pub(crate) icm: Option<Icm>,
    pub updates: u64,
    pub(crate) dev: Device,
    /// How many of a stored observation's values the networks read (`TaskConfig::policy_inputs`).
    pub inputs: usize,
}

impl Agent {
    /// A fresh agent for the shared observation and action layouts (`tgpo_proto::spaces`),
    /// reading the robot's values or, target-conditioned, the target too (docs/METHOD.md §10);
    /// every network's initialization and noise stream derive from `seed`.
    pub fn new(cfg: &Config, seed: u64) -> Result<Self> {
        Self::with_dims(cfg.task.policy_inputs(), ACT_DIM, cfg, seed)
    }

    /// A fresh agent for other input and output sizes (tests of shape checks); it reads the
    /// first `obs_dim` values of a batch's observations.
    pub fn with_dims(obs_dim: usize, act_dim: usize, cfg: &Config, seed: u64) -> Result<Self> {
        let dev = Device::Cpu;
        // Stored transitions span `n_step` steps (the actors' `n_step::episode`): γⁿ.
        let n = cfg.sac.n_step.max(1) as i32;
        let phase = |name: &str, gamma: f64, k: u64| {
            let sac = SacConfig { gamma: gamma.powi(n), ..cfg.sac.clone() };
            Sac::new(name, obs_dim, act_dim, &sac, seed.wrapping_mul(3).wrapping_add(k), &dev)
        };
        let take_off = phase("take_off", cfg.sac.gamma, 1)?;
        let flight_landing = phase("flight_landing", cfg.sac.gamma_fl, 2)?;
        let icm = if cfg.icm.enabled {
            Some(Icm::new(obs_dim, act_dim, &cfg.icm, seed.wrapping_mul(3).wrapping_add(3), &dev)?)
        } else {
            None
        };
        Ok(Self { cfg: cfg.clone(), take_off, flight_landing, icm, updates: 0, dev, inputs: obs_dim })
    }

    pub(crate) fn sac(&mut self, phase: Phase) -> &mut Sac {
        match phase {
            Phase::TakeOff => &mut self.take_off,
            Phase::FlightLanding => &mut self.flight_landing,
        }
    }

    /// One combined update on a take-off batch and a flight-landing batch.
    pub fn update(&mut self, take_off: &Batch, flight_landing: &Batch) -> Result<UpdateMetrics> {
        self.update_phases(Some(take_off), Some(flight_landing))
    }

    /// An update of the phases that have a batch (early in training the flight-landing table
    /// may still be empty: no jump has lifted off yet). The ICM trains on take-off batches.
    ///
    /// The phases' agents are independent, so with two batches and two or more threads they
    /// update side by side, each on one thread with single-threaded products: on two cores this
    /// beats splitting every product across both cores (`learner bench`, docs/BENCHMARKS.md).
    pub fn update_phases(
        &mut self,
        take_off: Option<&Batch>,
        flight_landing: Option<&Batch>,
    ) -> Result<UpdateMetrics> {
        let parallel =
            take_off.is_some() && flight_landing.is_some() && crate::algo::kernels::num_threads() > 1;
        let take_off = take_off.map(|b| b.inputs(self.inputs)).transpose()?;
        let flight_landing = flight_landing.map(|b| b.inputs(self.inputs)).transpose()?;
        let (take_off, flight_landing) = (take_off.as_ref(), flight_landing.as_ref());
        let Agent { cfg, take_off: tf_sac, flight_landing: fl_sac, icm, .. } = self;
        let mut take_off_side = |serial: bool| -> Result<(SacMetrics, IcmMetrics)> {
            let _guard = serial.then(crate::algo::kernels::SerialProducts::enter);
            let Some(b) = take_off else { return Ok(Default::default()) };
            let b_c = with_curiosity(cfg, icm.as_ref(), b)?;
            let tf = tf_sac.update(&b_c)?;
            let m_icm = match icm.as_mut() {
                Some(icm) => icm.update(&b.obs, &b.action, &b.next_obs)?,
                None => IcmMetrics::default(),
            };
            Ok((tf, m_icm))
        };
        let mut flight_side = |serial: bool| -> Result<SacMetrics> {
            let _guard = serial.then(crate::algo::kernels::SerialProducts::enter);
            match flight_landing {
                Some(b) => fl_sac.update(b),
                None => Ok(SacMetrics::default()),
            }
        };
        let ((tf, m_icm), fl) = if parallel {
            std::thread::scope(|s| {
                let other = s.spawn(|| flight_side(true));
                let mine = take_off_side(true);
                let theirs = other.join().unwrap_or_else(|e| std::panic::resume_unwind(e));
                Ok::<_, crate::error::LearnerError>((mine?, theirs?))
            })?
        } else {
            (take_off_side(false)?, flight_side(false)?)
        };
        self.updates += 1;
        Ok(UpdateMetrics { take_off: tf, flight_landing: fl, icm: m_icm })
    }

    /// The deterministic action of a phase's policy for a batch of scaled observations (their
    /// first [`Self::inputs`] values).
    pub fn mean_action(&self, phase: Phase, obs: &Tensor) -> Result<Tensor> {
        let sac = match phase {
            Phase::TakeOff => &self.take_off,
            Phase::FlightLanding => &self.flight_landing,
        };
        sac.policy().mean_action(&crate::algo::sac::first_columns(obs, self.inputs)?)
    }
}

/// r + ω_c · scale · r_c (eq. 8, 22), r_c from the current ICM (**[reading]**, docs/METHOD.md §6: it
/// fades as the ICM learns); the batch unchanged with the ICM off.
fn with_curiosity(cfg: &Config, icm: Option<&Icm>, b: &Batch) -> Result<Batch> {
    let Some(icm) = icm else { return Ok(b.clone()) };
    let r_c = icm.curiosity_reward(&b.obs, &b.action, &b.next_obs)?;
    let bonus = (r_c * (cfg.icm.w_c * cfg.icm.reward_scale))?;
    Ok(Batch { reward: (&b.reward + bonus)?, ..b.clone() })
}
