//! Kernels of the hand-written MLP passes (`Mlp::forward_tape`, `Mlp::backward` in `crate::algo::nn`).
//! candle's broadcast bias add and batch-dimension sums run at ~0.5 G elements/s here, as slow
//! as a 512 × 512 matrix product, and its matmul zero-fills every output first. Here: products
//! straight through gemm (AVX-512 kernels) with the bias fused in as the initial value, and
//! single loops over contiguous memory for ReLU masks and bias gradients (splitting those over
//! rayon's pool measured slower: the allocation dominates).

use std::sync::OnceLock;

use candle_core::{CpuStorage, Storage, Tensor};

use crate::error::{LearnerError, Result};

/// candle's thread count (`CANDLE_NUM_THREADS`, `RAYON_NUM_THREADS`, else the physical cores),
/// read once: `candle_core::utils::get_num_threads` reads the environment and /proc/cpuinfo at
/// every call (candle 0.11), which took a quarter of an update at the default shapes.
pub(crate) fn num_threads() -> usize {
    static N: OnceLock<usize> = OnceLock::new();
    *N.get_or_init(candle_core::utils::get_num_threads)
}

/// Runs `f` on a contiguous f32 CPU tensor's data.
pub fn with_slice<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    let t = if t.is_contiguous() { t.clone() } else { t.contiguous()? };
    let (storage, layout) = t.storage_and_layout();
    let (start, end) =
        layout.contiguous_offsets().ok_or_else(|| LearnerError::Weights("non-contiguous".into()))?;
    match &*storage {
        Storage::Cpu(CpuStorage::F32(v)) => Ok(f(&v[start..end])),
        _ => Err(LearnerError::Weights("kernels need f32 CPU tensors".into())),
    }
}

/// g ⊙ [y > 0]: the gradient through a ReLU whose output was y.
pub(crate) fn relu_mask(g: &Tensor, y: &Tensor) -> Result<Tensor> {
    let shape = g.shape().clone();
    let out = with_slice(y, |ys| {
        with_slice(g, |gs| {
            gs.iter().zip(ys).map(|(g, y)| if *y > 0.0 { *g } else { 0.0 }).collect::<Vec<_>>()
        })
    })??;
    Ok(Tensor::from_vec(out, shape, g.device())?)
}

/// Σ over rows: g [B, n] → [n] (a bias gradient).
/// Dropout: each value zeroed with probability `p`, the rest scaled by 1 / (1 − p).
pub(crate) fn dropout(h: &Tensor, p: f32, rng: &mut rand_chacha::ChaCha8Rng) -> Result<Tensor> {
    use rand::RngCore;
    let (shape, scale) = (h.shape().clone(), 1.0 / (1.0 - p));
    // Kept where a uniform u32 is at or past p's share of the range.
    let cut = (p as f64 * u32::MAX as f64) as u32;
    let out = with_slice(h, |hs| {
        hs.iter().map(|v| if rng.next_u32() >= cut { v * scale } else { 0.0 }).collect::<Vec<_>>()
    })?;
    Ok(Tensor::from_vec(out, shape, h.device())?)
}

pub(crate) fn col_sum(g: &Tensor) -> Result<Tensor> {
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

/// Products smaller than this many multiply-adds run on one thread: splitting them costs more
/// than it saves (measured: a 2 × 256 network at batch 256 updates 1.8× faster on one thread).
pub(crate) const PARALLEL_MIN_MACS: usize = 1 << 26;

thread_local! {
    static SERIAL: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// While alive, products on this thread run single-threaded (another thread has the other core).
pub(crate) struct SerialProducts(());

impl SerialProducts {
    pub(crate) fn enter() -> Self {
        SERIAL.with(|s| s.set(true));
        SerialProducts(())
    }
}

impl Drop for SerialProducts {
    fn drop(&mut self) {
        SERIAL.with(|s| s.set(false));
    }
}

/// A row-major matrix operand for [`gemm`]: data and the strides of a row step and a column step.
struct Operand<'a> {
    data: &'a [f32],
    row_stride: usize,
    col_stride: usize,
}

impl Operand<'_> {
    /// Elements a [rows, cols] matrix with these strides reaches.
    fn span(&self, rows: usize, cols: usize) -> usize {
        if rows == 0 || cols == 0 {
            0
        } else {
            (rows - 1) * self.row_stride + (cols - 1) * self.col_stride + 1
        }
    }
}

