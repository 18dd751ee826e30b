//! Milliseconds per training step of each bandit learner (docs/ALGORITHM.md
//! section 8 settings), as median, min and max over windows of 100 steps, one
//! learner at a time on an otherwise idle pool.
//!
//! cargo run --release --example bandit_timing -- [STEPS]
use std::cell::RefCell;
use std::time::Instant;

use dac::bandit::{BanditData, LEARNERS, train_learner};
use dac::tensor::Rng;

fn main() {
    let steps: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1000);
    let data = BanditData::generate(0, &mut Rng::new(0)).unwrap();
    println!("| learner | ms/step median | min | max |");
    println!("|---|---|---|---|");
    for (name, g) in LEARNERS {
        let last = RefCell::new(Instant::now());
        let windows = RefCell::new(Vec::new());
        let _ = train_learner(&data, g, steps, 1, &|_| {
            let now = Instant::now();
            let dt = now.duration_since(*last.borrow()).as_secs_f64();
            windows.borrow_mut().push(1e3 * dt / 100.0);
            *last.borrow_mut() = now;
        });
        let mut w = windows.into_inner();
        w.remove(0); // the first window includes start-up
        w.sort_by(f64::total_cmp);
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} |",
            w[w.len() / 2],
            w[0],
            w[w.len() - 1]
        );
    }
}
