//! The networks, defined once: ReLU MLPs on candle-nn `Linear` layers, the tanh-squashed
//! Gaussian policy and the Q-network built from them (docs/METHOD.md §7).

use candle_core::{DType, Device, Tensor, Var, D};
use candle_nn::{Linear, Module};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::algo::kernels;
use crate::error::Result;

/// log σ is squashed into [LOG_STD_MIN, LOG_STD_MAX] (`tgpo_proto::policy`, where actors
/// evaluate the same function).
pub(crate) const LOG_STD_MIN: f64 = tgpo_proto::policy::LOG_STD_MIN as f64;
pub(crate) const LOG_STD_MAX: f64 = tgpo_proto::policy::LOG_STD_MAX as f64;

/// A named trainable tensor.
#[derive(Debug, Clone)]
pub struct Param {
    pub name: String,
    pub var: Var,
}

/// A multilayer perceptron: Linear layers with ReLU between them, none after the last; with
/// `layer_norm`, each hidden layer's output is normalized over its units (LayerNorm without
/// a learned scale or shift, ε = `LN_EPS`) before the ReLU. With `dropout` p > 0, the passes
/// given a noise generator ([`Mlp::forward_tape_dropped`]) zero each hidden unit after its ReLU
/// with probability p and scale the rest by 1 / (1 − p) (the critics' dropout, docs/METHOD.md §7).
#[derive(Debug, Clone)]
pub struct Mlp {
    /// `(weight [out, in], bias [out])` per layer.
    layers: Vec<(Param, Param)>,
    layer_norm: bool,
    dropout: f32,
}

/// ε of the hidden layers' LayerNorm.
pub(crate) const LN_EPS: f64 = 1e-5;

