//! The bridge parameters `eftb envs` documents with a range, checked in Rust before Python sees
//! them: `--param N=0` on a PettingZoo MPE scenario or `controlled_vehicles=0` on highway-env
//! would otherwise end in a Python traceback from deep inside the environment's constructor.
//! `known.rs` (with the `python` feature) prints these same rules. Keys without a rule go to Python unchecked.

use eftb_api::{EnvError, Params};

use crate::value::{parse_value, PyValue};

/// What a documented parameter accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// An integer >= 1.
    PositiveInt,
    /// An integer >= 0.
    NonNegativeInt,
    /// A number > 0.
    PositiveNumber,
    /// A number in [0, 1].
    UnitInterval,
    /// `true` or `false`.
    Bool,
}

impl Rule {
    /// How `eftb envs` and the errors describe it.
    pub fn text(self) -> &'static str {
        match self {
            Rule::PositiveInt => "positive integer",
            Rule::NonNegativeInt => "non-negative integer",
            Rule::PositiveNumber => "positive number",
            Rule::UnitInterval => "real in [0, 1]",
            Rule::Bool => "true or false",
        }
    }

    /// Whether the `--param` value `raw` (as [`parse_value`] reads it) is allowed.
    pub fn allows(self, raw: &str) -> bool {
        let v = parse_value(raw);
        let num = match v {
            PyValue::Int(i) => Some(i as f64),
            PyValue::Float(f) => Some(f),
            _ => None,
        };
        match self {
            Rule::PositiveInt => matches!(v, PyValue::Int(i) if i >= 1),
            Rule::NonNegativeInt => matches!(v, PyValue::Int(i) if i >= 0),
            Rule::PositiveNumber => num.is_some_and(|x| x.is_finite() && x > 0.0),
            Rule::UnitInterval => num.is_some_and(|x| (0.0..=1.0).contains(&x)),
            Rule::Bool => matches!(v, PyValue::Bool(_)),
        }
    }
}

const MPE_COMMON: [(&str, Rule); 2] = [
    ("max_cycles", Rule::PositiveInt),
    ("continuous_actions", Rule::Bool),
];

/// Every `smax/<map>`'s (the others it takes, `won_battle_bonus`, `observation_type` and
/// `attack_mode`, are checked by the adapter).
const SMAX: [(&str, Rule); 8] = [
    ("max_steps", Rule::PositiveInt),
    ("world_steps_per_env_step", Rule::PositiveInt),
    ("map_width", Rule::PositiveInt),
    ("map_height", Rule::PositiveInt),
    ("time_per_step", Rule::PositiveNumber),
    ("see_enemy_actions", Rule::Bool),
    ("walls_cause_death", Rule::Bool),
    ("enemy_shoots", Rule::Bool),
];

/// The documented parameters of bridge environment `id` (empty for ids `eftb envs` does not
/// list, except `controlled_vehicles`, which every highway-env multi-agent config takes).
pub fn rules(id: &str) -> Vec<(&'static str, Rule)> {
    // `pz/<module>:<ctor>` takes the module's keywords.
    let id = match id.strip_prefix("pz/") {
        Some(rest) => &id[..3 + rest.split(':').next().unwrap_or(rest).len()],
        None => id,
    };
    let mut v: Vec<(&'static str, Rule)> = match id {
        "pz/mpe2.simple_spread_v3" => vec![
            ("N", Rule::PositiveInt),
            ("local_ratio", Rule::UnitInterval),
        ],
        "pz/mpe2.simple_adversary_v3" => vec![("N", Rule::PositiveInt)],
        "pz/mpe2.simple_tag_v3" => vec![
            ("num_good", Rule::PositiveInt),
            ("num_adversaries", Rule::PositiveInt),
            ("num_obstacles", Rule::NonNegativeInt),
        ],
        "highway/highway-fast-v0" | "highway/highway-v0" => vec![
            ("controlled_vehicles", Rule::PositiveInt),
            ("vehicles_count", Rule::NonNegativeInt),
            ("lanes_count", Rule::PositiveInt),
            ("duration", Rule::PositiveNumber),
        ],
        _ if id.starts_with("highway/") => vec![("controlled_vehicles", Rule::PositiveInt)],
        _ if id.starts_with("smax/") => SMAX.to_vec(),
        _ => Vec::new(),
    };
    if id.starts_with("pz/mpe2.simple_") && !v.is_empty() {
        v.extend(MPE_COMMON);
    }
    v
}

/// The rule of parameter `key` of environment `id`, if documented.
pub fn rule(id: &str, key: &str) -> Option<Rule> {
    rules(id)
        .into_iter()
        .find(|(k, _)| *k == key)
        .map(|(_, r)| r)
}

/// Refuse a documented parameter outside its range, naming it, before Python sees it.
pub fn check(id: &str, params: &Params) -> Result<(), EnvError> {
    for (key, rule) in rules(id) {
        if let Some(raw) = params.get(key) {
            if !rule.allows(raw) {
                return Err(EnvError::InvalidParameter {
                    name: key.into(),
                    value: raw.clone(),
                    allowed: format!("a {}", rule.text()),
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(k: &str, v: &str) -> Params {
        [(k.to_string(), v.to_string())].into_iter().collect()
    }

    #[test]
    fn documented_positive_integers_are_checked_before_python() {
        let err = check("pz/mpe2.simple_spread_v3", &p("N", "0")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "parameter 'N' = '0' is invalid: a positive integer"
        );
        let err = check("highway/highway-fast-v0", &p("controlled_vehicles", "0")).unwrap_err();
        assert!(err.to_string().contains("'controlled_vehicles'"), "{err}");
        assert!(check("highway/roundabout-v0", &p("controlled_vehicles", "-1")).is_err());
        assert!(check("pz/mpe2.simple_tag_v3", &p("num_obstacles", "0")).is_ok());
        assert!(check("pz/mpe2.simple_tag_v3", &p("num_obstacles", "-1")).is_err());
        assert!(check("pz/mpe2.simple_tag_v3", &p("num_good", "1.5")).is_err());
        assert!(check("pz/mpe2.simple_spread_v3", &p("local_ratio", "1.5")).is_err());
        assert!(check("pz/mpe2.simple_spread_v3", &p("local_ratio", "0.25")).is_ok());
        assert!(check("pz/mpe2.simple_spread_v3:raw_env", &p("N", "0")).is_err());
        assert!(check("pz/mpe2.simple_spread_v3", &p("max_cycles", "0")).is_err());
        assert!(check("pz/mpe2.simple_spread_v3", &p("continuous_actions", "yes")).is_err());
        assert!(check("highway/highway-v0", &p("duration", "0")).is_err());
        assert!(check("highway/highway-v0", &p("duration", "12.5")).is_ok());
        assert!(check("smax/2s3z", &p("max_steps", "0")).is_err());
        assert!(check("smax/6h_vs_8z", &p("enemy_shoots", "1")).is_err());
        assert!(check("smax/2s3z", &p("time_per_step", "0.125")).is_ok());
        // Undocumented keys and environments go to Python as they are.
        assert!(check("pz/mpe2.simple_spread_v3", &p("render_mode", "none")).is_ok());
        assert!(check("pz/some.other_env", &p("N", "0")).is_ok());
    }
}
