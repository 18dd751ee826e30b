//! Throughput of the bf16 product (`dac::tensor::bf16`) against faer's f32
//! product at the update's shapes, one thread: GFLOP/s per shape and form,
//! medians of 7 rounds.
//!
//! cargo run --release --example gemm_bf16
use dac::tensor::{Rng, Tensor, bf16, product};
use faer::{Accum, MatRef, Par};
use std::time::Instant;

fn time(mut f: impl FnMut(), flops: f64) -> f64 {
    let mut rates = Vec::new();
    for _ in 0..7 {
        let reps = (2e9 / flops).clamp(3.0, 1e6) as usize;
        let t = Instant::now();
        for _ in 0..reps {
            f();
        }
        rates.push(flops * reps as f64 / t.elapsed().as_secs_f64() / 1e9);
    }
    rates.sort_by(f64::total_cmp);
    rates[3]
}

fn view(t: &Tensor<f32>, transposed: bool) -> MatRef<'_, f32> {
    if transposed {
        t.as_mat().transpose()
    } else {
        t.as_mat()
    }
}

fn main() {
    println!("bf16 path: {}", bf16::bf16_path());
    let mut rng = Rng::new(1);
    // (m, k, n, transpose lhs, transpose rhs): forward x W, backward dY W^T,
    // weight gradient H^T dY, the first layer, the last layer, acting.
    for (m, k, n, ta, tb) in [
        (2560, 256, 256, false, false),
        (2560, 256, 256, false, true),
        (256, 2560, 256, true, false),
        (2560, 48, 256, false, false),
        (2560, 256, 3, false, false),
        (256, 256, 256, false, false),
        (10, 256, 256, false, false),
    ] {
        let a = if ta {
            Tensor::<f32>::randn(k, m, &mut rng)
        } else {
            Tensor::randn(m, k, &mut rng)
        };
        let b = if tb {
            Tensor::<f32>::randn(n, k, &mut rng)
        } else {
            Tensor::randn(k, n, &mut rng)
        };
        let mut c = Tensor::<f32>::zeros(m, n);
        let flops = 2.0 * (m * k * n) as f64;
        let f32_rate = time(
            || {
                product(
                    c.as_mat_mut(),
                    Accum::Replace,
                    view(&a, ta),
                    view(&b, tb),
                    Par::Seq,
                )
            },
            flops,
        );
        let bf_rate = time(
            || bf16::product(c.as_mat_mut(), Accum::Replace, view(&a, ta), view(&b, tb)),
            flops,
        );
        println!(
            "{m}x{k}{} by {k}x{n}{}: f32 {f32_rate:.1} GFLOP/s, bf16 {bf_rate:.1} GFLOP/s ({:.2}x)",
            if ta { "^T" } else { "" },
            if tb { "^T" } else { "" },
            bf_rate / f32_rate
        );
    }
}
