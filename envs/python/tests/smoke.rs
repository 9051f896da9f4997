#![cfg(feature = "python")]
use eftb_api::{conformance, Env, Params};

#[test]
fn smoke() {
    let mut p = Params::new();
    p.insert("continuous_actions".into(), "true".into());
    let mut env = eftb_python::make("pz/mpe2.simple_spread_v3", &p).unwrap();
    println!("{:?}", env.spec());
    env.reset(1).unwrap();
    let mut rng = conformance::CheckRng::new(1);
    let a = conformance::random_actions(env.as_ref(), &mut rng);
    env.step(&a).unwrap();
    println!("{:?}", conformance::snapshot(env.as_ref()));
}