impl Mlp {
    /// Dimensions `[in, hidden..., out]`; PyTorch's default init, U(±1/√fan_in), from `rng`.
    pub(crate) fn new(name: &str, dims: &[usize], rng: &mut ChaCha8Rng, dev: &Device) -> Result<Self> {
        let mut layers = Vec::with_capacity(dims.len() - 1);
        for (i, w) in dims.windows(2).enumerate() {
            let (fan_in, fan_out) = (w[0], w[1]);
            let bound = 1.0 / (fan_in as f32).sqrt();
            let mut uniform =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-bound..bound)).collect() };
            let weight = Var::from_vec(uniform(fan_in * fan_out), (fan_out, fan_in), dev)?;
            let bias = Var::from_vec(uniform(fan_out), fan_out, dev)?;
            layers.push((
                Param { name: format!("{name}/l{i}/weight"), var: weight },
                Param { name: format!("{name}/l{i}/bias"), var: bias },
            ));
        }
        Ok(Self { layers, layer_norm: false, dropout: 0.0 })
    }

    /// The same network with (or without) LayerNorm on its hidden layers.
    pub(crate) fn with_layer_norm(mut self, on: bool) -> Self {
        self.layer_norm = on;
        self
    }

    pub(crate) fn layer_norm(&self) -> bool {
        self.layer_norm
    }

    /// The same network with dropout p on its hidden units, 0 ≤ p < 1 (0: none).
    pub(crate) fn with_dropout(mut self, p: f64) -> Self {
        self.dropout = p as f32;
        self
    }

    pub fn params(&self) -> Vec<&Param> {
        self.layers.iter().flat_map(|(w, b)| [w, b]).collect()
    }

    /// Forward pass; gradients flow to the weights.
    pub(crate) fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.run(x, false)
    }

    /// Forward pass with the weights detached: gradients flow to `x` only (the actor loss's
    /// pass through the critics, which must not compute critic weight gradients).
    pub(crate) fn forward_detached(&self, x: &Tensor) -> Result<Tensor> {
        self.run(x, true)
    }

    fn run(&self, x: &Tensor, detached: bool) -> Result<Tensor> {
        let t = |p: &Param| if detached { p.var.as_detached_tensor() } else { p.var.as_tensor().clone() };
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            h = Linear::new(t(w), Some(t(b))).forward(&h)?;
            if i < last {
                if self.layer_norm {
                    let c = h.broadcast_sub(&h.mean_keepdim(D::Minus1)?)?;
                    let std = (c.sqr()?.mean_keepdim(D::Minus1)? + LN_EPS)?.sqrt()?;
                    h = c.broadcast_div(&std)?;
                }
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    /// Forward pass without autograd, recording what [`Mlp::backward`] needs: each layer's input
    /// and each hidden layer's (post-ReLU) output. The same function as [`Mlp::forward`].
    pub(crate) fn forward_tape(&self, x: &Tensor) -> Result<(Tensor, Tape)> {
        self.tape_pass(x, None)
    }

    /// [`Mlp::forward_tape`] with the network's dropout drawn from `rng` (the same pass when
    /// its dropout is 0). [`Mlp::backward`] reads the kept units off the tape.
    pub(crate) fn forward_tape_dropped(&self, x: &Tensor, rng: &mut ChaCha8Rng) -> Result<(Tensor, Tape)> {
        self.tape_pass(x, Some(rng))
    }

    fn tape_pass(&self, x: &Tensor, mut rng: Option<&mut ChaCha8Rng>) -> Result<(Tensor, Tape)> {
        let drop = self.dropout > 0.0 && rng.is_some();
        let last = self.layers.len() - 1;
        let mut inputs = Vec::with_capacity(self.layers.len());
        let mut norms = Vec::new();
        let mut h = x.detach();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let hidden = i < last;
            let mut out =
                kernels::linear(&h, w.var.as_tensor(), b.var.as_tensor(), hidden && !self.layer_norm)?;
            if hidden && self.layer_norm {
                let (relu, norm) = kernels::layer_norm_relu(&out, LN_EPS as f32)?;
                norms.push(norm);
                out = relu;
            }
            if let (true, true, Some(rng)) = (hidden, drop, rng.as_deref_mut()) {
                out = kernels::dropout(&out, self.dropout, rng)?;
            }
            inputs.push(h);
            h = out;
        }
        let keep_scale = if drop { 1.0 / (1.0 - self.dropout) } else { 1.0 };
        Ok((h, Tape { inputs, norms, keep_scale }))
    }

    /// Forward pass without autograd and without a tape.
    pub(crate) fn forward_fast(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.forward_tape(x)?.0)
    }

    /// Hand-written backward pass: from dL/d(output) [B, out], the gradient of every parameter
    /// (in [`Mlp::params`] order) if `need_params`, and dL/d(input) if `need_input`. Per layer:
    /// dW = gᵀ x, db = Σ_rows g, dx = g W, then through the ReLU below.
    pub(crate) fn backward(
        &self,
        tape: &Tape,
        grad_out: &Tensor,
        need_params: bool,
        need_input: bool,
    ) -> Result<(Option<Vec<Tensor>>, Option<Tensor>)> {
        let n = self.layers.len();
        let mut grads = Vec::with_capacity(if need_params { 2 * n } else { 0 });
        let mut g = grad_out.clone();
        for i in (0..n).rev() {
            let (w, _) = &self.layers[i];
            let x = &tape.inputs[i];
            if need_params {
                grads.push(kernels::col_sum(&g)?);
                grads.push(kernels::weight_grad(&g, x)?);
            }
            if i > 0 || need_input {
                let dx = kernels::input_grad(&g, w.var.as_tensor())?;
                // The input of layer i is the ReLU output of layer i − 1 (of its LayerNorm),
                // a dropped unit's 0 included: x > 0 where the unit passed both, scaled by
                // 1 / (1 − p) under dropout.
                let through = |dx: &Tensor| -> Result<Tensor> {
                    let g = kernels::relu_mask(dx, x)?;
                    Ok(if tape.keep_scale == 1.0 { g } else { g.affine(tape.keep_scale as f64, 0.0)? })
                };
                g = if i == 0 {
                    dx
                } else if self.layer_norm {
                    kernels::layer_norm_grad(&through(&dx)?, &tape.norms[i - 1])?
                } else {
                    through(&dx)?
                };
            }
        }
        grads.reverse();
        Ok((need_params.then_some(grads), need_input.then_some(g)))
    }

    /// Copies another network's weights (same shapes) into this one.
    pub(crate) fn copy_from(&self, other: &Mlp) -> Result<()> {
        for (a, b) in self.params().iter().zip(other.params()) {
            a.var.set(&b.var.as_detached_tensor().copy()?)?;
        }
        Ok(())
    }
}

