//! Soft actor-critic for one phase, eq. (3)–(7): twin critics with polyak targets, a
//! tanh-Gaussian actor and a learned temperature. Both phases are instances of [`Sac`].

use candle_core::{DType, Device, Tensor, Var, D};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::algo::adam::Adam;
use crate::algo::kernels::with_slice;
use crate::algo::nn::{normal, scalar, GaussianPolicy, Param, QNetwork};
use crate::config::SacConfig;
use crate::error::Result;

/// A batch of one phase's transitions, observations already scaled for the networks.
#[derive(Debug, Clone)]
pub struct Batch {
    /// [B, obs]
    pub obs: Tensor,
    /// [B, act]
    pub action: Tensor,
    /// [B, 1]
    pub(crate) reward: Tensor,
    /// [B, obs]
    pub next_obs: Tensor,
    /// [B, 1]: 1 − terminal. A truncated transition keeps 1 (it bootstraps, docs/METHOD.md §5).
    pub(crate) not_done: Tensor,
}

/// The first `n` columns of a [B, D] matrix, contiguous (the matrix itself when D = n; an
/// error when D < n).
pub fn first_columns(m: &Tensor, n: usize) -> Result<Tensor> {
    if m.dims()[1] == n {
        return Ok(m.clone());
    }
    Ok(m.narrow(D::Minus1, 0, n)?.contiguous()?)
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

    /// The batch with the first `n` values of each observation: what networks of `n` inputs
    /// read of the stored layout (docs/METHOD.md §10).
    pub(crate) fn inputs(&self, n: usize) -> Result<Self> {
        Ok(Self {
            obs: first_columns(&self.obs, n)?,
            next_obs: first_columns(&self.next_obs, n)?,
            ..self.clone()
        })
    }

    pub(crate) fn len(&self) -> usize {
        self.reward.dims()[0]
    }
}

