//! Steps `driving/ring` with random actions (for profilers): `cargo run --release -p eftb-driving --example profile_step -- STEPS`.
use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::{Env, Params};
fn main() {
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
    let mut p = Params::new();
    p.insert("horizon".into(), "10000000".into());
    let mut e = eftb_driving::build("ring", &p).expect("builds");
    e.reset(1).expect("reset");
    let mut rng = CheckRng::new(7);
    let acts: Vec<_> = (0..4096).map(|_| random_actions(&e, &mut rng)).collect();
    let t = std::time::Instant::now();
    for k in 0..steps {
        e.step(&acts[k % 4096]).expect("step");
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "{steps} steps in {dt:.3} s: {:.0} env-steps/s",
        steps as f64 / dt
    );
}
