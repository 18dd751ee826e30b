//! Trains one bandit learner (by name) for N steps on a pool of T threads
//! (default 1), inside the pool as `dac bandit` does: a profiling target.
//!
//! cargo run --release --example bandit_one -- [LEARNER] [STEPS] [THREADS]
use dac::bandit::{BanditData, LEARNERS, train_learner};
use dac::tensor::Rng;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "denoised".into());
    let steps: u64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let threads: usize = std::env::args()
        .nth(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let data = BanditData::generate(0, &mut Rng::new(0)).unwrap();
    let (_, g) = LEARNERS
        .iter()
        .find(|(n, _)| *n == name)
        .expect("a learner name");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let t = std::time::Instant::now();
    pool.install(|| {
        let _ = train_learner(&data, *g, steps, 1, &|p| {
            if p.step % (steps / 10).max(100) == 0 {
                eprintln!("{}: loss {:.4}", p.step, p.loss);
            }
        });
    });
    println!(
        "{name}: {:.3} ms/step on {threads} thread(s)",
        1e3 * t.elapsed().as_secs_f64() / steps as f64
    );
}
