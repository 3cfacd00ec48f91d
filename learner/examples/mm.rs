use std::time::Instant;
use candle_core::{Device, Tensor};
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
fn time(name: &str, flop: f64, f: impl Fn() -> Tensor) {
    for _ in 0..3 { f(); }
    let n = 20; let s = Instant::now();
    for _ in 0..n { f(); }
    let dt = s.elapsed().as_secs_f64() / n as f64;
    println!("{name:28} {:6.2} ms {:6.1} GFLOPS", dt * 1e3, flop / dt / 1e9);
}
fn main() {
    let d = Device::Cpu;
    let x = Tensor::randn(0f32, 1., (1024, 512), &d).unwrap();
    let w = Tensor::randn(0f32, 1., (512, 512), &d).unwrap();
    let dy = Tensor::randn(0f32, 1., (1024, 512), &d).unwrap();
    let fl = 2.0 * 1024.0 * 512.0 * 512.0;
    time("fwd x·wT", fl, || x.matmul(&w.t().unwrap()).unwrap());
    time("fwd x·w (contig)", fl, || x.matmul(&w).unwrap());
    time("dX dy·w", fl, || dy.matmul(&w).unwrap());
    time("dW dyT·x", fl, || dy.t().unwrap().matmul(&x).unwrap());
    time("dW dyT(contig)·x", fl, || dy.t().unwrap().contiguous().unwrap().matmul(&x).unwrap());
    let b = Tensor::randn(0f32, 1., 512, &d).unwrap();
    time("bias add", 1024.0*512.0, || x.broadcast_add(&b).unwrap());
    time("relu", 1024.0*512.0, || x.relu().unwrap());
    time("sum over batch", 1024.0*512.0, || dy.sum_keepdim(0).unwrap());
    let x3 = Tensor::randn(0f32, 1., (2, 1024, 512), &d).unwrap();
    let w3 = Tensor::randn(0f32, 1., (2, 512, 512), &d).unwrap();
    time("batched 2x fwd", 2.0*fl, || x3.matmul(&w3).unwrap());
}
