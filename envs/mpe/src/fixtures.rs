//! Recorded episodes: the file formats `eftb replay` and the mpe2 parity tests share, a loader,
//! a writer and a replayer. Nothing here is MPE-specific; it works on any [`Env`].
//!
//! A recorded episode `<name>` is four files in one folder:
//!
//! * `<name>.meta.json`: `{"scenario": "mpe/simple_spread", "params": {"N": "3", ...}, ...}`,
//!   the scenario id and its parameters (`KEY: VALUE` strings as `--param` takes them); other
//!   keys (seed, source) are informational.
//! * `<name>.state.json`: the initial state, as the backend's [`Env::state`] writes it (for MPE
//!   see [`crate::WorldState`]).
//! * `<name>.actions.csv`: header `step,agent,discrete,a0,a1,...`, one row per step and agent.
//!   `step` `t` (from 0) is the action taken in the state after `t` steps; `agent` is the
//!   agent's name (or its index); `discrete` is the discrete part (empty when the space has
//!   none); `a0..` the continuous part (empty cells when the space has none; as many columns as
//!   the widest continuous part).
//! * `<name>.expected.csv`: header `step,agent,reward,o0,o1,...`, one row per step and agent:
//!   step 0 is the initial observation with reward 0, step `t >= 1` the observation after `t`
//!   steps and the reward (default character) of step `t`. Columns beyond an agent's
//!   observation dimension are empty.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use eftb_api::{Action, Env, EnvError, EnvSpec, Params};
use serde::Deserialize;
use thiserror::Error;

/// What went wrong reading or replaying recorded episodes.
#[derive(Debug, Error)]
pub enum FixtureError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Json { path: PathBuf, reason: String },
    #[error("{file} line {line}: {reason}")]
    Csv {
        file: String,
        line: usize,
        reason: String,
    },
    #[error(transparent)]
    Env(#[from] EnvError),
}

fn csv_err(file: &str, line: usize, reason: impl Into<String>) -> FixtureError {
    FixtureError::Csv {
        file: file.to_string(),
        line,
        reason: reason.into(),
    }
}

/// Every agent's observation and default-character reward at one step.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRecord {
    pub rewards: Vec<f32>,
    pub observations: Vec<Vec<f32>>,
}

/// Record the current step of `env` (observations and default-character rewards).
pub fn record_step(env: &dyn Env) -> StepRecord {
    let spec = env.spec();
    StepRecord {
        rewards: (0..env.n_agents()).map(|i| env.default_reward(i)).collect(),
        observations: spec
            .agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let mut o = vec![0.0; a.observation.dim()];
                env.observe(i, &mut o);
                o
            })
            .collect(),
    }
}

/// Replay `actions` (one joint action per step) from the env's current state. Returns the
/// initial record (rewards 0) followed by one record per step.
pub fn replay(env: &mut dyn Env, actions: &[Vec<Action>]) -> Result<Vec<StepRecord>, EnvError> {
    let mut first = record_step(env);
    first.rewards.fill(0.0);
    let mut out = vec![first];
    for a in actions {
        env.step(a)?;
        out.push(record_step(env));
    }
    Ok(out)
}

fn agent_index(spec: &EnvSpec, cell: &str) -> Option<usize> {
    spec.agents.iter().position(|a| a.name == cell).or_else(|| {
        cell.parse::<usize>()
            .ok()
            .filter(|&i| i < spec.agents.len())
    })
}

