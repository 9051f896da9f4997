//! One versioned checkpoint file (JSON): the trained policy and critics, and everything they
//! belong to (backend and scenario, observation and action spaces, reward components, character
//! space, hyperparameters, the commit that built them). Loading one against a different
//! environment is a clear error naming what differs.

use std::path::Path;

use eftb_api::{ActionSpace, BoxSpace, EnvSpec};
use eftb_baselines::nn::Mlp;
use eftb_baselines::td3::{Policy, Td3Config};
use eftb_baselines::CharacterSpace;
use serde::{Deserialize, Serialize};

/// The file's format tag and current version.
pub const FORMAT: &str = "eftb-checkpoint";
pub const VERSION: u32 = 1;

/// Scenario parameters that may differ between training and use: episode lengths change
/// neither the observation nor the action.
pub const FREE_PARAMS: &[&str] = &["horizon", "max_steps"];

/// The commit this binary was built from (`-dirty` when the tree had changes).
pub fn build_commit() -> &'static str {
    option_env!("EFTB_GIT_COMMIT").unwrap_or("unknown")
}

/// What a policy was trained on: enough to refuse a mismatched environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvFingerprint {
    /// `backend/scenario`.
    pub id: String,
    pub backend: String,
    pub params: Vec<(String, String)>,
    pub n_agents: usize,
    pub observation: BoxSpace,
    pub action: ActionSpace,
    pub reward_components: Vec<String>,
    pub fixed_reward: Option<String>,
}

impl EnvFingerprint {
    pub fn of(spec: &EnvSpec) -> Self {
        let a = &spec.agents[0];
        Self {
            id: spec.id.clone(),
            backend: spec.id.split('/').next().unwrap_or("").to_string(),
            params: spec.params.clone(),
            n_agents: spec.n_agents(),
            observation: a.observation.clone(),
            action: a.action.clone(),
            reward_components: spec.reward_components.clone(),
            fixed_reward: spec.fixed_reward.clone(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub format: String,
    pub version: u32,
    /// `eft` (multi-character TD3) or `td3` (plain TD3, no character input).
    pub algo: String,
    pub commit: String,
    pub env: EnvFingerprint,
    pub character_space: CharacterSpace,
    pub config: Td3Config,
    pub seed: u64,
    pub episodes: usize,
    pub env_steps: usize,
    pub policy: Policy,
    pub critics: Vec<Mlp>,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("reading checkpoint {path}: {detail}")]
    Io { path: String, detail: String },
    #[error("checkpoint {path} is not an EFT-Bench checkpoint: {detail}")]
    Format { path: String, detail: String },
    #[error("checkpoint {path} has version {found}; this build reads version {VERSION}")]
    Version { path: String, found: u32 },
    #[error(
        "checkpoint does not fit environment `{env}`: {field} differs (checkpoint: {checkpoint}; environment: {actual})"
    )]
    Mismatch {
        env: String,
        field: &'static str,
        checkpoint: String,
        actual: String,
    },
    #[error("checkpoint is inconsistent: {0}")]
    Invalid(String),
}

