//! Soft actor-critic for one phase, eq. (3)–(7): twin critics with polyak targets, a
//! tanh-Gaussian actor and a learned temperature. Both phases are instances of [`Sac`].

use candle_core::{Device, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::adam::Adam;
use crate::config::SacConfig;
use crate::error::Result;
use crate::nn::{normal, scalar, GaussianPolicy, Param, QNetwork};

/// A batch of one phase's transitions, observations already scaled for the networks.
#[derive(Debug, Clone)]
pub struct Batch {
    /// [B, obs]
    pub obs: Tensor,
    /// [B, act]
    pub action: Tensor,
    /// [B, 1]
    pub reward: Tensor,
    /// [B, obs]
    pub next_obs: Tensor,
    /// [B, 1]: 1 − terminal. A truncated transition keeps 1 (it bootstraps, SPEC §5).
    pub not_done: Tensor,
}

impl Batch {
    /// Builds a batch from row-major slices; `terminal[i]` ends the phase at transition i.
    pub fn from_slices(
        obs: &[f32],
        action: &[f32],
        reward: &[f32],
        next_obs: &[f32],
        terminal: &[bool],
        dev: &Device,
    ) -> Result<Self> {
        let b = reward.len();
        let obs_dim = obs.len() / b.max(1);
        let act_dim = action.len() / b.max(1);
        let not_done: Vec<f32> = terminal.iter().map(|t| if *t { 0.0 } else { 1.0 }).collect();
        Ok(Self {
            obs: Tensor::from_slice(obs, (b, obs_dim), dev)?,
            action: Tensor::from_slice(action, (b, act_dim), dev)?,
            reward: Tensor::from_slice(reward, (b, 1), dev)?,
            next_obs: Tensor::from_slice(next_obs, (b, obs_dim), dev)?,
            not_done: Tensor::from_vec(not_done, (b, 1), dev)?,
        })
    }

    pub fn len(&self) -> usize {
        self.reward.dims()[0]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Fixed-key metrics of one update.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct SacMetrics {
    pub critic_loss: f32,
    pub actor_loss: f32,
    pub alpha_loss: f32,
    pub alpha: f32,
    pub q_mean: f32,
    /// −E[log π]: the policy's entropy estimate.
    pub entropy: f32,
}

/// One phase's agent: networks, optimizers, temperature, and its noise generator.
pub struct Sac {
    pub cfg: SacConfig,
    pub name: String,
    pub actor: GaussianPolicy,
    pub q1: QNetwork,
    pub q2: QNetwork,
    pub q1_target: QNetwork,
    pub q2_target: QNetwork,
    pub log_alpha: Var,
    pub opt_actor: Adam,
    pub opt_critic: Adam,
    pub opt_alpha: Adam,
    pub updates: u64,
    pub rng: ChaCha8Rng,
    dev: Device,
}

impl Sac {
    pub fn new(
        name: &str,
        obs_dim: usize,
        act_dim: usize,
        cfg: &SacConfig,
        seed: u64,
        dev: &Device,
    ) -> Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let h = &cfg.hidden;
        let actor = GaussianPolicy::new(&format!("{name}/actor"), obs_dim, h, act_dim, &mut rng, dev)?;
        let q1 = QNetwork::new(&format!("{name}/q1"), obs_dim, act_dim, h, &mut rng, dev)?;
        let q2 = QNetwork::new(&format!("{name}/q2"), obs_dim, act_dim, h, &mut rng, dev)?;
        let q1_target = QNetwork::new(&format!("{name}/q1_target"), obs_dim, act_dim, h, &mut rng, dev)?;
        let q2_target = QNetwork::new(&format!("{name}/q2_target"), obs_dim, act_dim, h, &mut rng, dev)?;
        q1_target.net.copy_from(&q1.net)?;
        q2_target.net.copy_from(&q2.net)?;
        let log_alpha = Var::from_vec(vec![cfg.init_alpha.ln() as f32], 1, dev)?;
        let owned = |ps: Vec<&Param>| ps.into_iter().cloned().collect::<Vec<_>>();
        let opt_actor = Adam::new(owned(actor.net.params()), cfg.lr_actor)?;
        let mut critic_params = owned(q1.net.params());
        critic_params.extend(owned(q2.net.params()));
        let opt_critic = Adam::new(critic_params, cfg.lr_critic)?;
        let opt_alpha = Adam::new(
            vec![Param { name: format!("{name}/log_alpha"), var: log_alpha.clone() }],
            cfg.lr_alpha,
        )?;
        Ok(Self {
            cfg: cfg.clone(),
            name: name.to_string(),
            actor,
            q1,
            q2,
            q1_target,
            q2_target,
            log_alpha,
            opt_actor,
            opt_critic,
            opt_alpha,
            updates: 0,
            rng,
            dev: dev.clone(),
        })
    }

    pub fn alpha(&self) -> Result<f32> {
        Ok(scalar(&self.log_alpha.as_tensor().exp()?)?)
    }

    /// Eq. (6): y = r + γ (1 − d) (min_j Q̄_j(o', a') − α log π(a' | o')), a' ~ π(· | o').
    pub fn target_value(&mut self, b: &Batch) -> Result<Tensor> {
        let eps = normal(&mut self.rng, b.len(), self.actor.act_dim, &self.dev)?;
        let next = self.actor.sample(&b.next_obs.detach(), &eps)?;
        let (a2, logp2) = (next.action.detach(), next.log_prob.detach());
        let q1 = self.q1_target.forward_detached(&b.next_obs, &a2)?;
        let q2 = self.q2_target.forward_detached(&b.next_obs, &a2)?;
        let alpha = self.log_alpha.as_detached_tensor().exp()?;
        let soft = (q1.minimum(&q2)? - logp2.broadcast_mul(&alpha)?)?;
        Ok((&b.reward + (soft * &b.not_done)?.affine(self.cfg.gamma, 0.0)?)?.detach())
    }

    /// One update: critics (eq. 5–6), actor (eq. 7), temperature, then the targets' polyak step.
    pub fn update(&mut self, b: &Batch) -> Result<SacMetrics> {
        // Critics: J_Q = E[½ (Q_j(o, a) − y)²] for both j (CleanRL's sum of MSEs).
        let y = self.target_value(b)?;
        let q1 = self.q1.forward(&b.obs, &b.action)?;
        let q2 = self.q2.forward(&b.obs, &b.action)?;
        let critic_loss = ((&q1 - &y)?.sqr()?.mean_all()? + (&q2 - &y)?.sqr()?.mean_all()?)?;
        let grads = critic_loss.backward()?;
        self.opt_critic.step(&grads)?;

        // Actor: J_π = E[α log π(ã | o) − min_j Q_j(o, ã)], gradients through the critics to ã
        // only (critic weights detached).
        let eps = normal(&mut self.rng, b.len(), self.actor.act_dim, &self.dev)?;
        let pi = self.actor.sample(&b.obs, &eps)?;
        let alpha = self.log_alpha.as_detached_tensor().exp()?;
        let qa = self
            .q1
            .forward_detached(&b.obs, &pi.action)?
            .minimum(&self.q2.forward_detached(&b.obs, &pi.action)?)?;
        let actor_loss = (pi.log_prob.broadcast_mul(&alpha)? - &qa)?.mean_all()?;
        let grads = actor_loss.backward()?;
        self.opt_actor.step(&grads)?;

        // Temperature: J(α) = E[−log α (log π + H̄)].
        let logp = pi.log_prob.detach();
        let alpha_loss =
            (logp.affine(1.0, self.cfg.target_entropy)?.broadcast_mul(self.log_alpha.as_tensor())?.neg()?)
                .mean_all()?;
        let grads = alpha_loss.backward()?;
        self.opt_alpha.step(&grads)?;

        self.polyak()?;
        self.updates += 1;
        Ok(SacMetrics {
            critic_loss: scalar(&critic_loss)?,
            actor_loss: scalar(&actor_loss)?,
            alpha_loss: scalar(&alpha_loss)?,
            alpha: self.alpha()?,
            q_mean: scalar(&q1.mean_all()?)?,
            entropy: -scalar(&logp.mean_all()?)?,
        })
    }

    /// θ̄ ← τ θ + (1 − τ) θ̄ for both target critics.
    pub fn polyak(&self) -> Result<()> {
        let tau = self.cfg.tau;
        for (online, target) in [(&self.q1, &self.q1_target), (&self.q2, &self.q2_target)] {
            polyak_update(&online.net.params(), &target.net.params(), tau)?;
        }
        Ok(())
    }
}

/// θ̄ ← τ θ + (1 − τ) θ̄, parameter by parameter.
pub fn polyak_update(online: &[&Param], target: &[&Param], tau: f64) -> Result<()> {
    for (o, t) in online.iter().zip(target) {
        let mixed = ((o.var.as_detached_tensor() * tau)? + (t.var.as_detached_tensor() * (1.0 - tau))?)?;
        t.var.set(&mixed)?;
    }
    Ok(())
}
