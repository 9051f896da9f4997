//! Replaying an action sequence from an explicit initial state (`eftb replay`, parity tests).
//!
//! ## Input formats
//!
//! * **Initial state** (`STATE.json`): the backend's state JSON, exactly what [`Env::state`]
//!   writes (each backend documents its layout).
//! * **Actions** (`ACTIONS.csv`): header `step,agent,discrete,a0,a1,...`, one row per step and
//!   agent. `step` numbers the joint actions in the order they are applied (any increasing
//!   integers, e.g. 0..T-1); `agent` is the agent's index or name; `discrete` is the discrete part
//!   (empty when the action space has none); `a0..` are the continuous part (empty cells, or no
//!   such columns, when there is none). Every step must list every agent once.
//!
//! ## Output format
//!
//! `TRAJ.csv`: header `step,agent,reward,fixed,terminated,truncated,<one column per reward
//! component, named r_<component>>,o0,o1,...`. Step 0 holds the initial observations (rewards 0);
//! step t holds what each agent observes and receives after the t-th joint action. `reward` is
//! the default-character reward (the original environment's). Observation cells past an agent's
//! dimension are empty.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use eftb_api::{Action, Env, EnvSpec};

use crate::io::write_csv_atomic;

/// What one agent observed and received at one step.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryRow {
    /// 0 for the initial observation; t after the t-th joint action (`step` column).
    pub step: usize,
    /// The agent's index.
    pub agent: usize,
    /// The default-character reward (the original environment's); 0 at step 0.
    pub reward: f32,
    /// The fixed reward term (e.g. `r_fail`; 0 where the environment has none); 0 at step 0.
    pub fixed: f32,
    /// The agent's episode ended (the environment's terminal condition).
    pub terminated: bool,
    /// The agent's episode was cut off (the horizon).
    pub truncated: bool,
    /// The K reward components in the environment's order (`r_<component>` columns); zeros at step 0.
    pub components: Vec<f32>,
    /// What the agent observes now (`o0, o1, ...`; its own dimension).
    pub observation: Vec<f32>,
}