fn agent_names(spec: &EnvSpec) -> String {
    spec.agents
        .iter()
        .map(|a| a.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Rows of a simple CSV (no quoting: every cell is a number or a name), with 1-based line
/// numbers, checking the header's first columns.
fn rows<'a>(
    file: &str,
    text: &'a str,
    leading: &[&str],
    prefix: char,
) -> Result<(usize, Vec<(usize, Vec<&'a str>)>), FixtureError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| csv_err(file, 1, "empty file"))?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols.len() < leading.len() || cols[..leading.len()] != *leading {
        return Err(csv_err(
            file,
            1,
            format!(
                "header must be {},{prefix}0,{prefix}1,...",
                leading.join(",")
            ),
        ));
    }
    for (k, c) in cols[leading.len()..].iter().enumerate() {
        if *c != format!("{prefix}{k}") {
            return Err(csv_err(
                file,
                1,
                format!(
                    "column {} is '{c}', expected '{prefix}{k}'",
                    leading.len() + k + 1
                ),
            ));
        }
    }
    let width = cols.len();
    let mut out = Vec::new();
    for (n, l) in lines {
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != width {
            return Err(csv_err(
                file,
                n + 1,
                format!("{} cells, the header has {width}", cells.len()),
            ));
        }
        out.push((n + 1, cells));
    }
    Ok((width - leading.len(), out))
}

fn parse_f32(file: &str, line: usize, col: &str, cell: &str) -> Result<f32, FixtureError> {
    cell.parse::<f32>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| {
            csv_err(
                file,
                line,
                format!("{col} = '{cell}' is not a finite number"),
            )
        })
}

/// Put a per-(step, agent) row into a dense `[step][agent]` table, refusing gaps and repeats.
fn place<T: Clone>(
    file: &str,
    table: &mut Vec<Vec<Option<T>>>,
    n_agents: usize,
    line: usize,
    step: usize,
    agent: usize,
    value: T,
) -> Result<(), FixtureError> {
    if step >= table.len() {
        table.resize(step + 1, vec![None; n_agents]);
    }
    if table[step][agent].is_some() {
        return Err(csv_err(
            file,
            line,
            format!("a second row for step {step}, agent {agent}"),
        ));
    }
    table[step][agent] = Some(value);
    Ok(())
}

fn dense<T>(
    file: &str,
    table: Vec<Vec<Option<T>>>,
    spec: &EnvSpec,
) -> Result<Vec<Vec<T>>, FixtureError> {
    table
        .into_iter()
        .enumerate()
        .map(|(t, row)| {
            row.into_iter()
                .enumerate()
                .map(|(i, v)| {
                    v.ok_or_else(|| {
                        csv_err(
                            file,
                            0,
                            format!("no row for step {t}, agent {}", spec.agents[i].name),
                        )
                    })
                })
                .collect()
        })
        .collect()
}

/// Parse an actions CSV (see the [module docs](self)) into one joint action per step, each
/// checked against the spaces.
pub fn parse_actions_csv(
    file: &str,
    text: &str,
    spec: &EnvSpec,
) -> Result<Vec<Vec<Action>>, FixtureError> {
    let (n_cont, rows) = rows(file, text, &["step", "agent", "discrete"], 'a')?;
    let n = spec.agents.len();
    let mut table: Vec<Vec<Option<Action>>> = Vec::new();
    for (line, cells) in rows {
        let step: usize = cells[0].parse().map_err(|_| {
            csv_err(
                file,
                line,
                format!("step = '{}' is not a step number", cells[0]),
            )
        })?;
        let agent = agent_index(spec, cells[1]).ok_or_else(|| {
            csv_err(
                file,
                line,
                format!("agent = '{}' is not one of {}", cells[1], agent_names(spec)),
            )
        })?;
        let space = &spec.agents[agent].action;
        let discrete =
            match (cells[2], space.discrete) {
                ("", None) => None,
                ("", Some(d)) => {
                    return Err(csv_err(
                        file,
                        line,
                        format!(
                            "discrete is empty; agent {} needs one in {{{}..{}}}",
                            cells[1],
                            d.min(),
                            d.max()
                        ),
                    ))
                }
                (c, _) => Some(c.parse::<i32>().map_err(|_| {
                    csv_err(file, line, format!("discrete = '{c}' is not an integer"))
                })?),
            };
        let dim = space.continuous_dim();
        if dim > n_cont {
            return Err(csv_err(
                file,
                line,
                format!("agent {} has a continuous action of length {dim}, the file has {n_cont} a-columns", cells[1]),
            ));
        }
        let mut continuous = Vec::with_capacity(dim);
        for k in 0..n_cont {
            let cell = cells[3 + k];
            if k < dim {
                continuous.push(parse_f32(file, line, &format!("a{k}"), cell)?);
            } else if !cell.is_empty() {
                return Err(csv_err(
                    file,
                    line,
                    format!(
                        "a{k} must be empty: agent {} has {dim} continuous values",
                        cells[1]
                    ),
                ));
            }
        }
        let action = Action::new(continuous, discrete);
        space
            .check(agent, &action)
            .map_err(|e| csv_err(file, line, e.to_string()))?;
        place(file, &mut table, n, line, step, agent, action)?;
    }
    dense(file, table, spec)
}