/// dst [m, n] = lhs [m, k] · rhs [k, n], plus `init` already in dst when given (bias rows).
/// Calls gemm directly: candle's matmul zero-fills its output first, which costs a pass and
/// fresh pages on every product.
fn gemm(m: usize, n: usize, k: usize, lhs: Operand, rhs: Operand, init: Option<&[f32]>) -> Vec<f32> {
    let mut dst: Vec<f32> = Vec::with_capacity(m * n);
    if let Some(row) = init {
        assert_eq!(row.len(), n, "bias length");
        for _ in 0..m {
            dst.extend_from_slice(row);
        }
    }
    let threads = num_threads();
    let parallel = threads > 1 && m * n * k >= PARALLEL_MIN_MACS && !SERIAL.with(|s| s.get());
    let parallelism = if parallel { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
    assert!(lhs.data.len() >= lhs.span(m, k), "lhs too short");
    assert!(rhs.data.len() >= rhs.span(k, n), "rhs too short");
    // SAFETY: the operands are in bounds (asserted above); dst has capacity m·n and gemm writes
    // every element (read_dst = false) or reads the initialized rows (read_dst = true) before
    // the length is set.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            init.is_some(),
            lhs.data.as_ptr(),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
        dst.set_len(m * n);
    }
    dst
}

/// A layer's forward product: x [B, in] · Wᵀ + b, W [out, in], then ReLU if `relu`.
pub(crate) fn linear(x: &Tensor, w: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    let (rows, fan_in) = x.dims2()?;
    let (fan_out, w_in) = w.dims2()?;
    if w_in != fan_in || b.dims() != [fan_out] {
        return Err(LearnerError::Weights(format!(
            "linear: input {:?}, weight {:?} and bias {:?} do not fit",
            x.dims(),
            w.dims(),
            b.dims()
        )));
    }
    let mut out = with_slice(b, |bias| {
        with_slice(x, |xs| {
            with_slice(w, |ws| {
                let lhs = Operand { data: xs, row_stride: fan_in, col_stride: 1 };
                // Wᵀ [in, out]: element (k, j) = W[j, k].
                let rhs = Operand { data: ws, row_stride: 1, col_stride: fan_in };
                gemm(rows, fan_out, fan_in, lhs, rhs, Some(bias))
            })
        })
    })???;
    if relu {
        out.iter_mut().for_each(|v| *v = v.max(0.0));
    }
    Ok(Tensor::from_vec(out, (rows, fan_out), x.device())?)
}

/// dx = g [B, out] · W [out, in].
pub(crate) fn input_grad(g: &Tensor, w: &Tensor) -> Result<Tensor> {
    let (rows, fan_out) = g.dims2()?;
    let (w_out, fan_in) = w.dims2()?;
    if w_out != fan_out {
        return Err(LearnerError::Weights(format!("input_grad: {:?} · {:?}", g.dims(), w.dims())));
    }
    let out = with_slice(g, |gs| {
        with_slice(w, |ws| {
            let lhs = Operand { data: gs, row_stride: fan_out, col_stride: 1 };
            let rhs = Operand { data: ws, row_stride: fan_in, col_stride: 1 };
            gemm(rows, fan_in, fan_out, lhs, rhs, None)
        })
    })??;
    Ok(Tensor::from_vec(out, (rows, fan_in), g.device())?)
}

