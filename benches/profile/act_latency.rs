//! Acting latency on one state at the official settings (a profiling aid):
//! `Agent::act` and a `FrozenPolicy` made once.
use dac::dac::policy::FrozenPolicy;
use dac::dac::{Agent, DacConfig};
use dac::tensor::{Rng, Tensor};
use std::time::Instant;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1000);
    let agent = Agent::<f32>::new(DacConfig::default(), 0).unwrap();
    let mut rng = Rng::new(1);
    let s = Tensor::<f32>::randn(1, 17, &mut rng);
    let policy = FrozenPolicy::new(&agent).expect("the default settings have a policy");
    let mut report = |what: &str, f: &mut dyn FnMut(&mut Rng)| {
        let mut lat: Vec<f64> = (0..n)
            .map(|_| {
                let t = Instant::now();
                f(&mut rng);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        lat.sort_by(f64::total_cmp);
        println!(
            "{what}: median {:.3} ms, p10 {:.3}, p90 {:.3}",
            lat[n / 2],
            lat[n / 10],
            lat[9 * n / 10]
        );
    };
    report("Agent::act, one state", &mut |r| {
        std::hint::black_box(agent.act(&s, r));
    });
    report("FrozenPolicy::act, one state", &mut |r| {
        std::hint::black_box(policy.act(&s, r));
    });
}