/// Parse a trajectory CSV (`step,agent,reward,o0,...`, see the [module docs](self)).
pub fn parse_trajectory_csv(
    file: &str,
    text: &str,
    spec: &EnvSpec,
) -> Result<Vec<StepRecord>, FixtureError> {
    let (n_obs, rows) = rows(file, text, &["step", "agent", "reward"], 'o')?;
    let n = spec.agents.len();
    let mut table: Vec<Vec<Option<(f32, Vec<f32>)>>> = Vec::new();
    for (line, cells) in rows {
        let step: usize = cells[0].parse().map_err(|_| {
            csv_err(
                file,
                line,
                format!("step = '{}' is not a step number", cells[0]),
            )
        })?;
        let agent = agent_index(spec, cells[1]).ok_or_else(|| {
            csv_err(
                file,
                line,
                format!("agent = '{}' is not one of {}", cells[1], agent_names(spec)),
            )
        })?;
        let reward = parse_f32(file, line, "reward", cells[2])?;
        let dim = spec.agents[agent].observation.dim();
        if dim > n_obs {
            return Err(csv_err(
                file,
                line,
                format!(
                    "agent {} observes {dim} values, the file has {n_obs} o-columns",
                    cells[1]
                ),
            ));
        }
        let mut obs = Vec::with_capacity(dim);
        for k in 0..n_obs {
            let cell = cells[3 + k];
            if k < dim {
                obs.push(parse_f32(file, line, &format!("o{k}"), cell)?);
            } else if !cell.is_empty() {
                return Err(csv_err(
                    file,
                    line,
                    format!(
                        "o{k} must be empty: agent {} observes {dim} values",
                        cells[1]
                    ),
                ));
            }
        }
        place(file, &mut table, n, line, step, agent, (reward, obs))?;
    }
    Ok(dense(file, table, spec)?
        .into_iter()
        .map(|row| {
            let (rewards, observations) = row.into_iter().unzip();
            StepRecord {
                rewards,
                observations,
            }
        })
        .collect())
}

/// Write records as a trajectory CSV (`step,agent,reward,o0,...`). Numbers are written in the
/// shortest form that reads back to the same f32.
pub fn write_trajectory_csv(spec: &EnvSpec, records: &[StepRecord]) -> String {
    let width = spec
        .agents
        .iter()
        .map(|a| a.observation.dim())
        .max()
        .unwrap_or(0);
    let mut s = String::from("step,agent,reward");
    for k in 0..width {
        let _ = write!(s, ",o{k}");
    }
    s.push('\n');
    for (t, r) in records.iter().enumerate() {
        for (i, a) in spec.agents.iter().enumerate() {
            let _ = write!(s, "{t},{},{}", a.name, r.rewards[i]);
            for k in 0..width {
                match r.observations[i].get(k) {
                    Some(v) => {
                        let _ = write!(s, ",{v}");
                    }
                    None => s.push(','),
                }
            }
            s.push('\n');
        }
    }
    s
}