/// dW = gᵀ [out, B] · x [B, in].
pub(crate) fn weight_grad(g: &Tensor, x: &Tensor) -> Result<Tensor> {
    let (rows, fan_out) = g.dims2()?;
    let (x_rows, fan_in) = x.dims2()?;
    if x_rows != rows {
        return Err(LearnerError::Weights(format!("weight_grad: {:?}ᵀ · {:?}", g.dims(), x.dims())));
    }
    let out = with_slice(g, |gs| {
        with_slice(x, |xs| {
            // gᵀ: element (i, k) = g[k, i].
            let lhs = Operand { data: gs, row_stride: 1, col_stride: fan_out };
            let rhs = Operand { data: xs, row_stride: fan_in, col_stride: 1 };
            gemm(fan_out, fan_in, rows, lhs, rhs, None)
        })
    })??;
    Ok(Tensor::from_vec(out, (fan_out, fan_in), g.device())?)
}

/// One hidden layer's LayerNorm, kept for its backward pass: the normalized values
/// n = (z − mean z) / σ [B, n] and 1 / σ per row, σ = √(var z + ε).
#[derive(Debug, Clone)]
pub(crate) struct Norm {
    pub(crate) n: Vec<f32>,
    pub(crate) inv_std: Vec<f32>,
    pub(crate) width: usize,
}

/// ReLU(LayerNorm(z)) over each row of z [B, n] (no learned scale or shift), and the norm.
/// Sums in 16 lanes: a plain `sum` adds one value after the other (float addition is not
/// reassociated), which is latency-bound; 16 independent sums vectorize.
fn lanes(n: usize, term: impl Fn(usize) -> f32) -> f32 {
    const L: usize = 16;
    let mut acc = [0f32; L];
    let full = n / L * L;
    for base in (0..full).step_by(L) {
        for (l, a) in acc.iter_mut().enumerate() {
            *a += term(base + l);
        }
    }
    acc.iter().sum::<f32>() + (full..n).map(term).sum::<f32>()
}

fn lane_sum(xs: &[f32]) -> f32 {
    lanes(xs.len(), |k| xs[k])
}

fn lane_sum_sq_dev(xs: &[f32], mean: f32) -> f32 {
    lanes(xs.len(), |k| (xs[k] - mean) * (xs[k] - mean))
}

fn lane_dot(a: &[f32], b: &[f32]) -> f32 {
    let b = &b[..a.len()];
    lanes(a.len(), |k| a[k] * b[k])
}

pub(crate) fn layer_norm_relu(z: &Tensor, eps: f32) -> Result<(Tensor, Norm)> {
    let (rows, width) = z.dims2()?;
    let (n, inv_std) = with_slice(z, |zs| {
        let mut n = Vec::with_capacity(zs.len());
        let mut inv_std = Vec::with_capacity(rows);
        for row in zs.chunks_exact(width) {
            let mean = lane_sum(row) / width as f32;
            let var = lane_sum_sq_dev(row, mean) / width as f32;
            let inv = 1.0 / (var + eps).sqrt();
            n.extend(row.iter().map(|v| (v - mean) * inv));
            inv_std.push(inv);
        }
        (n, inv_std)
    })?;
    let relu: Vec<f32> = n.iter().map(|v| v.max(0.0)).collect();
    Ok((Tensor::from_vec(relu, (rows, width), z.device())?, Norm { n, inv_std, width }))
}

/// dL/dz from dL/dn through n = (z − mean z) / σ, row by row:
/// dz = (dn − mean(dn) − n · mean(dn ⊙ n)) / σ.
pub(crate) fn layer_norm_grad(g: &Tensor, norm: &Norm) -> Result<Tensor> {
    let shape = g.shape().clone();
    let w = norm.width;
    let out = with_slice(g, |gs| {
        let mut out = Vec::with_capacity(gs.len());
        for ((gr, nr), inv) in gs.chunks_exact(w).zip(norm.n.chunks_exact(w)).zip(&norm.inv_std) {
            let mg = lane_sum(gr) / w as f32;
            let mgn = lane_dot(gr, nr) / w as f32;
            out.extend(gr.iter().zip(nr).map(|(g, n)| (g - mg - n * mgn) * inv));
        }
        out
    })?;
    Ok(Tensor::from_vec(out, shape, g.device())?)
}
