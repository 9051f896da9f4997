//! What the recurrent learners' tests on `toy/memory` share: the recall of a trained policy,
//! the check that a loaded policy acts as the trained one, and a registry check that must
//! refuse a configuration.

use eftb_api::toy::MemoryWorld;
use eftb_api::Env;
use eftb_baselines::runner::{run_episode, PolicyAgent};
use eftb_baselines::Policy;

/// Mean recall per agent of `policy` (deterministic) over 200 evaluation episodes of `steps`
/// steps, on seeds no training uses; the default character `[1]`, so the return is the recall.
pub fn recall(policy: &dyn Policy, env: &mut MemoryWorld, steps: usize) -> f32 {
    let chars = vec![vec![1.0]; env.spec().n_agents()];
    let mut agent = PolicyAgent::new(policy);
    let mut total = 0.0;
    for s in 0..200u64 {
        let out = run_episode(env, 1_000_000 + s, steps, &chars, &mut agent).unwrap();
        total += out.mean_return();
    }
    total / 200.0
}

/// `a` and `b` give the same returns and end in the same hidden states on 20 fresh episodes.
pub fn acts_alike(a: &dyn Policy, b: &dyn Policy, env: &mut MemoryWorld, steps: usize) {
    let chars = vec![vec![1.0]; env.spec().n_agents()];
    for s in 0..20u64 {
        let mut pa = PolicyAgent::new(a);
        let mut pb = PolicyAgent::new(b);
        let ra = run_episode(env, s, steps, &chars, &mut pa).unwrap();
        let rb = run_episode(env, s, steps, &chars, &mut pb).unwrap();
        assert_eq!(ra.returns, rb.returns);
        assert_eq!(pa.memory, pb.memory);
    }
}

/// The error of `algo`'s registry check on its defaults with `cfg`'s keys over them; panics
/// when the check accepts.
pub fn refused(algo: &str, cfg: serde_json::Value) -> String {
    let e = eftb_baselines::registry::find(algo).unwrap();
    let mut full = (e.default_config)();
    for (k, v) in cfg.as_object().unwrap() {
        full[k] = v.clone();
    }
    match (e.check_config)(&full) {
        Ok(_) => panic!("{algo} accepted {cfg}"),
        Err(err) => err.to_string(),
    }
}
