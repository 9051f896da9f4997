//! # eftb-mpe: the Multi-Particle Environments, ported from mpe2 1.1.1
//!
//! Three scenarios of PettingZoo's MPE (now the `mpe2` package), with mpe2 1.1.1's exact world
//! physics (f64, same operation order: damping 0.25, dt 0.1, unit mass, soft contact forces
//! `contact_force * k * logaddexp(0, -(d - d_min) / k)` with `contact_force = 100`, `k = 1e-3`,
//! sensitivity 5 or the agent's `accel`, speed caps), observation layouts, rewards, initial-state
//! distribution and seeding (`reset(seed)` gives the same initial state as mpe2's
//! `env.reset(seed=seed)`: [`rng::NumpyRng`] is NumPy's PCG64 bit for bit). Parity with the real
//! mpe2 is tested against recorded episodes (`envs/mpe/tests/fixtures/`, recorded by
//! `scripts/record_mpe2_fixtures.py`) by the harness's `tests/mpe_parity.rs`, through the same
//! replay code as `eftb replay`.
//!
//! | id | agents (order) | observation | components (default character) |
//! |---|---|---|---|
//! | `mpe/simple_spread` | `agent_0..N-1` | `[vel, pos, landmark_i - pos, other_j - pos, zeros(2(N-1))]` (6N) | `distance` = -sum over landmarks of the nearest agent's distance (shared), `collision` = -(agents I overlap): `[1 - local_ratio, local_ratio]` |
//! | `mpe/simple_adversary` | `adversary_0, agent_0..N-1` | good: `[goal - pos, landmark_i - pos, other_j - pos]`; adversary: the same without the goal | `good_distance` = -(nearest good agent's distance to the goal), `adversary_distance` = +(the adversary's distance to the goal), both shared: good `[1, 1]`, adversary `[0, -1]` |
//! | `mpe/simple_tag` | `adversary_0..A-1, agent_0..G-1` | `[vel, pos, obstacle_i - pos, other_j - pos, good_j vel (others)]` | `tag`: good -10 per adversary touching it, adversary +10 per touching (good, adversary) pair; `boundary` = -sum_d bound(abs(pos_d)): good `[1, 1]`, adversary `[1, 0]` |
//!
//! Actions: `continuous_actions=false` is `DiscreteSpace::new(5)` (`no_action, left, right, down,
//! up`); `true` is `Box(0, 1)^5` with force `(a[2] - a[1], a[4] - a[3]) * sensitivity`, as mpe2.
//! The null action is discrete 0 / the zero vector. Every agent sees every other agent. The
//! episode is truncated after `max_cycles` steps; nothing terminates early. The state layout of
//! [`eftb_api::Env::state`] is [`WorldState`].
//!
//! Centralised-training views: the global state is the contract's default, every agent's
//! observation concatenated in agent order, which is exactly mpe2's `state()` (`SimpleEnv.state`
//! concatenates `scenario.observation` of every possible agent, as float32, and its
//! `state_space` has the sum of the observation sizes). Episode metrics
//! ([`eftb_api::Env::episode_metrics`]): simple_spread `collisions` (colliding agent pairs summed
//! over the steps) and `occupied_landmarks` (landmarks with an agent within 0.1 now, mpe2's
//! `benchmark_data` rule); simple_tag `tags` (touching adversary/good pairs summed over the steps);
//! simple_adversary none. No action masks.
//!
//! `step`, `observe` and the reward accessors allocate nothing (tested). Throughput:
//! `cargo bench -p eftb-mpe --bench mpe_step` (one thread, and 64 copies with rayon), and
//! `cargo run --release -p eftb-mpe --example raw_step` (simple_spread with `eftb.VecEnv`'s work per
//! env-step, for callgrind); mpe2's own figure on the same machine:
//! `.venv/bin/python scripts/bench_mpe2.py`. The hot path keeps mpe2's arithmetic where it shows
//! in the results and drops only work whose result is known exactly: a square root where only
//! the comparison or the minimum is used (sqrt is correctly rounded and monotone), contact pairs
//! far enough apart that their term underflows to zero, and `log1p(y)` for `y < 2^-54`, where
//! it is `y`.

#![warn(missing_docs)]

pub mod env;
pub mod rng;
pub mod world;

pub use env::{Kind, MpeConfig, MpeEnv, WorldState};

use eftb_api::{EnvError, ParamReader, ParamSpec, Params, Scenario};

const MAX_AGENTS: usize = 32;

