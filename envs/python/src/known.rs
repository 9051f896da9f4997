//! The bridge environments `eftb envs` lists. Any other `pz/<module>`, `highway/<id>` or
//! `smax/<map>` builds too (the registry dispatches on the prefix); these are the ones the bridge
//! is tested on.

use eftb_api::{ParamSpec, Scenario};

use crate::documented::Rule;

fn bridge_params(pz: bool) -> Vec<ParamSpec> {
    let mut v = vec![ParamSpec::new(
        "bridge.gamma",
        if pz { "0.95" } else { "0.99" },
        "real in [0, 1]",
        "discount the learners use",
    )];
    if pz {
        v.push(ParamSpec::new(
            "bridge.max_steps",
            "(max_cycles)",
            "integer in 1..=10000000",
            "episode length, for envs without max_cycles",
        ));
    }
    v
}

fn mpe_common(v: &mut Vec<ParamSpec>) {
    v.push(ParamSpec::new(
        "max_cycles",
        25,
        Rule::PositiveInt.text(),
        "episode length",
    ));
    v.push(ParamSpec::new(
        "continuous_actions",
        false,
        Rule::Bool.text(),
        "Box(0,1,5) forces instead of Discrete(5) moves",
    ));
}

fn highway_params(
    controlled: usize,
    vehicles: usize,
    lanes: usize,
    duration: usize,
) -> Vec<ParamSpec> {
    let mut v = vec![
        ParamSpec::new(
            "controlled_vehicles",
            controlled,
            Rule::PositiveInt.text(),
            "agents (vehicles the policies drive)",
        ),
        ParamSpec::new(
            "vehicles_count",
            vehicles,
            Rule::NonNegativeInt.text(),
            "other (IDM) vehicles",
        ),
        ParamSpec::new("lanes_count", lanes, Rule::PositiveInt.text(), "lanes"),
        ParamSpec::new(
            "duration",
            duration,
            "positive number (seconds)",
            "episode length; steps = duration * policy_frequency",
        ),
        ParamSpec::new(
            "action",
            "discrete_meta",
            "discrete_meta, continuous or discrete",
            "per-agent action type (DiscreteMetaAction, ContinuousAction, DiscreteAction)",
        ),
    ];
    v.extend(bridge_params(false));
    v
}

/// `smax/<map>`'s parameters (SMAX's constructor keywords, with its defaults).
fn smax_params() -> Vec<ParamSpec> {
    vec![
        ParamSpec::new("max_steps", 100, Rule::PositiveInt.text(), "episode length"),
        ParamSpec::new(
            "won_battle_bonus",
            1.0,
            "finite number",
            "reward for winning (the default weight of the win component)",
        ),
        ParamSpec::new(
            "enemy_shoots",
            true,
            Rule::Bool.text(),
            "whether the heuristic enemy attacks",
        ),
        ParamSpec::new(
            "attack_mode",
            "closest",
            "closest or random",
            "the heuristic enemy's target choice",
        ),
        ParamSpec::new(
            "observation_type",
            "unit_list",
            "unit_list or conic",
            "SMAX's observation layout",
        ),
        ParamSpec::new(
            "see_enemy_actions",
            true,
            Rule::Bool.text(),
            "observations include enemies' last actions",
        ),
        ParamSpec::new(
            "walls_cause_death",
            true,
            Rule::Bool.text(),
            "units touching the map edge die",
        ),
        ParamSpec::new(
            "world_steps_per_env_step",
            8,
            Rule::PositiveInt.text(),
            "simulation steps per env step",
        ),
        ParamSpec::new(
            "time_per_step",
            0.0625,
            Rule::PositiveNumber.text(),
            "seconds per simulation step",
        ),
        ParamSpec::new("map_width", 32, Rule::PositiveInt.text(), "map width"),
        ParamSpec::new("map_height", 32, Rule::PositiveInt.text(), "map height"),
        ParamSpec::new(
            "bridge.gamma",
            "0.99",
            "real in [0, 1]",
            "discount the learners use",
        ),
    ]
}

