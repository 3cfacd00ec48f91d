//! Adam (Kingma & Ba), as PyTorch implements it, over a set of candle `Var`s; its moments are
//! plain tensors so that checkpoints can save them.

use candle_core::backprop::GradStore;
use candle_core::Tensor;

use crate::algo::kernels::with_slice;
use crate::algo::nn::Param;
use crate::error::{LearnerError, Result};

#[derive(Debug, Clone)]
pub struct Adam {
    pub(crate) lr: f64,
    pub(crate) beta1: f64,
    pub(crate) beta2: f64,
    pub(crate) eps: f64,
    /// Steps taken.
    pub t: u64,
    pub(crate) params: Vec<Param>,
    /// First and second moments, one per parameter.
    pub(crate) m: Vec<Tensor>,
    pub(crate) v: Vec<Tensor>,
}

impl Adam {
    pub fn new(params: Vec<Param>, lr: f64) -> Result<Self> {
        let zeros = |p: &Param| p.var.as_tensor().zeros_like();
        let m = params.iter().map(zeros).collect::<candle_core::Result<Vec<_>>>()?;
        let v = params.iter().map(zeros).collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, t: 0, params, m, v })
    }

    /// One step with the gradients in `grads` (autograd); parameters without one are left alone.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        let g: Vec<Option<Tensor>> =
            self.params.iter().map(|p| grads.get(p.var.as_tensor()).cloned()).collect();
        self.step_grads(&g)
    }

    /// One step with one gradient per parameter, in `params` order. A gradient with a NaN or
    /// an infinity refuses the whole step ([`LearnerError::NonFinite`]): no parameter, moment
    /// or step count changes, so the weights never become non-finite (docs/SECURITY.md).
    pub(crate) fn step_grads(&mut self, grads: &[Option<Tensor>]) -> Result<()> {
        for (i, g) in grads.iter().enumerate() {
            if let Some(g) = g {
                if !with_slice(g, all_finite)? {
                    return Err(LearnerError::NonFinite(format!("gradient of parameter {i}")));
                }
            }
        }
        self.t += 1;
        let t = self.t as f64;
        let (b1, b2) = (self.beta1, self.beta2);
        let bc1 = 1.0 - b1.powf(t);
        let bc2 = 1.0 - b2.powf(t);
        for (i, p) in self.params.iter().enumerate() {
            let Some(g) = &grads[i] else { continue };
            let shape = p.var.shape().clone();
            let dev = p.var.device().clone();
            let (lr_t, eps) = ((self.lr / bc1) as f32, self.eps as f32);
            let (b1, b2, inv_bc2) = (b1 as f32, b2 as f32, (1.0 / bc2) as f32);
            // One fused pass: m ← β1 m + (1 − β1) g; v ← β2 v + (1 − β2) g²;
            // w ← w − lr · m̂ / (√v̂ + ε), m̂ = m / (1 − β1ᵗ), v̂ = v / (1 − β2ᵗ).
            let n = shape.elem_count();
            let (mut w_new, mut m_new, mut v_new) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
            with_slice(p.var.as_tensor(), |ws| {
                with_slice(g, |gs| {
                    with_slice(&self.m[i], |ms| {
                        with_slice(&self.v[i], |vs| {
                            // Slices of one length: no bounds checks, so the loop vectorizes.
                            let (ws, gs, ms, vs) = (&ws[..n], &gs[..n], &ms[..n], &vs[..n]);
                            let (wo, mo, vo) = (&mut w_new[..n], &mut m_new[..n], &mut v_new[..n]);
                            for k in 0..n {
                                let m = b1 * ms[k] + (1.0 - b1) * gs[k];
                                let v = b2 * vs[k] + (1.0 - b2) * gs[k] * gs[k];
                                wo[k] = ws[k] - lr_t * m / ((v * inv_bc2).sqrt() + eps);
                                mo[k] = m;
                                vo[k] = v;
                            }
                        })
                    })
                })
            })????;
            p.var.set(&Tensor::from_vec(w_new, shape.clone(), &dev)?)?;
            self.m[i] = Tensor::from_vec(m_new, shape.clone(), &dev)?;
            self.v[i] = Tensor::from_vec(v_new, shape, &dev)?;
        }
        Ok(())
    }
}

/// Whether every value is finite: x · 0 is 0 for a finite x and NaN otherwise, summed in 16
/// lanes so that the pass vectorizes (an early-exit `all` does not).
fn all_finite(xs: &[f32]) -> bool {
    let mut acc = [0f32; 16];
    let chunks = xs.chunks_exact(16);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a += x * 0.0;
        }
    }
    acc.iter().chain(rest).all(|a| (a * 0.0) == 0.0)
}

#[cfg(test)]
mod tests {
    use super::all_finite;

    #[test]
    fn all_finite_finds_a_nan_or_an_infinity_anywhere() {
        for n in [0, 1, 15, 16, 17, 100] {
            let xs: Vec<f32> = (0..n).map(|k| k as f32 * 1e30).collect();
            assert!(all_finite(&xs), "n = {n}");
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                for at in 0..n {
                    let mut ys = xs.clone();
                    ys[at] = bad;
                    assert!(!all_finite(&ys), "n = {n}, {bad} at {at}");
                }
            }
        }
    }
}