/// What [`Mlp::forward_tape`] records for the backward pass.
#[derive(Debug, Clone)]
pub(crate) struct Tape {
    /// The input of each layer (for hidden layers: the previous layer's ReLU output).
    pub(crate) inputs: Vec<Tensor>,
    /// Each hidden layer's LayerNorm, when the network has it.
    pub(crate) norms: Vec<kernels::Norm>,
    /// 1 / (1 − p) when the pass dropped units, else 1.
    pub(crate) keep_scale: f32,
}

/// What a policy sample returns: squashed action, its log-probability, and the mean action.
pub struct PolicySample {
    /// a = tanh(u), u ~ N(μ, σ): [batch, act].
    pub action: Tensor,
    /// log π(a | o) with the tanh Jacobian: [batch, 1].
    pub log_prob: Tensor,
}

/// What [`GaussianPolicy::sample_tape`] keeps for the backward pass.
#[derive(Debug, Clone)]
pub(crate) struct PolicyTape {
    pub(crate) net: Tape,
    /// tanh of the raw log-σ output, σ, the noise and the squashed action.
    pub(crate) th: Tensor,
    pub(crate) std: Tensor,
    pub(crate) eps: Tensor,
    pub(crate) action: Tensor,
}

/// The tanh-squashed Gaussian policy: one MLP with outputs [μ (act), log σ (act)].
#[derive(Debug, Clone)]
pub struct GaussianPolicy {
    pub net: Mlp,
    pub act_dim: usize,
}

