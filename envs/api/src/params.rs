//! Backend parameters (`--param KEY=VALUE`): parsed, range-checked, and every unknown key refused.

use std::collections::BTreeMap;
use std::fmt::Display;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::EnvError;

/// Raw `KEY=VALUE` pairs as the user gave them.
pub type Params = BTreeMap<String, String>;

/// Parse `KEY=VALUE` strings into [`Params`]; a later key overrides an earlier one.
pub fn parse_params<S: AsRef<str>>(pairs: &[S]) -> Result<Params, EnvError> {
    let mut out = Params::new();
    for p in pairs {
        let p = p.as_ref();
        let (k, v) = p
            .split_once('=')
            .ok_or_else(|| EnvError::InvalidParameter {
                name: p.to_string(),
                value: String::new(),
                allowed: "parameters are written KEY=VALUE".into(),
            })?;
        let k = k.trim();
        if k.is_empty() {
            return Err(EnvError::InvalidParameter {
                name: p.to_string(),
                value: v.to_string(),
                allowed: "the key before '=' is empty".into(),
            });
        }
        out.insert(k.to_string(), v.trim().to_string());
    }
    Ok(out)
}

/// What one parameter of a scenario is: its name, default, allowed values and meaning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamSpec {
    /// The key as written in `--param KEY=VALUE` (case-sensitive).
    pub name: String,
    /// The value used when the key is not given, as text (parsed like a user's value).
    pub default: String,
    /// What values are accepted, in words (`integer in 1..=10`); quoted in the error for a bad
    /// value.
    pub allowed: String,
    /// What the parameter changes, one line for `eftb envs`.
    pub description: String,
}

impl ParamSpec {
    /// A parameter; `default` is written with its `Display` form.
    pub fn new(name: &str, default: impl Display, allowed: &str, description: &str) -> Self {
        Self {
            name: name.into(),
            default: default.to_string(),
            allowed: allowed.into(),
            description: description.into(),
        }
    }
}

/// Reads typed values out of [`Params`] against a list of [`ParamSpec`]s.
///
/// ```
/// use eftb_api::{ParamReader, ParamSpec, Params};
/// let specs = vec![ParamSpec::new("N", 3, "integer in 1..=10", "agents")];
/// let mut p = Params::new();
/// p.insert("N".into(), "4".into());
/// let mut r = ParamReader::new(&p, &specs).unwrap();
/// assert_eq!(r.int("N", 1, 10).unwrap(), 4);
/// ```
pub struct ParamReader<'a> {
    params: &'a Params,
    specs: &'a [ParamSpec],
}

impl<'a> ParamReader<'a> {
    /// Refuses any key that is not in `specs`, naming the allowed ones.
    pub fn new(params: &'a Params, specs: &'a [ParamSpec]) -> Result<Self, EnvError> {
        for k in params.keys() {
            if !specs.iter().any(|s| &s.name == k) {
                return Err(EnvError::UnknownParameter {
                    name: k.clone(),
                    allowed: if specs.is_empty() {
                        "(this environment takes no parameters)".into()
                    } else {
                        specs
                            .iter()
                            .map(|s| s.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    },
                });
            }
        }
        Ok(Self { params, specs })
    }

    fn spec(&self, name: &str) -> &ParamSpec {
        self.specs
            .iter()
            .find(|s| s.name == name)
            .unwrap_or_else(|| panic!("parameter '{name}' read but not declared"))
    }

    fn raw(&self, name: &str) -> &str {
        self.params
            .get(name)
            .map(String::as_str)
            .unwrap_or_else(|| self.spec(name).default.as_str())
    }

    fn parse<T: FromStr>(&self, name: &str) -> Result<T, EnvError> {
        let raw = self.raw(name);
        raw.parse::<T>().map_err(|_| EnvError::InvalidParameter {
            name: name.into(),
            value: raw.into(),
            allowed: self.spec(name).allowed.clone(),
        })
    }

    fn invalid(&self, name: &str) -> EnvError {
        EnvError::InvalidParameter {
            name: name.into(),
            value: self.raw(name).into(),
            allowed: self.spec(name).allowed.clone(),
        }
    }

    /// An integer within `[min, max]`.
    pub fn int(&mut self, name: &str, min: i64, max: i64) -> Result<i64, EnvError> {
        let v: i64 = self.parse(name)?;
        if v < min || v > max {
            return Err(self.invalid(name));
        }
        Ok(v)
    }

    /// A non-negative integer within `[min, max]`.
    pub fn usize(&mut self, name: &str, min: usize, max: usize) -> Result<usize, EnvError> {
        Ok(self.int(name, min as i64, max as i64)? as usize)
    }

    /// A finite real within `[min, max]`.
    pub fn float(&mut self, name: &str, min: f64, max: f64) -> Result<f64, EnvError> {
        let v: f64 = self.parse(name)?;
        if !v.is_finite() || v < min || v > max {
            return Err(self.invalid(name));
        }
        Ok(v)
    }

    /// `true`/`false` (also `1`/`0`, `yes`/`no`).
    pub fn bool(&mut self, name: &str) -> Result<bool, EnvError> {
        match self.raw(name).to_ascii_lowercase().as_str() {
            "true" | "1" | "yes" => Ok(true),
            "false" | "0" | "no" => Ok(false),
            _ => Err(self.invalid(name)),
        }
    }

    /// The raw string value.
    pub fn string(&mut self, name: &str) -> Result<String, EnvError> {
        Ok(self.raw(name).to_string())
    }
}
