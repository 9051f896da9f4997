//! Env-steps per second of the MPE port.
//!
//! An env-step is one `step` of every agent plus every agent's observation and default-character
//! reward (episodes reset when they end, and the resets are counted in). Actions are uniformly
//! random, drawn ahead of time. Two groups:
//!
//! * `single`: one environment on one thread, per scenario and action mode;
//! * `rayon_e64`: 64 independent copies stepped together with rayon, one step of each copy per
//!   call (a vectorised env as a learner drives it; throughput counts all 64);
//! * `rayon_e64_x25`: the same, 25 steps of each copy per call (amortises rayon's fork-join).
//!
//! `cargo bench -p eftb-mpe --bench mpe_step`

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::{Action, Env};
use eftb_mpe::{Kind, MpeConfig, MpeEnv};
use rayon::prelude::*;

const ACTION_TABLE: usize = 1024;

/// One environment with its action table, observation buffer and cursor.
struct Runner {
    env: Box<dyn Env>,
    actions: Vec<Vec<Action>>,
    obs: Vec<f32>,
    offsets: Vec<usize>,
    cursor: usize,
    episode: u64,
}

impl Runner {
    fn new(cfg: MpeConfig, seed: u64) -> Self {
        let mut env: Box<dyn Env> = Box::new(MpeEnv::new(cfg));
        env.reset(seed).unwrap();
        let mut rng = CheckRng::new(seed);
        let actions = (0..ACTION_TABLE)
            .map(|_| random_actions(env.as_ref(), &mut rng))
            .collect();
        let mut offsets = vec![0];
        for a in &env.spec().agents {
            offsets.push(offsets.last().unwrap() + a.observation.dim());
        }
        Self {
            obs: vec![0.0; *offsets.last().unwrap()],
            env,
            actions,
            offsets,
            cursor: 0,
            episode: seed,
        }
    }

    /// One env-step: step, every observation, every reward. Returns the reward sum.
    #[inline]
    fn env_step(&mut self) -> f32 {
        if self.env.is_finished() {
            self.episode += 1;
            self.env.reset(self.episode).unwrap();
        }
        self.env.step(&self.actions[self.cursor]).unwrap();
        self.cursor = (self.cursor + 1) % ACTION_TABLE;
        let mut r = 0.0;
        for i in 0..self.env.n_agents() {
            self.env
                .observe(i, &mut self.obs[self.offsets[i]..self.offsets[i + 1]]);
            r += self.env.default_reward(i);
        }
        r + self.obs[0]
    }
}

fn configs() -> Vec<(&'static str, MpeConfig)> {
    vec![
        ("spread_n3_discrete", MpeConfig::default_for(Kind::Spread)),
        (
            "spread_n3_continuous",
            MpeConfig::default_for(Kind::Spread).continuous(true),
        ),
        (
            "adversary_n2_discrete",
            MpeConfig::default_for(Kind::Adversary),
        ),
        ("tag_1v3_discrete", MpeConfig::default_for(Kind::Tag)),
        (
            "tag_1v3_continuous",
            MpeConfig::default_for(Kind::Tag).continuous(true),
        ),
    ]
}

fn single(c: &mut Criterion) {
    let mut g = c.benchmark_group("single");
    g.throughput(Throughput::Elements(1));
    for (name, cfg) in configs() {
        let mut r = Runner::new(cfg, 1);
        g.bench_function(name, |b| b.iter(|| black_box(r.env_step())));
    }
    g.finish();
}

fn rayon_group(c: &mut Criterion, group: &str, steps_per_call: usize) {
    const E: usize = 64;
    let mut g = c.benchmark_group(group);
    g.throughput(Throughput::Elements((E * steps_per_call) as u64));
    // One contiguous chunk of copies per thread: fewer, larger tasks.
    let min_len = E.div_ceil(rayon::current_num_threads());
    for (name, cfg) in configs() {
        let mut runners: Vec<Runner> = (0..E).map(|k| Runner::new(cfg.clone(), k as u64)).collect();
        g.bench_function(name, |b| {
            b.iter(|| {
                runners
                    .par_iter_mut()
                    .with_min_len(min_len)
                    .map(|r| (0..steps_per_call).map(|_| r.env_step()).sum::<f32>())
                    .sum::<f32>()
            })
        });
    }
    g.finish();
}

fn rayon_e64(c: &mut Criterion) {
    rayon_group(c, "rayon_e64", 1);
    rayon_group(c, "rayon_e64_x25", 25);
}

criterion_group!(benches, single, rayon_e64);
criterion_main!(benches);
