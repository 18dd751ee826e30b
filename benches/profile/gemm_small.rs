//! Throughput of faer's f32 product at the bandit's small shapes (m x 64
//! by 64 x 64), one thread: GFLOP/s per shape.
//!
//! cargo run --release --example gemm_small
use dac::tensor::{Rng, Tensor, product};
use faer::{Accum, Par};
use std::time::Instant;

fn main() {
    let mut rng = Rng::new(1);
    for (m, k, n) in [
        (64, 64, 64),
        (128, 64, 64),
        (64, 64, 2),
        (64, 2, 64),
        (6400, 64, 64),
    ] {
        let a = Tensor::<f32>::randn(m, k, &mut rng);
        let b = Tensor::<f32>::randn(k, n, &mut rng);
        let mut c = Tensor::<f32>::zeros(m, n);
        let reps = (200_000_000 / (m * k * n)).max(10);
        let t = Instant::now();
        for _ in 0..reps {
            product(
                c.as_mat_mut(),
                Accum::Replace,
                a.as_mat(),
                b.as_mat(),
                Par::Seq,
            );
        }
        let dt = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "{m}x{k} by {k}x{n}: {:.2} us, {:.1} GFLOP/s",
            dt * 1e6,
            2.0 * (m * k * n) as f64 / dt / 1e9
        );
    }
    // transposed lhs (weight gradient shape): (64 x 6400) by (6400 x 64)
    let a = Tensor::<f32>::randn(6400, 64, &mut rng);
    let b = Tensor::<f32>::randn(6400, 64, &mut rng);
    let mut c = Tensor::<f32>::zeros(64, 64);
    let t = Instant::now();
    for _ in 0..200 {
        product(
            c.as_mat_mut(),
            Accum::Replace,
            a.as_mat().transpose(),
            b.as_mat(),
            Par::Seq,
        );
    }
    let dt = t.elapsed().as_secs_f64() / 200.0;
    println!(
        "6400x64^T by 6400x64: {:.2} us, {:.1} GFLOP/s",
        dt * 1e6,
        2.0 * (6400 * 64 * 64) as f64 / dt / 1e9
    );
    // Mish with its derivative over one 64 x 64 block.
    use dac::tensor::Float;
    let x = Tensor::<f32>::randn(64, 64, &mut rng);
    let (mut y, mut d) = (x.clone(), x.clone());
    let t = Instant::now();
    for _ in 0..20000 {
        f32::k_mish_with_grad(y.data_mut(), d.data_mut(), x.data());
    }
    let dt = t.elapsed().as_secs_f64() / 20000.0;
    println!(
        "mish_with_grad 4096: {:.2} us, {:.3} ns/element",
        dt * 1e6,
        dt * 1e9 / 4096.0
    );
}