impl GaussianPolicy {
    pub(crate) fn new(
        name: &str,
        obs_dim: usize,
        hidden: &[usize],
        act_dim: usize,
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> Result<Self> {
        let mut dims = vec![obs_dim];
        dims.extend_from_slice(hidden);
        dims.push(2 * act_dim);
        Ok(Self { net: Mlp::new(name, &dims, rng, dev)?, act_dim })
    }

    /// μ and log σ (squashed into its bounds), each [batch, act].
    pub(crate) fn mean_log_std(&self, obs: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward(obs)?;
        let mean = out.narrow(D::Minus1, 0, self.act_dim)?;
        let raw = out.narrow(D::Minus1, self.act_dim, self.act_dim)?;
        let log_std = ((raw.tanh()? + 1.0)? * (0.5 * (LOG_STD_MAX - LOG_STD_MIN)))? + LOG_STD_MIN;
        Ok((mean, log_std?))
    }

    /// Reparameterized sample with standard-normal noise `eps` [batch, act].
    pub fn sample(&self, obs: &Tensor, eps: &Tensor) -> Result<PolicySample> {
        let (mean, log_std) = self.mean_log_std(obs)?;
        let u = (&mean + (log_std.exp()? * eps)?)?;
        let action = u.tanh()?;
        let log_prob = tanh_gaussian_log_prob(&u, eps, &log_std)?;
        Ok(PolicySample { action, log_prob })
    }

    /// The same sample without autograd, keeping what [`GaussianPolicy::backward`] needs.
    pub(crate) fn sample_tape(&self, obs: &Tensor, eps: &Tensor) -> Result<(PolicySample, PolicyTape)> {
        let (out, tape) = self.net.forward_tape(obs)?;
        let mean = out.narrow(D::Minus1, 0, self.act_dim)?;
        let th = out.narrow(D::Minus1, self.act_dim, self.act_dim)?.tanh()?;
        let log_std = ((&th + 1.0)? * (0.5 * (LOG_STD_MAX - LOG_STD_MIN)))?.affine(1.0, LOG_STD_MIN)?;
        let std = log_std.exp()?;
        let u = (&mean + (&std * eps)?)?;
        let action = u.tanh()?;
        let log_prob = tanh_gaussian_log_prob(&u, eps, &log_std)?;
        let ptape = PolicyTape { net: tape, th, std, eps: eps.clone(), action: action.clone() };
        Ok((PolicySample { action, log_prob }, ptape))
    }

    /// Hand-written backward of a reparameterized sample: from dL/da and dL/d(log π) (both
    /// [B, act] / [B, 1]) to the gradients of the policy's parameters.
    ///
    /// With u = μ + σ ε, a = tanh u, log σ = lo + (hi − lo)(tanh r + 1)/2 and
    /// log π = Σ(−ε²/2 − log σ − log(2π)/2) − Σ log(1 − tanh² u):
    /// dL/du = dL/da (1 − a²) + dL/dlogπ · 2a, dL/dμ = dL/du,
    /// dL/dlogσ = dL/du σ ε − dL/dlogπ, dL/dr = dL/dlogσ (hi − lo)(1 − tanh² r)/2.
    pub(crate) fn backward(
        &self,
        tape: &PolicyTape,
        grad_action: &Tensor,
        grad_log_prob: &Tensor,
    ) -> Result<Vec<Tensor>> {
        let a = &tape.action;
        let one_minus_a2 = (a.sqr()?.neg()? + 1.0)?;
        let g_u = ((grad_action * one_minus_a2)? + (a * 2.0)?.broadcast_mul(grad_log_prob)?)?;
        let g_log_std = ((&g_u * &tape.std)? * &tape.eps)?.broadcast_sub(grad_log_prob)?;
        let dls_dr = (tape.th.sqr()?.neg()? + 1.0)? * (0.5 * (LOG_STD_MAX - LOG_STD_MIN));
        let g_raw = (g_log_std * dls_dr?)?;
        let grad_out = Tensor::cat(&[&g_u, &g_raw], D::Minus1)?;
        let (grads, _) = self.net.backward(&tape.net, &grad_out, true, false)?;
        Ok(grads.expect("parameter gradients were requested"))
    }

    /// The deterministic action tanh(μ), for evaluation.
    pub fn mean_action(&self, obs: &Tensor) -> Result<Tensor> {
        Ok(self.mean_log_std(obs)?.0.tanh()?)
    }
}

/// log π of a = tanh(u), u = μ + σ ε: Σ_i [−ε_i²/2 − log σ_i − log(2π)/2 − log(1 − tanh²(u_i))],
/// with log(1 − tanh² u) = 2 (log 2 − u − softplus(−2u)) for stability. Returns [batch, 1].
pub fn tanh_gaussian_log_prob(u: &Tensor, eps: &Tensor, log_std: &Tensor) -> Result<Tensor> {
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let gauss = ((eps.sqr()? * -0.5)? - log_std)?.affine(1.0, -half_log_2pi)?;
    let log_jac = ((u.affine(-1.0, std::f64::consts::LN_2)? - softplus(&u.affine(-2.0, 0.0)?)?)? * 2.0)?;
    Ok((gauss - log_jac)?.sum_keepdim(D::Minus1)?)
}

/// softplus(x) = max(x, 0) + log(1 + exp(−|x|)).
pub(crate) fn softplus(x: &Tensor) -> Result<Tensor> {
    Ok((x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?)?)
}

/// Q(o, a): an MLP on the concatenation [o, a] with one output (LayerNorm optional).
#[derive(Debug, Clone)]
pub struct QNetwork {
    pub net: Mlp,
}

impl QNetwork {
    pub(crate) fn new(
        name: &str,
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        (layer_norm, dropout): (bool, f64),
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> Result<Self> {
        let mut dims = vec![obs_dim + act_dim];
        dims.extend_from_slice(hidden);
        dims.push(1);
        let net = Mlp::new(name, &dims, rng, dev)?.with_layer_norm(layer_norm).with_dropout(dropout);
        Ok(Self { net })
    }

    pub fn forward(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        self.net.forward(&Tensor::cat(&[obs, act], D::Minus1)?)
    }

    pub(crate) fn forward_detached(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        self.net.forward_detached(&Tensor::cat(&[obs, act], D::Minus1)?)
    }
}

/// A [rows, cols] f32 tensor of standard-normal samples from `rng`.
pub fn normal(rng: &mut ChaCha8Rng, rows: usize, cols: usize, dev: &Device) -> Result<Tensor> {
    let v: Vec<f32> = (0..rows * cols).map(|_| rng.sample(rand_distr::StandardNormal)).collect();
    Ok(Tensor::from_vec(v, (rows, cols), dev)?)
}

/// A scalar f32 tensor's value.
pub(crate) fn scalar(t: &Tensor) -> Result<f32> {
    Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?[0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Under dropout the hand-written backward pass is the gradient of the network whose dropped
    /// units are fixed: autograd through ReLU(LayerNorm(·)) × mask, the mask read off the tape.
    #[test]
    fn dropout_backward_matches_autograd_through_the_same_mask() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let p = 0.2;
        let net =
            Mlp::new("q", &[9, 16, 12, 1], &mut rng, &dev).unwrap().with_layer_norm(true).with_dropout(p);
        let x = normal(&mut rng, 32, 9, &dev).unwrap();
        let (y, tape) = net.forward_tape_dropped(&x, &mut rng).unwrap();
        let g_out = normal(&mut rng, 32, 1, &dev).unwrap();
        let (grads, dx) = net.backward(&tape, &g_out, true, true).unwrap();

        let scale = 1.0 / (1.0 - p);
        let masks: Vec<Tensor> = tape.inputs[1..]
            .iter()
            .map(|h| (h.gt(0.0).unwrap().to_dtype(DType::F32).unwrap() * scale).unwrap())
            .collect();
        let dropped: f32 = masks
            .iter()
            .map(|m| {
                m.eq(0.0)
                    .unwrap()
                    .to_dtype(DType::F32)
                    .unwrap()
                    .mean_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap()
            })
            .sum();
        assert!(
            dropped > 0.2 && dropped < 1.6,
            "about p of the units at zero in each layer (with ReLU's): {dropped}"
        );
        let xv = Var::from_tensor(&x).unwrap();
        let mut h = xv.as_tensor().clone();
        for (i, (w, b)) in net.layers.iter().enumerate() {
            h = Linear::new(w.var.as_tensor().clone(), Some(b.var.as_tensor().clone())).forward(&h).unwrap();
            if i + 1 < net.layers.len() {
                let c = h.broadcast_sub(&h.mean_keepdim(D::Minus1).unwrap()).unwrap();
                let std =
                    (c.sqr().unwrap().mean_keepdim(D::Minus1).unwrap() + LN_EPS).unwrap().sqrt().unwrap();
                h = (c.broadcast_div(&std).unwrap().relu().unwrap() * &masks[i]).unwrap();
            }
        }
        let diff = |a: &Tensor, b: &Tensor| {
            (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
        };
        assert!(diff(&h, &y) < 1e-5, "the same forward pass");
        let auto = (&h * &g_out).unwrap().sum_all().unwrap().backward().unwrap();
        for (param, g) in net.params().iter().zip(grads.unwrap()) {
            let want = auto.get(&param.var).expect("a gradient for every parameter");
            assert!(diff(want, &g) < 1e-4, "{}: {}", param.name, diff(want, &g));
        }
        assert!(diff(auto.get(&xv).unwrap(), &dx.unwrap()) < 1e-4, "the input's gradient");
    }

    #[test]
    fn dropout_zeroes_about_p_and_keeps_the_mean() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let ones = Tensor::ones((200, 100), DType::F32, &Device::Cpu).unwrap();
        let out =
            kernels::dropout(&ones, 0.1, &mut rng).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let zero = out.iter().filter(|v| **v == 0.0).count() as f64 / out.len() as f64;
        let mean = out.iter().map(|v| *v as f64).sum::<f64>() / out.len() as f64;
        assert!((zero - 0.1).abs() < 0.01, "{zero}");
        assert!((mean - 1.0).abs() < 0.02, "{mean}");
        assert!(out.iter().all(|v| *v == 0.0 || (v - 1.0 / 0.9).abs() < 1e-6));
    }
}
