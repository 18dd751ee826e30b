//! Times `Agent::update` at the official settings (obs 17, act 6, B 256,
//! H 10, N_q 10, T 5, 256 x 3) on random data: a profiling aid.
//! `official_update [N] [reference]`: N updates, on the reference paths if asked.
use dac::dac::{Agent, DacConfig};
use dac::data::Batch;
use dac::tensor::{Rng, Tensor};
use std::time::Instant;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let cfg = DacConfig::default();
    let mut agent = Agent::<f32>::new(cfg, 0).unwrap();
    if std::env::args().nth(2).as_deref() == Some("reference") {
        agent.engine.paths = dac::dac::engine::Paths::Reference;
    }
    let mut rng = Rng::new(1);
    let b = Batch {
        s: Tensor::randn(256, 17, &mut rng),
        a: Tensor::rand_uniform(256, 6, -1.0, 1.0, &mut rng),
        r: Tensor::randn(256, 1, &mut rng),
        s2: Tensor::randn(256, 17, &mut rng),
        mask: Tensor::full(256, 1, 1.0),
    };
    agent.update(&b);
    let t = Instant::now();
    for _ in 0..n {
        agent.update(&b);
    }
    let dt = t.elapsed().as_secs_f64() / n as f64;
    println!("{:.1} ms/update, {:.2} updates/s", dt * 1e3, 1.0 / dt);
    let s = Tensor::<f32>::randn(1, 17, &mut rng);
    let t = Instant::now();
    for _ in 0..50 {
        agent.act(&s, &mut rng);
    }
    println!(
        "act one state: {:.2} ms",
        t.elapsed().as_secs_f64() / 50.0 * 1e3
    );
}
