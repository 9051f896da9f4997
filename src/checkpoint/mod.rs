//! One versioned checkpoint file (JSON) for every learner: the algorithm's name and
//! configuration, its policy (one network per team, in the learner's own layout), the rest of its
//! state (critics, mixers), and everything they belong to (backend and scenario, every agent's
//! spaces, reward components, characters and society, the commit that built them). Loading one
//! against a different environment is a clear error naming what differs.
//!
//! Version 1 files (TD3 / EFT checkpoints from before the learner registry) still load: they are
//! converted in memory to version 2.

use std::path::Path;

use eftb_api::{ActionSpace, BoxSpace, EnvSpec};
use eftb_baselines::nn::Mlp;
use eftb_baselines::registry::{self, AlgoEntry, V1Parts};
use eftb_baselines::runner::{Characters, Society};
use eftb_baselines::{CharacterSpace, Learner, Policy};
use serde::{Deserialize, Serialize};
use serde_json::Value;

mod fingerprint;

/// The file's format tag and current version.
pub const FORMAT: &str = "eftb-checkpoint";
/// The version this build writes; it reads this one and 1 (upgraded in memory).
pub const VERSION: u32 = 2;

pub use fingerprint::{AgentShape, EnvFingerprint, FREE_PARAMS, POPULATION_PARAMS};

/// The commit this binary was built from (`-dirty` when the tree had changes).
pub fn build_commit() -> &'static str {
    option_env!("EFTB_GIT_COMMIT").unwrap_or("unknown")
}

/// A learner's checkpoint, `DIR/checkpoint.json` of `eftb train --out DIR` (JSON, version [`VERSION`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Always [`FORMAT`]: a file without it is not a checkpoint.
    pub format: String,
    /// [`VERSION`] once loaded (a version-1 file is upgraded when read).
    pub version: u32,
    /// The learner's registered name (`eftb algos`).
    pub algo: String,
    /// The commit of the binary that trained it ([`build_commit`]; `unknown` when not built from git).
    pub commit: String,
    /// The environment it was trained on; loading against another is a [`CheckpointError::Mismatch`].
    pub env: EnvFingerprint,
    /// The learner's resolved configuration.
    pub config: Value,
    /// The training seed.
    pub seed: u64,
    /// Training episodes completed.
    pub episodes: usize,
    /// Environment steps taken in training (joint steps of the whole society).
    pub env_steps: usize,
    /// Where the agents' characters came from during training.
    pub characters: Characters,
    /// The character space a character-conditioned policy was trained over (inference
    /// projects onto it, evaluation draws societies from it).
    pub character_space: Option<CharacterSpace>,
    /// The n-group society the learner was trained in (`eftb train --groups n`).
    pub society: Option<Society>,
    /// The policy, in the learner's layout (its registry entry loads it).
    pub policy: Value,
    /// The rest of the learner (critics, mixers, value functions).
    pub learner: Value,
}

/// Why a checkpoint cannot be read, or does not fit the environment it is loaded against.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read.
    #[error("reading checkpoint {path}: {detail}")]
    Io {
        /// The path as given.
        path: String,
        /// The I/O error's message.
        detail: String,
    },
    /// Not a checkpoint of this format (or a version-1 file that cannot be upgraded).
    #[error("checkpoint {path} is not an EFT-Bench checkpoint: {detail}")]
    Format {
        /// The path as given.
        path: String,
        /// What is wrong: not JSON, no `format` tag, or a field that does not fit the schema.
        detail: String,
    },
    /// A version this build does not read (neither 1 nor [`VERSION`]).
    #[error("checkpoint {path} has version {found}; this build reads versions 1 and {VERSION}")]
    Version {
        /// The path as given.
        path: String,
        /// The file's `version` (0 when it has none).
        found: u32,
    },
    #[error(
        "checkpoint does not fit environment `{env}`: {field} differs (checkpoint: {checkpoint}; environment: {actual})"
    )]
    /// The file is for another environment: the first field of [`EnvFingerprint`] that differs.
    Mismatch {
        /// The environment's id as it is now (`backend/scenario`).
        env: String,
        /// What differs, in words (e.g. `number of agents`).
        field: String,
        /// The checkpoint's value, as text.
        checkpoint: String,
        /// The environment's value, as text.
        actual: String,
    },
    /// The file parses but contradicts itself (agent records, character space, society, a null weight), or its learner is not registered.
    #[error("checkpoint is inconsistent: {0}")]
    Invalid(String),
}