/// The SMAX maps `eftb envs` lists (the paper's three; any other SMAX map name builds too).
pub const SMAX_LISTED: [(&str, &str); 3] = [
    ("smax/2s3z", "2 stalkers + 3 zealots vs the same"),
    (
        "smax/3s5z_vs_3s6z",
        "3 stalkers + 5 zealots vs 3 stalkers + 6 zealots",
    ),
    ("smax/6h_vs_8z", "6 hydralisks vs 8 zealots"),
];

/// The listed bridge scenarios.
pub fn scenarios() -> Vec<Scenario> {
    let mut spread = vec![
        ParamSpec::new("N", 3, Rule::PositiveInt.text(), "agents and landmarks"),
        ParamSpec::new(
            "local_ratio",
            0.5,
            Rule::UnitInterval.text(),
            "weight of the local (collision) reward",
        ),
    ];
    mpe_common(&mut spread);
    spread.extend(bridge_params(true));
    let mut adversary = vec![ParamSpec::new(
        "N",
        2,
        Rule::PositiveInt.text(),
        "good agents (and landmarks)",
    )];
    mpe_common(&mut adversary);
    adversary.extend(bridge_params(true));
    let mut tag = vec![
        ParamSpec::new("num_good", 1, Rule::PositiveInt.text(), "prey"),
        ParamSpec::new("num_adversaries", 3, Rule::PositiveInt.text(), "predators"),
        ParamSpec::new("num_obstacles", 2, Rule::NonNegativeInt.text(), "obstacles"),
    ];
    mpe_common(&mut tag);
    tag.extend(bridge_params(true));
    let mut v = vec![
        Scenario {
            id: "pz/mpe2.simple_spread_v3".into(),
            description: "mpe2 simple_spread through PettingZoo (Python; any constructor keyword)"
                .into(),
            params: spread,
            make: |p| crate::make("pz/mpe2.simple_spread_v3", p),
        },
        Scenario {
            id: "pz/mpe2.simple_adversary_v3".into(),
            description:
                "mpe2 simple_adversary through PettingZoo (Python; any constructor keyword)".into(),
            params: adversary,
            make: |p| crate::make("pz/mpe2.simple_adversary_v3", p),
        },
        Scenario {
            id: "pz/mpe2.simple_tag_v3".into(),
            description: "mpe2 simple_tag through PettingZoo (Python; any constructor keyword)"
                .into(),
            params: tag,
            make: |p| crate::make("pz/mpe2.simple_tag_v3", p),
        },
        Scenario {
            id: "highway/highway-fast-v0".into(),
            description: "highway-env highway-fast, multi-agent (Python; any config key)".into(),
            params: highway_params(1, 20, 3, 30),
            make: |p| crate::make("highway/highway-fast-v0", p),
        },
        Scenario {
            id: "highway/highway-v0".into(),
            description: "highway-env highway, multi-agent (Python; any config key)".into(),
            params: highway_params(1, 50, 4, 40),
            make: |p| crate::make("highway/highway-v0", p),
        },
    ];
    let smax_make: [eftb_api::MakeFn; 3] = [
        |p| crate::make(SMAX_LISTED[0].0, p),
        |p| crate::make(SMAX_LISTED[1].0, p),
        |p| crate::make(SMAX_LISTED[2].0, p),
    ];
    v.extend(
        SMAX_LISTED
            .iter()
            .zip(smax_make)
            .map(|((id, units), make)| Scenario {
                id: id.to_string(),
                description: format!(
                    "SMAC map through JaxMARL's SMAX, {units}, against SMAX's heuristic enemy \
             (Python + jax; any SMAX map as smax/<map>)"
                ),
                params: smax_params(),
                make,
            }),
    );
    v
}
