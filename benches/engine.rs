//! Engine micro-benchmarks (criterion): the products and passes the DAC
//! update is made of, at the official shapes (obs 17, act 6, 256 x 3 Mish).
//!
//! cargo bench --bench engine

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use dac::autograd::Tape;
use dac::nn::{EnsembleMlp, Mlp, ParamSet};
use dac::tensor::{Rng, Tensor, product};
use faer::{Accum, Par};

fn products(c: &mut Criterion) {
    let mut rng = Rng::new(0);
    // 2560 repeated next-state rows through a 256 x 256 layer.
    let x = Tensor::<f32>::randn(2560, 256, &mut rng);
    let w = Tensor::<f32>::randn(256, 256, &mut rng);
    let mut y = Tensor::<f32>::zeros(2560, 256);
    let flops = 2.0 * 2560.0 * 256.0 * 256.0;
    let mut g = c.benchmark_group("matmul");
    g.throughput(criterion::Throughput::Elements(flops as u64));
    g.bench_function("2560x256 by 256x256 f32", |b| {
        b.iter(|| {
            product(
                y.as_mat_mut(),
                Accum::Replace,
                black_box(&x).as_mat(),
                black_box(&w).as_mat(),
                Par::Seq,
            )
        })
    });
    g.finish();
}

fn mlp_passes(c: &mut Criterion) {
    let mut rng = Rng::new(1);
    let net = Mlp::<f32>::new(&[23, 256, 256, 256, 1], false, &mut rng);
    let x = Tensor::<f32>::randn(256, 23, &mut rng);
    c.bench_function("mlp forward, batch 256, 23-256x3-1 (tape-free)", |b| {
        b.iter(|| black_box(net.forward(black_box(&x))))
    });
    c.bench_function(
        "mlp forward+backward, batch 256 (tape, all gradients)",
        |b| {
            b.iter(|| {
                let mut tape = Tape::new();
                let xv = tape.leaf_ref(&x, false);
                let (y, vars) = net.forward_tape(&mut tape, xv, true);
                let l = tape.sum(y);
                let mut g = tape.backward(l);
                black_box(g.take_or_zeros(&vars, &net.shapes()))
            })
        },
    );
}

fn ensemble_input_grad(c: &mut Criterion) {
    let mut rng = Rng::new(2);
    let ens = EnsembleMlp::<f32>::new(10, &[23, 256, 256, 256, 1], false, &mut rng);
    let x = Tensor::<f32>::randn(256, 23, &mut rng);
    c.bench_function(
        "ensemble H=10 input gradient, batch 256 (tape, no weight grads)",
        |b| {
            b.iter(|| {
                let mut tape = Tape::new();
                let xv = tape.leaf_ref(&x, true);
                let (outs, _) = ens.forward_tape(&mut tape, xv, false);
                let mut acc = outs[0];
                for &o in &outs[1..] {
                    acc = tape.add(acc, o);
                }
                let l = tape.sum(acc);
                let mut g = tape.backward(l);
                black_box(g.take(xv))
            })
        },
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(4));
    targets = products, mlp_passes, ensemble_input_grad
}
criterion_main!(benches);
