//! Batched acting throughput at the official settings (a profiling aid):
//! `act_batch [N]` acts N times on 256 states.
use dac::dac::{Agent, DacConfig};
use dac::tensor::{Rng, Tensor};
use std::time::Instant;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let agent = Agent::<f32>::new(DacConfig::default(), 0).unwrap();
    let mut rng = Rng::new(1);
    let s = Tensor::<f32>::randn(256, 17, &mut rng);
    agent.act(&s, &mut rng);
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(agent.act(&s, &mut rng));
    }
    let dt = t.elapsed().as_secs_f64();
    println!("{:.0} states/s", 256.0 * n as f64 / dt);
}