/// Parse an actions CSV (format in the [module docs](self)) against `spec`.
pub fn read_actions(path: &Path, spec: &EnvSpec) -> Result<Vec<Vec<Action>>> {
    let mut rdr = csv::Reader::from_path(path)
        .with_context(|| format!("reading actions file {}", path.display()))?;
    let header = rdr.headers()?.clone();
    let col = |name: &str| header.iter().position(|h| h.trim() == name);
    let step_col = col("step").context("actions CSV: missing column 'step'")?;
    let agent_col = col("agent").context("actions CSV: missing column 'agent'")?;
    let disc_col = col("discrete");
    let cont_cols: Vec<usize> = (0..).map_while(|k| col(&format!("a{k}"))).collect();
    let n = spec.n_agents();
    let mut steps: BTreeMap<i64, Vec<Option<Action>>> = BTreeMap::new();
    for (line, rec) in rdr.records().enumerate() {
        let rec = rec?;
        let row = line + 2;
        let field = |c: usize| rec.get(c).unwrap_or("").trim();
        let step: i64 = field(step_col)
            .parse()
            .with_context(|| format!("actions CSV row {row}: 'step' must be an integer"))?;
        let agent_s = field(agent_col);
        let agent = match agent_s.parse::<usize>() {
            Ok(i) if i < n => i,
            Ok(i) => bail!("actions CSV row {row}: agent {i} is out of range 0..{n}"),
            Err(_) => spec
                .agents
                .iter()
                .position(|a| a.name == agent_s)
                .with_context(|| {
                    format!(
                        "actions CSV row {row}: unknown agent '{agent_s}'; known: {}",
                        spec.agents
                            .iter()
                            .map(|a| a.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })?,
        };
        let aspec = &spec.agents[agent].action;
        let discrete = match disc_col.map(field).filter(|s| !s.is_empty()) {
            Some(s) => Some(s.parse::<i32>().with_context(|| {
                format!("actions CSV row {row}: 'discrete' must be an integer, got '{s}'")
            })?),
            None => None,
        };
        if let (Some(v), None) = (discrete, &aspec.discrete) {
            bail!(
                "actions CSV row {row}: column 'discrete' is {v}, but agent {agent}'s action space ({}) has no discrete part; leave the cell empty",
                aspec.describe()
            );
        }
        let dim = aspec.continuous_dim();
        // Cells past the agent's continuous dimension must be empty (other agents of a mixed
        // fleet may use those columns): a value there would otherwise be ignored silently.
        for (k, &c) in cont_cols.iter().enumerate().skip(dim) {
            if !field(c).is_empty() {
                let what = if dim == 0 {
                    "is discrete-only, it takes no continuous values".to_string()
                } else {
                    format!("takes {dim} continuous values (columns a0..a{})", dim - 1)
                };
                bail!(
                    "actions CSV row {row}: column 'a{k}' is '{}', but agent {agent}'s action space ({}) {what}; leave the cell empty",
                    field(c),
                    aspec.describe()
                );
            }
        }
        if dim > cont_cols.len() {
            bail!(
                "actions CSV row {row}: agent {agent} needs {dim} continuous values (columns a0..a{}), the file has {}",
                dim - 1,
                cont_cols.len()
            );
        }
        let continuous = cont_cols[..dim]
            .iter()
            .enumerate()
            .map(|(k, &c)| {
                field(c).parse::<f32>().with_context(|| {
                    format!(
                        "actions CSV row {row}: 'a{k}' must be a number, got '{}'",
                        field(c)
                    )
                })
            })
            .collect::<Result<Vec<f32>>>()?;
        let slot = steps.entry(step).or_insert_with(|| vec![None; n]);
        if slot[agent].is_some() {
            bail!("actions CSV row {row}: step {step} lists agent {agent} twice");
        }
        slot[agent] = Some(Action::new(continuous, discrete));
    }
    steps
        .into_iter()
        .map(|(step, slots)| {
            slots
                .into_iter()
                .enumerate()
                .map(|(i, a)| {
                    a.with_context(|| format!("actions CSV: step {step} has no row for agent {i}"))
                })
                .collect()
        })
        .collect()
}

fn snapshot(env: &dyn Env, step: usize, initial: bool, out: &mut Vec<TrajectoryRow>) {
    let spec = env.spec();
    for (i, a) in spec.agents.iter().enumerate() {
        let mut obs = vec![0.0; a.observation.dim()];
        env.observe(i, &mut obs);
        let st = env.status(i);
        let (components, reward, fixed) = if initial {
            (vec![0.0; spec.n_components()], 0.0, 0.0)
        } else {
            (
                env.reward_components(i).to_vec(),
                env.default_reward(i),
                env.fixed_reward(i),
            )
        };
        out.push(TrajectoryRow {
            step,
            agent: i,
            reward,
            fixed,
            terminated: st.terminated,
            truncated: st.truncated,
            components,
            observation: obs,
        });
    }
}

/// Start `env` from `init`, apply every joint action in turn, and record every agent's
/// observation and reward after each (step 0 = the initial observation).
pub fn replay(
    env: &mut dyn Env,
    init: &serde_json::Value,
    actions: &[Vec<Action>],
) -> Result<Vec<TrajectoryRow>> {
    env.set_state(init).context("initial state")?;
    let mut rows = Vec::with_capacity((actions.len() + 1) * env.n_agents());
    snapshot(env, 0, true, &mut rows);
    for (t, a) in actions.iter().enumerate() {
        env.step(a)
            .with_context(|| format!("replaying action step {t}"))?;
        snapshot(env, t + 1, false, &mut rows);
    }
    Ok(rows)
}

/// Write a trajectory CSV (format in the [module docs](self)).
pub fn write_trajectory(path: &Path, spec: &EnvSpec, rows: &[TrajectoryRow]) -> Result<()> {
    let max_obs = spec
        .agents
        .iter()
        .map(|a| a.observation.dim())
        .max()
        .unwrap_or(0);
    let mut header: Vec<String> = [
        "step",
        "agent",
        "reward",
        "fixed",
        "terminated",
        "truncated",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend(spec.reward_components.iter().map(|c| format!("r_{c}")));
    header.extend((0..max_obs).map(|k| format!("o{k}")));
    let records = rows.iter().map(|r| {
        let mut rec = vec![
            r.step.to_string(),
            r.agent.to_string(),
            r.reward.to_string(),
            r.fixed.to_string(),
            r.terminated.to_string(),
            r.truncated.to_string(),
        ];
        rec.extend(r.components.iter().map(f32::to_string));
        rec.extend(r.observation.iter().map(f32::to_string));
        rec.resize(header.len(), String::new());
        rec
    });
    write_csv_atomic(path, &header, records)
}

/// Read an initial state JSON file.
pub fn read_state(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading initial state {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use eftb_api::toy::LineWorld;

    #[test]
    fn replay_round_trip_on_toy() {
        let dir = std::env::temp_dir().join(format!("eftb-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut env = LineWorld::new(2, 5);
        env.reset(1).unwrap();
        let init = env.state();
        let csv = "step,agent,discrete,a0\n0,0,1,0.5\n0,agent_1,0,-0.25\n1,1,0,1\n1,0,0,0\n";
        let p = dir.join("a.csv");
        std::fs::write(&p, csv).unwrap();
        let acts = read_actions(&p, env.spec()).unwrap();
        assert_eq!(acts.len(), 2);
        assert_eq!(acts[0][1], Action::new(vec![-0.25], Some(0)));
        let rows = replay(&mut env, &init, &acts).unwrap();
        assert_eq!(rows.len(), 6);
        // Direct stepping gives the same numbers.
        let mut direct = LineWorld::new(2, 5);
        direct.set_state(&init).unwrap();
        direct.step(&acts[0]).unwrap();
        assert_eq!(rows[2].reward, direct.default_reward(0));
        assert_eq!(rows[2].fixed, -0.05);
        let out = dir.join("t.csv");
        write_trajectory(&out, env.spec(), &rows).unwrap();
        let text = std::fs::read_to_string(&out).unwrap();
        assert!(text.starts_with(
            "step,agent,reward,fixed,terminated,truncated,r_progress,r_effort,o0,o1,o2\n"
        ));

        std::fs::write(&p, "step,agent,discrete,a0\n0,0,1,0.5\n").unwrap();
        let e = read_actions(&p, env.spec()).unwrap_err().to_string();
        assert!(e.contains("no row for agent 1"), "{e}");
        std::fs::write(&p, "step,agent,discrete,a0\n0,7,1,0.5\n").unwrap();
        let e = read_actions(&p, env.spec()).unwrap_err().to_string();
        assert!(e.contains("out of range"), "{e}");
        std::fs::write(&p, "step,agent,discrete,a0\n0,0,1,abc\n").unwrap();
        let e = read_actions(&p, env.spec()).unwrap_err().to_string();
        assert!(e.contains("'a0' must be a number"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
