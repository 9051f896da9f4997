//! The contract as a backend outside this crate uses it: specs built from their required fields
//! only (`EnvSpec` and `AgentSpec` are `#[non_exhaustive]`, so a struct literal would not
//! compile here), and a spec's JSON pinned to what it was before the constructors existed.

use eftb_api::toy::LineWorld;
use eftb_api::{ActionSpace, AgentSpec, BoxSpace, DiscreteSpace, Env, EnvSpec};

#[test]
fn a_backend_names_only_the_required_fields() {
    let agents: Vec<AgentSpec> = ["red", "blue"]
        .iter()
        .map(|team| {
            AgentSpec::new(
                format!("{team}_0"),
                *team,
                BoxSpace::uniform(4, -1.0, 1.0),
                ActionSpace::continuous(BoxSpace::uniform(2, -1.0, 1.0)),
                vec![1.0, 0.0],
            )
        })
        .collect();
    let spec = EnvSpec::new("outside/duel", agents, ["hit", "dodge"], 100, 0.99);
    assert_eq!(spec.n_agents(), 2);
    assert_eq!(spec.n_components(), 2);
    assert_eq!(spec.reward_components, ["hit", "dodge"]);
    assert_eq!(spec.fixed_reward, None);
    assert!(spec.params.is_empty());
    assert_eq!(spec.global_state_dim, None);
    assert_eq!(spec.state_dim(), 8);
    assert_eq!(spec.teams().len(), 2);

    // Optional fields by name, and the public fields are still assignable.
    let mut spec = spec.with_global_state_dim(5);
    assert_eq!(spec.state_dim(), 5);
    spec.agents[1].action = ActionSpace::discrete(DiscreteSpace::new(3));
    spec.max_steps = 50;
    assert_eq!(spec.agents[1].action.discrete.map(|d| d.n), Some(3));
    // A pattern outside the crate names the fields it reads and ends with `..`.
    let EnvSpec { id, max_steps, .. } = &spec;
    assert_eq!((id.as_str(), *max_steps), ("outside/duel", 50));
}

/// `toy/line`'s spec as JSON, byte for byte as the struct literals wrote it before the
/// constructors (captured from the tree before this change).
#[test]
fn toy_spec_json_is_unchanged() {
    const BEFORE: &str = r#"{"id":"toy/line","agents":[{"name":"agent_0","team":"agent","observation":{"low":[-2.0,-2.0,-2.0],"high":[2.0,2.0,2.0]},"action":{"continuous":{"low":[-1.0],"high":[1.0]},"discrete":{"n":2,"start":0}},"default_character":[1.0,0.1]},{"name":"agent_1","team":"agent","observation":{"low":[-2.0,-2.0,-2.0],"high":[2.0,2.0,2.0]},"action":{"continuous":{"low":[-1.0],"high":[1.0]},"discrete":{"n":2,"start":0}},"default_character":[1.0,0.1]}],"reward_components":["progress","effort"],"fixed_reward":"boost_cost","max_steps":5,"gamma":0.95,"params":[["n","2"],["max_steps","5"]],"global_state_dim":null}"#;
    let env = LineWorld::new(2, 5);
    assert_eq!(serde_json::to_string(env.spec()).unwrap(), BEFORE);
    let back: EnvSpec = serde_json::from_str(BEFORE).unwrap();
    assert_eq!(&back, env.spec());
}
