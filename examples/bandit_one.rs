//! Trains one bandit learner (by name) for N steps: a profiling target.
use dac::dac::bandit::{LEARNERS, make_dataset, train_learner};
use dac::tensor::Rng;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "denoised".into());
    let steps: u64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let data = make_dataset(0, &mut Rng::new(0)).unwrap();
    let (_, g) = LEARNERS
        .iter()
        .find(|(n, _)| *n == name)
        .expect("a learner name");
    let t = std::time::Instant::now();
    let _ = train_learner(&data, *g, steps, 1, &|k, st| {
        if k % (steps / 10).max(100) == 0 {
            eprintln!(
                "{k}: eta {:.4} bc {:.3} guid {:.4} qloss {:.3} qnorm {:.3} |g| {:.4}",
                st.eta, st.bc_loss, st.guidance_loss, st.critic_loss, st.q_norm, st.grad_abs_mean
            );
        }
    });
    println!(
        "{name}: {:.2} ms/step",
        1e3 * t.elapsed().as_secs_f64() / steps as f64
    );
}
