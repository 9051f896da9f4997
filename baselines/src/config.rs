//! Learner configurations from the command line: `--config KEY=VALUE` (repeatable), or a JSON
//! object (`--config '{"batch_size": 64}'` or `--config @FILE`), over an algorithm's defaults.
//!
//! Every algorithm's configuration is a serde struct with defaults. Overrides are applied to its
//! JSON form: an unknown key is refused with the list of keys, a value is parsed by the type of
//! the default (number, integer, bool, list of numbers as `64,64`, optional number with `none`),
//! and the result is deserialised and validated by the algorithm itself.

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Value};

use crate::learner::LearnerError;

/// One hyperparameter as `eftb algos` lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigField {
    /// The configuration key (`--config KEY=VALUE`).
    pub key: String,
    /// The default, as `--config KEY=VALUE` would write it.
    pub default: String,
    /// One line of help from the algorithm's table; empty when it gives none.
    pub help: String,
}

/// The fields of a default configuration, with help texts from `help` (key, text).
pub fn fields(default: &Value, help: &[(&str, &str)]) -> Vec<ConfigField> {
    let mut out = Vec::new();
    if let Value::Object(m) = default {
        for (k, v) in m {
            out.push(ConfigField {
                key: k.clone(),
                default: show(v),
                help: help
                    .iter()
                    .find(|(h, _)| h == k)
                    .map_or(String::new(), |(_, t)| t.to_string()),
            });
        }
    }
    out
}

/// A JSON value as a `KEY=VALUE` value.
pub fn show(v: &Value) -> String {
    match v {
        Value::Null => "none".into(),
        Value::Array(a) => a.iter().map(show).collect::<Vec<_>>().join(","),
        Value::String(s) => s.clone(),
        // An f32 field widened to f64 prints as the f32 it is (5e-4, not 0.000500000023...).
        Value::Number(n) if n.is_f64() => {
            let v = n.as_f64().unwrap_or(f64::NAN);
            let f = v as f32;
            if f as f64 == v {
                f.to_string()
            } else {
                v.to_string()
            }
        }
        other => other.to_string(),
    }
}

fn bad(algo: &str, field: &str, allowed: impl Into<String>, value: &str) -> LearnerError {
    LearnerError::Config {
        algo: algo.into(),
        field: field.into(),
        allowed: allowed.into(),
        value: value.into(),
    }
}

/// Parse `text` as the same kind of value as `like`.
fn parse_like(algo: &str, key: &str, like: &Value, text: &str) -> Result<Value, LearnerError> {
    let t = text.trim();
    let number = |t: &str| -> Result<Value, LearnerError> {
        if let Ok(i) = t.parse::<i64>() {
            return Ok(Value::from(i));
        }
        match t.parse::<f64>() {
            Ok(f) if f.is_finite() => Ok(Value::from(f)),
            _ => Err(bad(algo, key, "a finite number", t)),
        }
    };
    match like {
        Value::Bool(_) => match t {
            "true" | "1" | "yes" | "on" => Ok(Value::Bool(true)),
            "false" | "0" | "no" | "off" => Ok(Value::Bool(false)),
            _ => Err(bad(algo, key, "true or false", t)),
        },
        // `none` for a number: the keys that are optional (`Option<f32>` with a numeric
        // default, e.g. mappo's `huber_delta`) take it; [`parse`] names a key that is not.
        Value::Number(_) if matches!(t, "none" | "null") => Ok(Value::Null),
        Value::Number(n) => {
            if n.is_f64() {
                number(t)
            } else {
                t.parse::<u64>()
                    .map(Value::from)
                    .or_else(|_| t.parse::<i64>().map(Value::from))
                    .map_err(|_| bad(algo, key, "an integer", t))
            }
        }
        Value::Array(items) => {
            if t.is_empty() {
                return Ok(Value::Array(Vec::new()));
            }
            let elem = items.first().cloned().unwrap_or(Value::from(0));
            t.split(',')
                .map(|p| parse_like(algo, key, &elem, p))
                .collect::<Result<Vec<_>, _>>()
                .map(Value::Array)
        }
        Value::Null => match t {
            "none" | "null" | "" => Ok(Value::Null),
            _ => number(t),
        },
        Value::String(_) => Ok(Value::String(t.to_string())),
        Value::Object(_) => {
            serde_json::from_str(t).map_err(|e| bad(algo, key, format!("a JSON object ({e})"), t))
        }
    }
}