/// Write joint actions as an actions CSV (`step,agent,discrete,a0,...`).
pub fn write_actions_csv(spec: &EnvSpec, actions: &[Vec<Action>]) -> String {
    let width = spec
        .agents
        .iter()
        .map(|a| a.action.continuous_dim())
        .max()
        .unwrap_or(0);
    let mut s = String::from("step,agent,discrete");
    for k in 0..width {
        let _ = write!(s, ",a{k}");
    }
    s.push('\n');
    for (t, joint) in actions.iter().enumerate() {
        for (i, a) in joint.iter().enumerate() {
            let _ = write!(s, "{t},{},", spec.agents[i].name);
            if let Some(d) = a.discrete {
                let _ = write!(s, "{d}");
            }
            for k in 0..width {
                match a.continuous.get(k) {
                    Some(v) => {
                        let _ = write!(s, ",{v}");
                    }
                    None => s.push(','),
                }
            }
            s.push('\n');
        }
    }
    s
}

/// `<name>.meta.json`.
#[derive(Clone, Debug, Deserialize)]
pub struct Meta {
    pub scenario: String,
    #[serde(default)]
    pub params: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    pub seed: Option<u64>,
    /// Any other keys.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

impl Meta {
    /// The parameters as `--param KEY=VALUE` strings.
    pub fn params(&self) -> Params {
        self.params
            .iter()
            .map(|(k, v)| {
                let v = match v {
                    serde_json::Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                (k.clone(), v)
            })
            .collect()
    }
}

/// One recorded episode, read from its four files.
#[derive(Clone, Debug)]
pub struct Fixture {
    pub name: String,
    pub meta: Meta,
    pub state: serde_json::Value,
    /// The two CSV files' text and names (parsed against a spec with [`Fixture::actions`] and
    /// [`Fixture::expected`]).
    actions_csv: (String, String),
    expected_csv: (String, String),
}

fn read(path: &Path) -> Result<String, FixtureError> {
    std::fs::read_to_string(path).map_err(|source| FixtureError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, FixtureError> {
    serde_json::from_str(&read(path)?).map_err(|e| FixtureError::Json {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

impl Fixture {
    /// Read `<dir>/<name>.{meta.json,state.json,actions.csv,expected.csv}`.
    pub fn load(dir: &Path, name: &str) -> Result<Self, FixtureError> {
        let file = |ext: &str| dir.join(format!("{name}.{ext}"));
        let actions_path = file("actions.csv");
        let expected_path = file("expected.csv");
        Ok(Self {
            name: name.to_string(),
            meta: read_json(&file("meta.json"))?,
            state: read_json(&file("state.json"))?,
            actions_csv: (actions_path.display().to_string(), read(&actions_path)?),
            expected_csv: (expected_path.display().to_string(), read(&expected_path)?),
        })
    }

    /// The joint actions, checked against `spec`.
    pub fn actions(&self, spec: &EnvSpec) -> Result<Vec<Vec<Action>>, FixtureError> {
        parse_actions_csv(&self.actions_csv.0, &self.actions_csv.1, spec)
    }

    /// The expected records (step 0 = the initial observation).
    pub fn expected(&self, spec: &EnvSpec) -> Result<Vec<StepRecord>, FixtureError> {
        parse_trajectory_csv(&self.expected_csv.0, &self.expected_csv.1, spec)
    }
}

/// The names of every recorded episode in `dir` (each `<name>.meta.json`), sorted.
pub fn list(dir: &Path) -> Result<Vec<String>, FixtureError> {
    let entries = std::fs::read_dir(dir).map_err(|source| FixtureError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut names = Vec::new();
    for e in entries {
        let e = e.map_err(|source| FixtureError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        if let Some(n) = e
            .file_name()
            .to_str()
            .and_then(|f| f.strip_suffix(".meta.json"))
        {
            names.push(n.to_string());
        }
    }
    names.sort();
    Ok(names)
}
