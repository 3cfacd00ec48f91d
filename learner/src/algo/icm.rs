//! The intrinsic curiosity module, eq. (18)–(22): a forward model ô' = f_o(o, a) and an inverse
//! model â = f_a(o, o'), trained on take-off transitions; their losses are the curiosity reward.

use candle_core::{Device, Tensor, D};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::algo::adam::Adam;
use crate::algo::nn::{scalar, Mlp, Param};
use crate::config::IcmConfig;
use crate::error::Result;

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct IcmMetrics {
    /// Mean L_o, eq. (20).
    pub loss_o: f32,
    /// Mean L_a, eq. (21).
    pub loss_a: f32,
    /// Mean r_c of the batch, eq. (22), before the update.
    pub r_c: f32,
}

pub struct Icm {
    pub(crate) cfg: IcmConfig,
    pub forward_model: Mlp,
    pub inverse_model: Mlp,
    pub(crate) opt: Adam,
}

impl Icm {
    pub fn new(obs_dim: usize, act_dim: usize, cfg: &IcmConfig, seed: u64, dev: &Device) -> Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dims = |i: usize, o: usize| [vec![i], cfg.hidden.clone(), vec![o]].concat();
        let forward_model = Mlp::new("icm/forward", &dims(obs_dim + act_dim, obs_dim), &mut rng, dev)?;
        let inverse_model = Mlp::new("icm/inverse", &dims(2 * obs_dim, act_dim), &mut rng, dev)?;
        let mut params: Vec<Param> = forward_model.params().into_iter().cloned().collect();
        params.extend(inverse_model.params().into_iter().cloned());
        let opt = Adam::new(params, cfg.lr)?;
        Ok(Self { cfg: cfg.clone(), forward_model, inverse_model, opt })
    }

    /// Per-transition L_o = ½‖ô' − o'‖² and L_a = ½‖â − a‖², each [B, 1] (autograd).
    pub(crate) fn losses(
        &self,
        obs: &Tensor,
        action: &Tensor,
        next_obs: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let pred_next = self.forward_model.forward(&Tensor::cat(&[obs, action], D::Minus1)?)?;
        let pred_action = self.inverse_model.forward(&Tensor::cat(&[obs, next_obs], D::Minus1)?)?;
        let l_o = ((pred_next - next_obs)?.sqr()?.sum_keepdim(D::Minus1)? * 0.5)?;
        let l_a = ((pred_action - action)?.sqr()?.sum_keepdim(D::Minus1)? * 0.5)?;
        Ok((l_o, l_a))
    }

    /// Eq. (22): r_c = clip(L_o + L_a, 0, r_cmax) per transition, [B, 1], no gradient.
    pub fn curiosity_reward(&self, obs: &Tensor, action: &Tensor, next_obs: &Tensor) -> Result<Tensor> {
        let e_o = (self.forward_model.forward_fast(&Tensor::cat(&[obs, action], D::Minus1)?)? - next_obs)?;
        let e_a = (self.inverse_model.forward_fast(&Tensor::cat(&[obs, next_obs], D::Minus1)?)? - action)?;
        let l = ((e_o.sqr()?.sum_keepdim(D::Minus1)? + e_a.sqr()?.sum_keepdim(D::Minus1)?)? * 0.5)?;
        Ok(l.clamp(0.0, self.cfg.r_cmax)?)
    }

    /// One Adam step on mean(L_o) + mean(L_a), gradients by hand: d/dô' = (ô' − o')/B,
    /// d/dâ = (â − a)/B. [`Icm::update_reference`] does the same with autograd.
    pub fn update(&mut self, obs: &Tensor, action: &Tensor, next_obs: &Tensor) -> Result<IcmMetrics> {
        let n = obs.dims()[0] as f64;
        let (pred_next, tf) = self.forward_model.forward_tape(&Tensor::cat(&[obs, action], D::Minus1)?)?;
        let (pred_action, ti) =
            self.inverse_model.forward_tape(&Tensor::cat(&[obs, next_obs], D::Minus1)?)?;
        let (e_o, e_a) = ((pred_next - next_obs)?, (pred_action - action)?);
        let l_o = (e_o.sqr()?.sum_keepdim(D::Minus1)? * 0.5)?;
        let l_a = (e_a.sqr()?.sum_keepdim(D::Minus1)? * 0.5)?;
        let r_c = scalar(&(&l_o + &l_a)?.clamp(0.0, self.cfg.r_cmax)?.mean_all()?)?;
        let (gf, _) = self.forward_model.backward(&tf, &(e_o * (1.0 / n))?, true, false)?;
        let (gi, _) = self.inverse_model.backward(&ti, &(e_a * (1.0 / n))?, true, false)?;
        let grads: Vec<Option<Tensor>> =
            gf.into_iter().flatten().chain(gi.into_iter().flatten()).map(Some).collect();
        self.opt.step_grads(&grads)?;
        Ok(IcmMetrics { loss_o: scalar(&l_o.mean_all()?)?, loss_a: scalar(&l_a.mean_all()?)?, r_c })
    }

    /// The same update through candle's autograd (the tests' reference).
    pub fn update_reference(
        &mut self,
        obs: &Tensor,
        action: &Tensor,
        next_obs: &Tensor,
    ) -> Result<IcmMetrics> {
        let (l_o, l_a) = self.losses(obs, action, next_obs)?;
        let r_c = scalar(&(&l_o + &l_a)?.clamp(0.0, self.cfg.r_cmax)?.mean_all()?)?;
        let (loss_o, loss_a) = (l_o.mean_all()?, l_a.mean_all()?);
        let grads = (&loss_o + &loss_a)?.backward()?;
        self.opt.step(&grads)?;
        Ok(IcmMetrics { loss_o: scalar(&loss_o)?, loss_a: scalar(&loss_a)?, r_c })
    }
}
