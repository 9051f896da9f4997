//! Named learner configurations (`--config preset=NAME`) and TOML configuration files
//! (`--config @FILE.toml`).
//!
//! A preset is a TOML file under `configs/` compiled into the binary, so `preset=eftm-td3` and
//! `@configs/eftm-td3.toml` give the same keys; `eftb algos` lists the presets of each learner.
//! Later `--config` arguments override a preset's keys.

use thiserror::Error;

/// One named configuration.
#[derive(Clone, Copy, Debug)]
pub struct Preset {
    /// What `--config preset=NAME` names.
    pub name: &'static str,
    /// The learners it applies to.
    pub algos: &'static [&'static str],
    /// One line for `eftb algos`.
    pub summary: &'static str,
    /// The TOML text (the file under `configs/`).
    pub toml: &'static str,
}

/// Every preset.
pub const PRESETS: &[Preset] = &[Preset {
    name: "eftm-td3",
    algos: &["eft", "td3"],
    summary: "the authors' RLlib TD3 (DongsuLeeTech/EFTM train_rllib.py): [64, 32], lr 1e-4, 15k random + 30k learning starts, noise 0.1 and lane-change epsilon decayed 1 -> 0.01 over 7.5M steps, PER (alpha 0.6, beta 0.4 -> 1, eps 1e-6); sources in configs/eftm-td3.toml",
    toml: include_str!("../configs/eftm-td3.toml"),
}];

/// Why a preset or a TOML configuration cannot be used.
#[derive(Debug, Error)]
pub enum PresetError {
    /// No preset of that name.
    #[error("--config preset={name}: no such preset; known: {known}")]
    Unknown {
        /// The name asked for.
        name: String,
        /// Every preset's name, comma-separated.
        known: String,
    },
    /// The preset exists but is not for this learner.
    #[error("--config preset={name}: for {algos}, not {algo}")]
    WrongAlgo {
        /// The preset's name.
        name: String,
        /// The learner being configured.
        algo: String,
        /// The learners the preset is for, comma-separated.
        algos: String,
    },
    /// The text does not parse as a TOML table.
    #[error("{what}: not a TOML table of KEY = VALUE ({detail})")]
    Toml {
        /// What the text is (a preset, or `@FILE.toml`), as the caller names it.
        what: String,
        /// The TOML parser's (or the JSON conversion's) message.
        detail: String,
    },
}

/// The presets for learner `algo`.
pub fn for_algo(algo: &str) -> impl Iterator<Item = &'static Preset> + '_ {
    PRESETS.iter().filter(move |p| p.algos.contains(&algo))
}

/// The TOML text `text` as a JSON object's text (what `--config` reads); `what` names it.
pub fn toml_to_json(text: &str, what: &str) -> Result<String, PresetError> {
    let table: toml::Table = toml::from_str(text).map_err(|e| PresetError::Toml {
        what: what.to_string(),
        detail: e.to_string().trim().to_string(),
    })?;
    let v = serde_json::to_value(table).map_err(|e| PresetError::Toml {
        what: what.to_string(),
        detail: e.to_string(),
    })?;
    Ok(v.to_string())
}

/// `--config preset=NAME` for learner `algo`: the preset's keys as a JSON object's text.
pub fn expand(name: &str, algo: &str) -> Result<String, PresetError> {
    let p = PRESETS
        .iter()
        .find(|p| p.name == name)
        .ok_or_else(|| PresetError::Unknown {
            name: name.to_string(),
            known: PRESETS
                .iter()
                .map(|p| p.name)
                .collect::<Vec<_>>()
                .join(", "),
        })?;
    if !p.algos.contains(&algo) {
        return Err(PresetError::WrongAlgo {
            name: name.to_string(),
            algo: algo.to_string(),
            algos: p.algos.join(", "),
        });
    }
    toml_to_json(p.toml, &format!("preset {name}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_preset_is_the_file_and_reads_as_json() {
        let j: serde_json::Value =
            serde_json::from_str(&expand("eftm-td3", "eft").unwrap()).unwrap();
        assert_eq!(j["hidden"], serde_json::json!([64, 32]));
        assert_eq!(j["learning_starts"], 30_000);
        assert_eq!(j["replay"], "prioritized");
        assert!(matches!(
            expand("eftm-td3", "qmix"),
            Err(PresetError::WrongAlgo { .. })
        ));
        assert!(matches!(
            expand("nope", "eft"),
            Err(PresetError::Unknown { .. })
        ));
    }
}
