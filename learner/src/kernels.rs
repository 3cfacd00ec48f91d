//! Fused element-wise kernels for the hand-written MLP backward pass ([`crate::nn::Mlp::backward`]).
//! candle's broadcast bias add and batch-dimension sums run at ~0.5 G elements/s here, as slow
//! as a 512 × 512 matrix product; these single loops over contiguous memory are 10× faster.

use candle_core::{CpuStorage, Storage, Tensor};

use crate::error::{LearnerError, Result};

/// Runs `f` on a contiguous f32 CPU tensor's data.
pub fn with_slice<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    let t = if t.is_contiguous() { t.clone() } else { t.contiguous()? };
    let (storage, layout) = t.storage_and_layout();
    let (start, end) = layout.contiguous_offsets().ok_or_else(|| LearnerError::Weights("non-contiguous".into()))?;
    match &*storage {
        Storage::Cpu(CpuStorage::F32(v)) => Ok(f(&v[start..end])),
        _ => Err(LearnerError::Weights("kernels need f32 CPU tensors".into())),
    }
}

/// y = z + b (row-broadcast bias), then ReLU if `relu`: z [B, n], b [n].
pub fn bias_act(z: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    let (rows, n) = z.dims2()?;
    let bias = with_slice(b, |s| s.to_vec())?;
    let out = with_slice(z, |zs| {
        let mut out = Vec::with_capacity(rows * n);
        for row in zs.chunks_exact(n) {
            if relu {
                out.extend(row.iter().zip(&bias).map(|(x, c)| (x + c).max(0.0)));
            } else {
                out.extend(row.iter().zip(&bias).map(|(x, c)| x + c));
            }
        }
        out
    })?;
    Ok(Tensor::from_vec(out, (rows, n), z.device())?)
}

/// g ⊙ [y > 0]: the gradient through a ReLU whose output was y.
pub fn relu_mask(g: &Tensor, y: &Tensor) -> Result<Tensor> {
    let shape = g.shape().clone();
    let ys = with_slice(y, |s| s.to_vec())?;
    let out = with_slice(g, |gs| gs.iter().zip(&ys).map(|(g, y)| if *y > 0.0 { *g } else { 0.0 }).collect::<Vec<_>>())?;
    Ok(Tensor::from_vec(out, shape, g.device())?)
}

/// Σ over rows: g [B, n] → [n] (a bias gradient).
pub fn col_sum(g: &Tensor) -> Result<Tensor> {
    let (_, n) = g.dims2()?;
    let out = with_slice(g, |gs| {
        let mut acc = vec![0.0f32; n];
        for row in gs.chunks_exact(n) {
            for (a, x) in acc.iter_mut().zip(row) {
                *a += x;
            }
        }
        acc
    })?;
    Ok(Tensor::from_vec(out, n, g.device())?)
}
