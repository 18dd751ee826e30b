//! Times each bandit learner for a few hundred steps (a quick profile aid).
use dac::dac::bandit::{LEARNERS, make_dataset, train_learner};
use dac::tensor::Rng;
use std::time::Instant;

fn main() {
    let steps: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let data = make_dataset(0, &mut Rng::new(0)).unwrap();
    for (name, g) in LEARNERS {
        let t = Instant::now();
        train_learner(&data, g, steps, 1, &|_, _| {});
        let dt = t.elapsed().as_secs_f64();
        println!("{name:>9}: {:.2} ms/step", 1e3 * dt / steps as f64);
    }
}