/// The version-1 layout (TD3 / EFT only), converted on load: the fields every learner's file
/// has; the learner's own (configuration, policy, critics) its registry entry converts
/// ([`AlgoEntry::upgrade_v1`]).
#[derive(Deserialize)]
struct V1 {
    algo: String,
    commit: String,
    env: V1Env,
    character_space: CharacterSpace,
    seed: u64,
    episodes: usize,
    env_steps: usize,
}

#[derive(Deserialize)]
struct V1Env {
    id: String,
    backend: String,
    params: Vec<(String, String)>,
    n_agents: usize,
    observation: BoxSpace,
    action: ActionSpace,
    reward_components: Vec<String>,
    fixed_reward: Option<String>,
}

impl V1 {
    /// Read a version-1 file; the error is the detail of a [`CheckpointError::Format`].
    fn upgrade_file(v: &Value) -> Result<Checkpoint, String> {
        let v1: V1 = serde_json::from_value(v.clone()).map_err(|e| e.to_string())?;
        let upgrade = registry::find(&v1.algo)
            .map_err(|e| e.to_string())?
            .upgrade_v1
            .ok_or_else(|| format!("algorithm `{}` never wrote version 1", v1.algo))?;
        let parts = upgrade(v, v1.env.n_agents).map_err(|e| e.to_string())?;
        Ok(v1.upgrade(parts))
    }

    fn upgrade(self, parts: V1Parts) -> Checkpoint {
        let e = self.env;
        let agents = (0..e.n_agents)
            .map(|_| AgentShape {
                name: String::new(),
                team: String::new(),
                observation: e.observation.clone(),
                action: e.action.clone(),
            })
            .collect();
        Checkpoint {
            format: FORMAT.into(),
            version: VERSION,
            algo: self.algo,
            commit: self.commit,
            env: EnvFingerprint {
                id: e.id,
                backend: e.backend,
                params: e.params,
                n_agents: e.n_agents,
                agents,
                reward_components: e.reward_components,
                fixed_reward: e.fixed_reward,
            },
            config: parts.config,
            seed: self.seed,
            episodes: self.episodes,
            env_steps: self.env_steps,
            characters: Characters::Space {
                space: self.character_space.clone(),
            },
            character_space: Some(self.character_space),
            society: None,
            policy: parts.policy,
            learner: parts.learner,
        }
    }
}

/// The path (`policy.teams[0].actor.params[3]`) of the first `null` inside `v`.
fn first_null(v: &Value, at: &str) -> Option<String> {
    match v {
        Value::Null => Some(at.to_string()),
        Value::Array(xs) => xs
            .iter()
            .enumerate()
            .find_map(|(i, x)| first_null(x, &format!("{at}[{i}]"))),
        Value::Object(m) => m
            .iter()
            .find_map(|(k, x)| first_null(x, &format!("{at}.{k}"))),
        _ => None,
    }
}

impl Checkpoint {
    /// A checkpoint of `learner` trained on `spec`.
    #[allow(clippy::too_many_arguments)]
    pub fn of_learner(
        learner: &dyn Learner,
        spec: &EnvSpec,
        config: Value,
        seed: u64,
        characters: Characters,
        character_space: Option<CharacterSpace>,
        society: Option<Society>,
    ) -> Self {
        Self {
            format: FORMAT.into(),
            version: VERSION,
            algo: learner.algo().to_string(),
            commit: build_commit().into(),
            env: EnvFingerprint::of(spec),
            config,
            seed,
            episodes: learner.episodes(),
            env_steps: learner.env_steps(),
            characters,
            character_space,
            society,
            policy: learner.policy().to_json(),
            learner: learner.state_json(),
        }
    }

