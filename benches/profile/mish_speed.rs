//! Times the fused bias + Mish kernel on a 2560 x 256 f32 block.
use dac::tensor::Float;
use std::time::Instant;
fn main() {
    let mut x: Vec<f32> = (0..2560 * 256)
        .map(|i| ((i % 977) as f32 / 977.0 - 0.5) * 12.0)
        .collect();
    let t = Instant::now();
    for _ in 0..200 {
        f32::k_bias_mish(&mut x, 0.001);
    }
    println!(
        "{:.2} ns/element",
        t.elapsed().as_secs_f64() / 200.0 / x.len() as f64 * 1e9
    );
}