impl Checkpoint {
    pub fn new(
        algo: &str,
        spec: &EnvSpec,
        character_space: CharacterSpace,
        config: Td3Config,
        seed: u64,
        td3: &eftb_baselines::Td3,
    ) -> Self {
        Self {
            format: FORMAT.into(),
            version: VERSION,
            algo: algo.into(),
            commit: build_commit().into(),
            env: EnvFingerprint::of(spec),
            character_space,
            config,
            seed,
            episodes: td3.episodes(),
            env_steps: td3.env_steps(),
            policy: td3.policy.clone(),
            critics: td3.critics().to_vec(),
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("checkpoint serialises")
    }

    /// Parse and validate (format, version, network shapes); `path` names the source in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self, CheckpointError> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| CheckpointError::Format {
                path: path.into(),
                detail: e.to_string(),
            })?;
        if v.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(CheckpointError::Format {
                path: path.into(),
                detail: format!("missing \"format\": \"{FORMAT}\""),
            });
        }
        let found = v.get("version").and_then(|x| x.as_u64()).unwrap_or(0) as u32;
        if found != VERSION {
            return Err(CheckpointError::Version {
                path: path.into(),
                found,
            });
        }
        let ck: Checkpoint = serde_json::from_value(v).map_err(|e| CheckpointError::Format {
            path: path.into(),
            detail: e.to_string(),
        })?;
        ck.validate()?;
        Ok(ck)
    }

    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| CheckpointError::Io {
            path: p.clone(),
            detail: e.to_string(),
        })?;
        Self::from_json(&text, &p)
    }

    fn validate(&self) -> Result<(), CheckpointError> {
        let p = &self.policy;
        p.actor
            .validate()
            .map_err(|e| CheckpointError::Invalid(format!("actor: {e}")))?;
        if p.actor.input_dim() != p.input_dim() || p.actor.output_dim() != p.act_dim() {
            return Err(CheckpointError::Invalid(format!(
                "actor is {} -> {} but the policy needs {} -> {}",
                p.actor.input_dim(),
                p.actor.output_dim(),
                p.input_dim(),
                p.act_dim()
            )));
        }
        if p.obs_dim != self.env.observation.dim() {
            return Err(CheckpointError::Invalid(
                "observation size differs from env record".into(),
            ));
        }
        if p.char_dim != 0 && p.char_dim != self.env.reward_components.len() {
            return Err(CheckpointError::Invalid(
                "character size differs from K".into(),
            ));
        }
        self.character_space
            .validate(Some(self.env.reward_components.len()))
            .map_err(|e| CheckpointError::Invalid(e.to_string()))?;
        for (i, q) in self.critics.iter().enumerate() {
            q.validate()
                .map_err(|e| CheckpointError::Invalid(format!("critic {i}: {e}")))?;
        }
        Ok(())
    }

    /// Refuse an environment this checkpoint was not trained for. Parameters named in
    /// `free_params` (e.g. a horizon) may differ.
    pub fn check_env(&self, spec: &EnvSpec, free_params: &[&str]) -> Result<(), CheckpointError> {
        let now = EnvFingerprint::of(spec);
        let mism = |field: &'static str, c: String, a: String| {
            Err(CheckpointError::Mismatch {
                env: spec.id.clone(),
                field,
                checkpoint: c,
                actual: a,
            })
        };
        let ck = &self.env;
        if ck.id != now.id {
            return mism("scenario id", ck.id.clone(), now.id);
        }
        if ck.observation.dim() != now.observation.dim() {
            return mism(
                "observation size",
                ck.observation.dim().to_string(),
                now.observation.dim().to_string(),
            );
        }
        if ck.observation != now.observation {
            return mism(
                "observation bounds",
                eftb_api::describe_box(&ck.observation),
                eftb_api::describe_box(&now.observation),
            );
        }
        if ck.action != now.action {
            return mism("action space", ck.action.describe(), now.action.describe());
        }
        if ck.reward_components != now.reward_components {
            return mism(
                "reward components",
                ck.reward_components.join(","),
                now.reward_components.join(","),
            );
        }
        let keep = |ps: &[(String, String)]| -> Vec<(String, String)> {
            ps.iter()
                .filter(|(k, _)| !free_params.contains(&k.as_str()))
                .cloned()
                .collect()
        };
        let (a, b) = (keep(&ck.params), keep(&now.params));
        if a != b {
            let show = |v: &[(String, String)]| {
                v.iter()
                    .map(|(k, x)| format!("{k}={x}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            return mism("scenario parameters", show(&a), show(&b));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use eftb_api::toy::LineWorld;
    use eftb_api::Env;

    fn ckpt(env: &LineWorld) -> Checkpoint {
        let space = CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap();
        let td3 =
            eftb_baselines::Td3::new(env.spec(), space.clone(), Td3Config::default(), 3).unwrap();
        Checkpoint::new("eft", env.spec(), space, Td3Config::default(), 3, &td3)
    }

    #[test]
    fn round_trips_and_refuses_a_mismatched_env() {
        let env = LineWorld::new(2, 25);
        let ck = ckpt(&env);
        let back = Checkpoint::from_json(&ck.to_json(), "mem").unwrap();
        assert_eq!(back, ck);
        back.check_env(env.spec(), &[]).unwrap();
        // Three agents: a bigger observation.
        let e = back
            .check_env(LineWorld::new(3, 25).spec(), &[])
            .unwrap_err();
        assert!(e.to_string().contains("observation size"), "{e}");
        // Another horizon: refused unless max_steps is free.
        let other = LineWorld::new(2, 50);
        let e = back.check_env(other.spec(), &[]).unwrap_err();
        assert!(e.to_string().contains("max_steps=25"), "{e}");
        back.check_env(other.spec(), &["max_steps"]).unwrap();
    }

    #[test]
    fn refuses_other_files_versions_and_broken_weights() {
        let env = LineWorld::new(2, 25);
        let ck = ckpt(&env);
        let e = Checkpoint::from_json("{\"a\":1}", "x.json").unwrap_err();
        assert!(e.to_string().contains("not an EFT-Bench checkpoint"), "{e}");
        let mut v: serde_json::Value = serde_json::from_str(&ck.to_json()).unwrap();
        v["version"] = 99.into();
        let e = Checkpoint::from_json(&v.to_string(), "x.json").unwrap_err();
        assert!(e.to_string().contains("version 99"), "{e}");
        let mut broken = ck.clone();
        broken.policy.actor.params.truncate(10);
        let e = Checkpoint::from_json(&broken.to_json(), "x.json").unwrap_err();
        assert!(e.to_string().contains("actor"), "{e}");
        let e = Checkpoint::load(Path::new("/nonexistent/ck.json")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/ck.json"), "{e}");
    }
}