/// Apply overrides (each `KEY=VALUE`, or a JSON object, or `@FILE` holding one) to `default`.
/// `read_file` reads `@FILE` arguments (the binary passes `std::fs::read_to_string`).
pub fn apply_overrides(
    algo: &str,
    default: &Value,
    overrides: &[String],
    read_file: &dyn Fn(&str) -> Result<String, String>,
) -> Result<Value, LearnerError> {
    let mut out = default.clone();
    let keys = || match default {
        Value::Object(m) => m.keys().cloned().collect::<Vec<_>>().join(", "),
        _ => String::new(),
    };
    for o in overrides {
        let o = o.trim();
        let pairs: Vec<(String, Value)> = if let Some(path) = o.strip_prefix('@') {
            let text = read_file(path).map_err(|e| LearnerError::ConfigFile {
                algo: algo.into(),
                flag: "--config".into(),
                path: path.into(),
                reason: e,
            })?;
            json_pairs(algo, &text)?
        } else if o.starts_with('{') {
            json_pairs(algo, o)?
        } else {
            let (k, v) = o
                .split_once('=')
                .ok_or_else(|| bad(algo, o, "KEY=VALUE, a JSON object or @FILE", o))?;
            let k = k.trim();
            let like = default
                .get(k)
                .ok_or_else(|| bad(algo, k, format!("one of the keys {}", keys()), v))?;
            vec![(k.to_string(), parse_like(algo, k, like, v)?)]
        };
        for (k, v) in pairs {
            let Some(like) = default.get(&k) else {
                return Err(bad(
                    algo,
                    &k,
                    format!("one of the keys {}", keys()),
                    &v.to_string(),
                ));
            };
            // A JSON value is read as its key's kind of value, so a wrong one names the key.
            let v = json_like(algo, &k, like, v)?;
            if let Value::Object(m) = &mut out {
                m.insert(k, v);
            }
        }
    }
    Ok(out)
}

/// A value of a JSON override checked against its key's default `like`: scalars (and lists of
/// scalars) are read as [`parse_like`] reads `KEY=VALUE`, so `{"actor_lr": "fast"}` is refused
/// naming `actor_lr`.
fn json_like(algo: &str, key: &str, like: &Value, v: Value) -> Result<Value, LearnerError> {
    let text = |v: &Value| match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        Value::Null => Some("null".into()),
        _ => None,
    };
    match (&v, like) {
        // A string where a string belongs; an object is checked when the config is read.
        (_, Value::String(_)) | (Value::Object(_), _) => Ok(v),
        (Value::Array(items), Value::Array(_)) => {
            let parts: Option<Vec<String>> = items.iter().map(text).collect();
            match parts {
                Some(p) => parse_like(algo, key, like, &p.join(",")),
                None => Ok(v),
            }
        }
        (Value::Array(_), _) => Err(bad(algo, key, kind_of(like), &v.to_string())),
        _ => match text(&v) {
            Some(t) => parse_like(algo, key, like, &t),
            None => Ok(v),
        },
    }
}

/// What kind of value `like` is, in words.
fn kind_of(like: &Value) -> &'static str {
    match like {
        Value::Bool(_) => "true or false",
        Value::Number(n) if n.is_f64() => "a finite number",
        Value::Number(_) => "an integer",
        Value::Array(_) => "a list",
        Value::Null => "a number or null",
        Value::String(_) => "a string",
        Value::Object(_) => "a JSON object",
    }
}

fn json_pairs(algo: &str, text: &str) -> Result<Vec<(String, Value)>, LearnerError> {
    let v: Value = serde_json::from_str(text)
        .map_err(|e| bad(algo, "--config", format!("a JSON object ({e})"), text))?;
    match v {
        Value::Object(m) => Ok(m.into_iter().collect()),
        _ => Err(bad(algo, "--config", "a JSON object", text)),
    }
}

/// Deserialise a configuration, naming the field serde could not read.
pub fn parse<C: DeserializeOwned>(algo: &str, v: &Value) -> Result<C, LearnerError> {
    serde_json::from_value(v.clone()).map_err(|e| {
        // A `none` given to a key that must be a number: name the key.
        if let Value::Object(m) = v {
            for (k, x) in m.iter().filter(|(_, x)| x.is_null()) {
                for one in [Value::from(1u64), Value::from(1.0)] {
                    let mut probe = v.clone();
                    probe[k] = one;
                    if serde_json::from_value::<C>(probe).is_ok() {
                        return bad(algo, k, "a number (this key has no `none`)", &x.to_string());
                    }
                }
            }
        }
        bad(algo, "config", e.to_string(), &v.to_string())
    })
}

/// The JSON form of a configuration (its keys in declaration order).
pub fn to_value<C: Serialize>(c: &C) -> Value {
    let v = serde_json::to_value(c).expect("configs serialise");
    match v {
        Value::Object(m) => Value::Object(m.into_iter().collect::<Map<_, _>>()),
        other => other,
    }
}

impl crate::learner::AlgoEntry {
    /// The hyperparameters with their defaults and help.
    pub fn fields(&self) -> Vec<ConfigField> {
        fields(&(self.default_config)(), &(self.config_help)())
    }

    /// Whether the learner has a recurrent variant: a configuration key `agent` whose help
    /// names `rnn` (issue 26: `--config agent=rnn`). Its default is the memoryless `mlp`.
    pub fn has_recurrent_variant(&self) -> bool {
        (self.default_config)().get("agent").is_some()
            && (self.config_help)()
                .iter()
                .any(|(k, h)| *k == "agent" && h.contains("rnn"))
    }
}