/// Fixed-key metrics of one update.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct SacMetrics {
    pub critic_loss: f32,
    pub actor_loss: f32,
    pub(crate) alpha_loss: f32,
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
    /// The actor's moving average π̄ (`sac.policy_average_tau` > 0), else `None`.
    pub actor_avg: Option<GaussianPolicy>,
    pub q1: QNetwork,
    pub q2: QNetwork,
    pub q1_target: QNetwork,
    pub q2_target: QNetwork,
    pub log_alpha: Var,
    pub(crate) opt_actor: Adam,
    pub(crate) opt_critic: Adam,
    pub(crate) opt_alpha: Adam,
    pub(crate) updates: u64,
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
        let (h, ln) = (&cfg.hidden, (cfg.critic_layer_norm, cfg.critic_dropout));
        let actor = GaussianPolicy::new(&format!("{name}/actor"), obs_dim, h, act_dim, &mut rng, dev)?;
        let q1 = QNetwork::new(&format!("{name}/q1"), obs_dim, act_dim, h, ln, &mut rng, dev)?;
        let q2 = QNetwork::new(&format!("{name}/q2"), obs_dim, act_dim, h, ln, &mut rng, dev)?;
        let q1_target = QNetwork::new(&format!("{name}/q1_target"), obs_dim, act_dim, h, ln, &mut rng, dev)?;
        let q2_target = QNetwork::new(&format!("{name}/q2_target"), obs_dim, act_dim, h, ln, &mut rng, dev)?;
        q1_target.net.copy_from(&q1.net)?;
        q2_target.net.copy_from(&q2.net)?;
        let actor_avg = if cfg.policy_average_tau > 0.0 {
            // Its initial values are the actor's: a generator of its own leaves the noise
            // stream as it is without averaging.
            let mut scratch = ChaCha8Rng::seed_from_u64(seed);
            let avg =
                GaussianPolicy::new(&format!("{name}/actor_avg"), obs_dim, h, act_dim, &mut scratch, dev)?;
            avg.net.copy_from(&actor.net)?;
            Some(avg)
        } else {
            None
        };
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
            actor_avg,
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

    /// The policy the rest of the system sees: the actor's average with policy averaging on,
    /// else the actor.
    pub(crate) fn policy(&self) -> &GaussianPolicy {
        self.actor_avg.as_ref().unwrap_or(&self.actor)
    }

    pub fn alpha(&self) -> Result<f32> {
        scalar(&self.log_alpha.as_tensor().exp()?)
    }

    /// Eq. (6): y = r + γ (1 − d) (min_j Q̄_j(o', a') − α log π(a' | o')), a' ~ π(· | o');
    /// without the −α log π term when `backup_entropy` is off.
    pub fn target_value(&mut self, b: &Batch) -> Result<Tensor> {
        let eps = normal(&mut self.rng, b.len(), self.actor.act_dim, &self.dev)?;
        let (next, _) = self.actor.sample_tape(&b.next_obs, &eps)?;
        let x = Tensor::cat(&[&b.next_obs, &next.action], D::Minus1)?;
        // Under the critics' dropout the targets drop units too (DroQ; docs/METHOD.md §7).
        let q1 = self.q1_target.net.forward_tape_dropped(&x, &mut self.rng)?.0;
        let q2 = self.q2_target.net.forward_tape_dropped(&x, &mut self.rng)?.0;
        let alpha = self.log_alpha.as_detached_tensor().exp()?;
        let soft = if self.cfg.backup_entropy {
            (q1.minimum(&q2)? - next.log_prob.broadcast_mul(&alpha)?)?
        } else {
            q1.minimum(&q2)?
        };
        Ok((&b.reward + (soft * &b.not_done)?.affine(self.cfg.gamma, 0.0)?)?)
    }

    /// One update: critics (eq. 5–6), actor (eq. 7), temperature, then the targets' polyak step.
    /// Gradients are hand-written (`crate::algo::nn::Mlp::backward`); [`Sac::update_reference`]
    /// computes the same update with candle's autograd, and the tests hold them together.
    pub fn update(&mut self, b: &Batch) -> Result<SacMetrics> {
        let n = b.len() as f64;
        // Critics: J_Q = mean (Q_1 − y)² + mean (Q_2 − y)² (CleanRL's sum of MSEs).
        let y = self.target_value(b)?;
        let x = Tensor::cat(&[&b.obs, &b.action], D::Minus1)?;
        let (q1, t1) = self.q1.net.forward_tape_dropped(&x, &mut self.rng)?;
        let (q2, t2) = self.q2.net.forward_tape_dropped(&x, &mut self.rng)?;
        let (e1, e2) = ((&q1 - &y)?, (&q2 - &y)?);
        let critic_loss = (e1.sqr()?.mean_all()? + e2.sqr()?.mean_all()?)?;
        if !scalar(&critic_loss)?.is_finite() {
            return Err(crate::error::LearnerError::NonFinite("critic loss".into()));
        }
        let (g1, _) = self.q1.net.backward(&t1, &(&e1 * (2.0 / n))?, true, false)?;
        let (g2, _) = self.q2.net.backward(&t2, &(&e2 * (2.0 / n))?, true, false)?;
        let grads: Vec<Option<Tensor>> =
            g1.into_iter().flatten().chain(g2.into_iter().flatten()).map(Some).collect();
        self.opt_critic.step_grads(&grads)?;

        // Actor: J_π = mean(α log π(ã | o) − min_j Q_j(o, ã)); gradients reach ã through the
        // critics (input gradients only), then the policy's parameters.
        let eps = normal(&mut self.rng, b.len(), self.actor.act_dim, &self.dev)?;
        let (pi, ptape) = self.actor.sample_tape(&b.obs, &eps)?;
        let alpha = self.log_alpha.as_detached_tensor().exp()?;
        let xa = Tensor::cat(&[&b.obs, &pi.action], D::Minus1)?;
        let (qa1, ta1) = self.q1.net.forward_tape_dropped(&xa, &mut self.rng)?;
        let (qa2, ta2) = self.q2.net.forward_tape_dropped(&xa, &mut self.rng)?;
        let qmin = qa1.minimum(&qa2)?;
        let actor_loss = (pi.log_prob.broadcast_mul(&alpha)? - &qmin)?.mean_all()?;
        // d min(q1, q2): to q1 where q1 ≤ q2, else to q2.
        let first = qa1.le(&qa2)?.to_dtype(DType::F32)?;
        let g_q1 = (&first * (-1.0 / n))?;
        let g_q2 = ((first.neg()? + 1.0)? * (-1.0 / n))?;
        let (_, dx1) = self.q1.net.backward(&ta1, &g_q1, false, true)?;
        let (_, dx2) = self.q2.net.backward(&ta2, &g_q2, false, true)?;
        let obs_dim = b.obs.dims()[1];
        let act_dim = self.actor.act_dim;
        let dx = (dx1.expect("input gradient requested") + dx2.expect("input gradient requested"))?;
        let g_action = dx.narrow(D::Minus1, obs_dim, act_dim)?;
        let g_log_prob = (alpha.broadcast_as((b.len(), 1))? * (1.0 / n))?;
        let grads = self.actor.backward(&ptape, &g_action, &g_log_prob)?;
        self.opt_actor.step_grads(&grads.into_iter().map(Some).collect::<Vec<_>>())?;

        // Temperature: J(α) = mean(−log α (log π + H̄)); dJ/dlog α = −mean(log π + H̄).
        let logp_plus = pi.log_prob.affine(1.0, self.cfg.target_entropy)?;
        let alpha_loss = (logp_plus.mean_all()? * self.log_alpha.as_detached_tensor().squeeze(0)?)?.neg()?;
        let g_alpha = logp_plus.mean_all()?.neg()?.reshape(1)?;
        self.opt_alpha.step_grads(&[Some(g_alpha)])?;

        self.finish_update([&critic_loss, &actor_loss, &alpha_loss], &q1, &pi.log_prob)
    }

    /// The same update through candle's autograd: the reference the hand-written gradients
    /// of [`Sac::update`] are tested against (slower; not used in training).
    pub fn update_reference(&mut self, b: &Batch) -> Result<SacMetrics> {
        let y = self.target_value(b)?;
        let q1 = self.q1.forward(&b.obs, &b.action)?;
        let q2 = self.q2.forward(&b.obs, &b.action)?;
        let critic_loss = ((&q1 - &y)?.sqr()?.mean_all()? + (&q2 - &y)?.sqr()?.mean_all()?)?;
        let grads = critic_loss.backward()?;
        self.opt_critic.step(&grads)?;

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

        let logp = pi.log_prob.detach();
        let alpha_loss =
            (logp.affine(1.0, self.cfg.target_entropy)?.broadcast_mul(self.log_alpha.as_tensor())?.neg()?)
                .mean_all()?;
        let grads = alpha_loss.backward()?;
        self.opt_alpha.step(&grads)?;

        self.finish_update([&critic_loss, &actor_loss, &alpha_loss], &q1, &logp)
    }

    /// The end of every update: the targets' polyak step, the counter, the metrics.
    fn finish_update(&mut self, losses: [&Tensor; 3], q1: &Tensor, log_prob: &Tensor) -> Result<SacMetrics> {
        self.polyak()?;
        self.updates += 1;
        Ok(SacMetrics {
            critic_loss: scalar(losses[0])?,
            actor_loss: scalar(losses[1])?,
            alpha_loss: scalar(losses[2])?,
            alpha: self.alpha()?,
            q_mean: scalar(&q1.mean_all()?)?,
            entropy: -scalar(&log_prob.mean_all()?)?,
        })
    }

    /// θ̄ ← τ θ + (1 − τ) θ̄ for both target critics, and π̄ ← τ_π π + (1 − τ_π) π̄ for the
    /// actor's average when there is one.
    pub(crate) fn polyak(&self) -> Result<()> {
        let tau = self.cfg.tau;
        for (online, target) in [(&self.q1, &self.q1_target), (&self.q2, &self.q2_target)] {
            polyak_update(&online.net.params(), &target.net.params(), tau)?;
        }
        if let Some(avg) = &self.actor_avg {
            polyak_update(&self.actor.net.params(), &avg.net.params(), self.cfg.policy_average_tau)?;
        }
        Ok(())
    }
}

/// θ̄ ← τ θ + (1 − τ) θ̄, parameter by parameter, in one pass each.
pub fn polyak_update(online: &[&Param], target: &[&Param], tau: f64) -> Result<()> {
    let tau = tau as f32;
    for (o, t) in online.iter().zip(target) {
        let mixed = with_slice(o.var.as_tensor(), |os| {
            with_slice(t.var.as_tensor(), |ts| {
                os.iter().zip(ts).map(|(a, b)| tau * a + (1.0 - tau) * b).collect::<Vec<_>>()
            })
        })??;
        t.var.set(&Tensor::from_vec(mixed, t.var.shape().clone(), t.var.device())?)?;
    }
    Ok(())
}
