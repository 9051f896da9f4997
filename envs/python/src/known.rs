//! The bridge environments `eftb envs` lists. Any other `pz/<module>` or `highway/<id>` builds
//! too (the registry dispatches on the prefix); these are the ones the bridge is tested on.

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
    vec![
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
    ]
}