fn common_params(specs: &mut Vec<ParamSpec>) {
    specs.push(ParamSpec::new(
        "max_cycles",
        25,
        "integer in 1..=100000",
        "steps until every agent is truncated",
    ));
    specs.push(ParamSpec::new(
        "continuous_actions",
        false,
        "true or false",
        "Box(0,1)^5 actions instead of Discrete(5)",
    ));
}

fn spread_params() -> Vec<ParamSpec> {
    let mut p = vec![
        ParamSpec::new("N", 3, "integer in 1..=32", "number of agents and of landmarks"),
        ParamSpec::new(
            "local_ratio",
            0.5,
            "real in [0, 1]",
            "weight of the local (collision) reward; the global (distance) reward gets 1 - local_ratio",
        ),
    ];
    common_params(&mut p);
    p
}

fn adversary_params() -> Vec<ParamSpec> {
    let mut p = vec![ParamSpec::new(
        "N",
        2,
        "integer in 1..=32",
        "number of good agents and of landmarks (one adversary)",
    )];
    common_params(&mut p);
    p
}

fn tag_params() -> Vec<ParamSpec> {
    let mut p = vec![
        ParamSpec::new(
            "num_good",
            1,
            "integer in 1..=32",
            "number of good agents (prey)",
        ),
        ParamSpec::new(
            "num_adversaries",
            3,
            "integer in 1..=32",
            "number of adversaries (predators)",
        ),
        ParamSpec::new(
            "num_obstacles",
            2,
            "integer in 0..=32",
            "number of obstacles",
        ),
    ];
    common_params(&mut p);
    p
}

fn read_common(r: &mut ParamReader<'_>, cfg: &mut MpeConfig) -> Result<(), EnvError> {
    cfg.max_cycles = r.usize("max_cycles", 1, 100_000)?;
    cfg.continuous_actions = r.bool("continuous_actions")?;
    Ok(())
}

/// Resolve user parameters for a scenario (unknown keys and out-of-range values are errors).
pub fn config_from_params(kind: Kind, params: &Params) -> Result<MpeConfig, EnvError> {
    let mut cfg = MpeConfig::default_for(kind);
    match kind {
        Kind::Spread => {
            let specs = spread_params();
            let mut r = ParamReader::new(params, &specs)?;
            cfg.n = r.usize("N", 1, MAX_AGENTS)?;
            cfg.local_ratio = r.float("local_ratio", 0.0, 1.0)?;
            read_common(&mut r, &mut cfg)?;
        }
        Kind::Adversary => {
            let specs = adversary_params();
            let mut r = ParamReader::new(params, &specs)?;
            cfg.n = r.usize("N", 1, MAX_AGENTS)?;
            read_common(&mut r, &mut cfg)?;
        }
        Kind::Tag => {
            let specs = tag_params();
            let mut r = ParamReader::new(params, &specs)?;
            cfg.num_good = r.usize("num_good", 1, MAX_AGENTS)?;
            cfg.num_adversaries = r.usize("num_adversaries", 1, MAX_AGENTS)?;
            cfg.num_obstacles = r.usize("num_obstacles", 0, MAX_AGENTS)?;
            read_common(&mut r, &mut cfg)?;
        }
    }
    Ok(cfg)
}

/// Build a scenario from user parameters.
pub fn make(kind: Kind, params: &Params) -> Result<MpeEnv, EnvError> {
    Ok(MpeEnv::new(config_from_params(kind, params)?))
}

/// The scenario for an id (`mpe/simple_spread`, ...), if it is one of ours.
pub fn kind_of(id: &str) -> Option<Kind> {
    [Kind::Spread, Kind::Adversary, Kind::Tag]
        .into_iter()
        .find(|k| k.id() == id)
}

/// The three MPE scenarios, for the harness's registry.
pub fn scenarios() -> Vec<Scenario> {
    vec![
        Scenario {
            id: Kind::Spread.id().into(),
            description: "mpe2 simple_spread_v3: N agents cover N landmarks, avoiding collisions"
                .into(),
            params: spread_params(),
            make: |p| Ok(Box::new(make(Kind::Spread, p)?)),
        },
        Scenario {
            id: Kind::Adversary.id().into(),
            description:
                "mpe2 simple_adversary_v3: N good agents hide the goal landmark from one adversary"
                    .into(),
            params: adversary_params(),
            make: |p| Ok(Box::new(make(Kind::Adversary, p)?)),
        },
        Scenario {
            id: Kind::Tag.id().into(),
            description:
                "mpe2 simple_tag_v3: slow adversaries chase fast good agents among obstacles".into(),
            params: tag_params(),
            make: |p| Ok(Box::new(make(Kind::Tag, p)?)),
        },
    ]
}
