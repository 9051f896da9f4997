//! `eftb envs`: every scenario with its spaces, reward components and parameters.

use anyhow::Result;
use eftb_api::{describe_box, Params};

use crate::registry;

/// `eftb envs [FILTER]`.
#[derive(clap::Args)]
pub struct Args {
    /// Show only scenarios whose id contains this text.
    pub filter: Option<String>,
}

/// What a learner or method can rely on: action masks, the global state, forking, restorable
/// state (probed: the state after a reset set back), and the optional capabilities.
pub fn capabilities(env: &mut dyn eftb_api::Env) -> Vec<String> {
    let yes = |b: bool| if b { "yes" } else { "no" };
    let mut v = vec![
        format!("action masks {}", yes(env.has_action_masks())),
        match env.spec().global_state_dim {
            Some(d) => format!("global state: the backend's own ({d} values)"),
            None => format!(
                "global state: the agents' observations concatenated ({} values)",
                env.spec().state_dim()
            ),
        },
        "forking yes (every backend)".to_string(),
    ];
    let restorable = env.reset(0).is_ok() && {
        let s = env.state();
        env.set_state(&s).is_ok()
    };
    v.push(format!("restorable state {}", yes(restorable)));
    let optional = env.capabilities();
    for (name, what) in [
        ("render", "rendering"),
        ("trace", "per-step trace"),
        ("kinematic", "kinematic imagination"),
        ("behaviour", "behaviour measures"),
    ] {
        v.push(format!("{what} {}", yes(optional.contains(&name))));
    }
    v
}

/// Print the scenarios (spaces, reward components, parameters), filtered.
pub fn run(args: Args) -> Result<()> {
    let all = registry::scenarios();
    let shown: Vec<_> = all
        .iter()
        .filter(|sc| {
            args.filter
                .as_ref()
                .is_none_or(|f| sc.id.contains(f.as_str()))
        })
        .collect();
    if shown.is_empty() {
        anyhow::bail!(
            "no scenario id contains '{}' (run `eftb envs` without a filter to list all {})",
            args.filter.as_deref().unwrap_or_default(),
            all.len()
        );
    }
    for sc in shown {
        println!("{}  {}", sc.id, sc.description);
        match sc.build(&Params::new()) {
            Ok(env) => {
                let spec = env.spec();
                println!(
                    "  agents: {}   max steps: {}   gamma: {}",
                    spec.n_agents(),
                    spec.max_steps,
                    spec.gamma
                );
                // Group agents of one team with identical spaces.
                let mut seen: Vec<(String, String, String, Vec<f32>)> = Vec::new();
                for a in &spec.agents {
                    let key = (
                        a.team.clone(),
                        describe_box(&a.observation),
                        a.action.describe(),
                        a.default_character.clone(),
                    );
                    if !seen.contains(&key) {
                        seen.push(key);
                    }
                }
                for (team, obs, act, c) in seen {
                    let count = spec.agents.iter().filter(|a| a.team == team).count();
                    println!("  {team} x{count}: observation {obs}; action {act}; default character {c:?}");
                }
                let fixed = spec.fixed_reward.as_deref().unwrap_or("none");
                println!(
                    "  reward components: {} (fixed term: {fixed})",
                    spec.reward_components.join(", ")
                );
            }
            Err(e) => println!("  (cannot build with defaults: {e})"),
        }
        if let Ok(mut env) = sc.build(&Params::new()) {
            println!("  capabilities: {}", capabilities(env.as_mut()).join("; "));
        }
        if !sc.params.is_empty() {
            println!("  parameters:");
            for p in &sc.params {
                println!(
                    "    {:<22} default {:<8} {}; {}",
                    p.name, p.default, p.allowed, p.description
                );
            }
        }
        println!();
    }
    Ok(())
}