    /// Compact JSON of the whole file (what `eftb train` writes).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("checkpoint serialises")
    }

    /// Parse and validate (format, version, the learner, its policy); `path` names the source
    /// in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self, CheckpointError> {
        let format = |detail: String| CheckpointError::Format {
            path: path.into(),
            detail,
        };
        let v: Value = serde_json::from_str(text).map_err(|e| format(e.to_string()))?;
        if v.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(format(format!("missing \"format\": \"{FORMAT}\"")));
        }
        let found = v.get("version").and_then(|x| x.as_u64()).unwrap_or(0) as u32;
        let ck = match found {
            1 => V1::upgrade_file(&v).map_err(|e| format(format!("version 1: {e}")))?,
            VERSION => serde_json::from_value(v).map_err(|e| format(e.to_string()))?,
            _ => {
                return Err(CheckpointError::Version {
                    path: path.into(),
                    found,
                })
            }
        };
        ck.validate()?;
        Ok(ck)
    }

    /// Read `path` and [`Checkpoint::from_json`] it.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| CheckpointError::Io {
            path: p.clone(),
            detail: e.to_string(),
        })?;
        Self::from_json(&text, &p)
    }

    /// The learner's registry entry.
    pub fn entry(&self) -> Result<AlgoEntry, CheckpointError> {
        registry::find(&self.algo).map_err(|e| {
            CheckpointError::Invalid(format!("algorithm `{}` is not registered: {e}", self.algo))
        })
    }

    /// The policy, loaded by its learner's registry entry.
    pub fn load_policy(&self) -> Result<Box<dyn Policy>, CheckpointError> {
        let p = (self.entry()?.load_policy)(&self.policy).map_err(|e| {
            // JSON has no NaN or infinity: serde writes a non-finite weight as `null`.
            match first_null(&self.policy, "policy") {
                Some(at) => CheckpointError::Invalid(format!(
                    "{at} is null: a non-finite weight (NaN or infinity) was saved there; {e}"
                )),
                None => CheckpointError::Invalid(e.to_string()),
            }
        })?;
        if p.n_agents() != self.env.n_agents {
            return Err(CheckpointError::Invalid(format!(
                "the policy acts for {} agents, the environment record has {}",
                p.n_agents(),
                self.env.n_agents
            )));
        }
        for (i, a) in self.env.agents.iter().enumerate() {
            if p.obs_dim(i) != a.observation.dim() {
                return Err(CheckpointError::Invalid(format!(
                    "agent {i}: the policy reads {} observation values, the environment record has {}",
                    p.obs_dim(i),
                    a.observation.dim()
                )));
            }
        }
        let k = self.env.reward_components.len();
        if p.character_dim() != 0 && p.character_dim() != k {
            return Err(CheckpointError::Invalid(format!(
                "the policy takes {} character values, K = {k}",
                p.character_dim()
            )));
        }
        // A learner with a recurrent variant records it as `agent` (issue 26): its policy must
        // be the kind the configuration says.
        if let Some(kind) = self.config.get("agent").and_then(Value::as_str) {
            let saved = if p.is_recurrent() { "rnn" } else { "mlp" };
            if kind != saved {
                return Err(CheckpointError::Invalid(format!(
                    "config `agent` = \"{kind}\", but the saved policy is {} (`agent` = \"{saved}\"): \
                     a checkpoint loads only as the agent it was trained with",
                    if saved == "rnn" { "recurrent" } else { "a memoryless MLP" }
                )));
            }
        }
        Ok(p)
    }

    fn validate(&self) -> Result<(), CheckpointError> {
        if self.env.agents.len() != self.env.n_agents {
            return Err(CheckpointError::Invalid(format!(
                "{} agent records for {} agents",
                self.env.agents.len(),
                self.env.n_agents
            )));
        }
        let k = self.env.reward_components.len();
        if let Some(s) = &self.character_space {
            s.validate(Some(k))
                .map_err(|e| CheckpointError::Invalid(format!("character space: {e}")))?;
        }
        if let Some(s) = &self.society {
            if s.group_of.len() != self.env.n_agents
                || s.group_of.iter().any(|&g| g >= s.group_characters.len())
                || s.group_characters.iter().any(|c| c.len() != k)
            {
                return Err(CheckpointError::Invalid(
                    "society: groups do not fit the agents or K".into(),
                ));
            }
        }
        if let Some(critics) = self.learner.get("critics").and_then(|c| c.as_array()) {
            for (i, q) in critics.iter().enumerate() {
                let m: Mlp = serde_json::from_value(q.clone())
                    .map_err(|e| CheckpointError::Invalid(format!("critic {i}: {e}")))?;
                m.validate()
                    .map_err(|e| CheckpointError::Invalid(format!("critic {i}: {e}")))?;
            }
        }
        self.load_policy()?;
        Ok(())
    }

    /// The characters of the society the policy was trained in: the recorded society, or the
    /// recorded fixed characters, or `None` (each agent's default or a space).
    pub fn training_characters(&self) -> Option<Vec<Vec<f32>>> {
        match (&self.society, &self.characters) {
            (Some(s), _) => Some(s.characters()),
            (None, Characters::Fixed { characters }) => Some(characters.clone()),
            _ => None,
        }
    }

    /// Refuse an environment this checkpoint was not trained for. Parameters named in
    /// `free_params` (e.g. a horizon) may differ.
    pub fn check_env(&self, spec: &EnvSpec, free_params: &[&str]) -> Result<(), CheckpointError> {
        self.env.check(spec, free_params)
    }

    /// The policy, checked against `spec` and made to act for its agents: the recorded policy
    /// when the numbers of agents match ([`Checkpoint::check_env`]), else, when only the
    /// [`POPULATION_PARAMS`] differ and every agent of `spec` has a recorded agent of its team
    /// with the same spaces, the policy acting for the larger (or smaller) society
    /// ([`Policy::for_society`]). Refuses, naming the field, what the policy cannot act for.
    pub fn policy_for(
        &self,
        spec: &EnvSpec,
        free_params: &[&str],
    ) -> Result<Box<dyn Policy>, CheckpointError> {
        let p = self.load_policy()?;
        match self.env.society_map(spec, free_params)? {
            None => Ok(p),
            Some(map) => p.for_society(&map).ok_or_else(|| CheckpointError::Mismatch {
                env: spec.id.clone(),
                field: "number of agents".into(),
                checkpoint: self.env.n_agents.to_string(),
                actual: format!(
                    "{} (a `{}` policy acts only for as many agents as it was trained with: it reads who acts)",
                    spec.n_agents(),
                    self.algo
                ),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use eftb_api::toy::LineWorld;
    use eftb_api::Env;
    use eftb_baselines::LearnerSetup;

    /// An untrained `eft` learner for `env` from its registry entry (seed 3, characters from
    /// `space`), its defaults with `agent_id`; and its resolved configuration.
    fn eft(env: &LineWorld, space: &CharacterSpace, agent_id: bool) -> (Box<dyn Learner>, Value) {
        let entry = registry::find("eft").unwrap();
        let mut config = (entry.default_config)();
        config["agent_id"] = agent_id.into();
        let config = (entry.check_config)(&config).unwrap();
        let setup = LearnerSetup {
            config: config.clone(),
            seed: 3,
            characters: Characters::Space {
                space: space.clone(),
            },
            space: Some(space.clone()),
        };
        ((entry.new)(env.spec(), &setup).unwrap(), config)
    }

    fn ckpt(env: &LineWorld) -> Checkpoint {
        let space = CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap();
        let (eft, config) = eft(env, &space, false);
        let characters = Characters::Space {
            space: space.clone(),
        };
        Checkpoint::of_learner(&*eft, env.spec(), config, 3, characters, Some(space), None)
    }

    #[test]
    fn a_policy_loads_only_as_the_agent_its_config_names() {
        let env = LineWorld::new(2, 25);
        let mut ck = ckpt(&env);
        ck.load_policy().unwrap();
        // A memoryless policy under a config that says `agent = "rnn"` (an MLP checkpoint
        // loaded as a recurrent one) is refused, naming the key and both kinds.
        ck.config["agent"] = "rnn".into();
        let e = ck.load_policy().err().unwrap().to_string();
        assert!(
            e.contains("`agent` = \"rnn\"") && e.contains("`agent` = \"mlp\""),
            "{e}"
        );
        ck.config["agent"] = "mlp".into();
        ck.load_policy().unwrap();
    }

    #[test]
    fn round_trips_and_refuses_a_mismatched_env() {
        let env = LineWorld::new(2, 25);
        let ck = ckpt(&env);
        let back = Checkpoint::from_json(&ck.to_json(), "mem").unwrap();
        assert_eq!(back, ck);
        back.check_env(env.spec(), &[]).unwrap();
        // Three agents.
        let e = back
            .check_env(LineWorld::new(3, 25).spec(), &[])
            .unwrap_err();
        assert!(e.to_string().contains("number of agents"), "{e}");
        // Another horizon: refused unless max_steps is free, naming the parameter.
        let other = LineWorld::new(2, 50);
        let e = back.check_env(other.spec(), &[]).unwrap_err().to_string();
        assert!(e.contains("parameter(s) max_steps"), "{e}");
        assert!(
            e.contains("max_steps=25") && e.contains("max_steps=50"),
            "{e}"
        );
        back.check_env(other.spec(), &["max_steps"]).unwrap();
    }

    #[test]
    fn another_number_of_agents_needs_a_policy_that_can_act_for_them() {
        let env = LineWorld::new(2, 25);
        let ck = ckpt(&env);
        // The toy's observation grows with the number of agents: refused, naming the field.
        let e = ck
            .policy_for(LineWorld::new(3, 25).spec(), &[])
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("number of agents") && e.contains("observation size"),
            "{e}"
        );
        assert_eq!(ck.policy_for(env.spec(), &[]).unwrap().n_agents(), 2);
        // A TD3 actor without agent-id inputs acts for any number of its team's agents; one
        // that reads who acts does not.
        let p = ck.load_policy().unwrap();
        let wide = p.for_society(&[0, 1, 1, 0, 1]).unwrap();
        assert_eq!(wide.n_agents(), 5);
        let mut s = eftb_baselines::policy::Scratch::default();
        let o = vec![0.3f32; 3];
        let c = [0.5f32, 0.5];
        assert_eq!(
            wide.act(4, &o, &c, None, &mut s),
            p.act(1, &o, &c, None, &mut s)
        );
        let space = CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap();
        let (with_ids, _) = eft(&env, &space, true);
        assert!(with_ids.policy().for_society(&[0, 1, 1]).is_none());
    }

    #[test]
    fn refuses_other_files_versions_and_broken_weights() {
        let env = LineWorld::new(2, 25);
        let ck = ckpt(&env);
        let e = Checkpoint::from_json("{\"a\":1}", "x.json").unwrap_err();
        assert!(e.to_string().contains("not an EFT-Bench checkpoint"), "{e}");
        let mut v: Value = serde_json::from_str(&ck.to_json()).unwrap();
        v["version"] = 99.into();
        let e = Checkpoint::from_json(&v.to_string(), "x.json").unwrap_err();
        assert!(e.to_string().contains("version 99"), "{e}");
        let mut v: Value = serde_json::from_str(&ck.to_json()).unwrap();
        let params = v["policy"]["teams"][0]["actor"]["params"]
            .as_array_mut()
            .unwrap();
        params.truncate(10);
        let e = Checkpoint::from_json(&v.to_string(), "x.json").unwrap_err();
        assert!(e.to_string().contains("actor"), "{e}");
        let mut v: Value = serde_json::from_str(&ck.to_json()).unwrap();
        v["algo"] = "nosuch".into();
        let e = Checkpoint::from_json(&v.to_string(), "x.json").unwrap_err();
        assert!(e.to_string().contains("nosuch"), "{e}");
        let e = Checkpoint::load(Path::new("/nonexistent/ck.json")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/ck.json"), "{e}");
    }
}
