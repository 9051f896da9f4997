//! Observation and action spaces.

use serde::{Deserialize, Serialize};

use crate::error::EnvError;

/// A box of `dim` real values, each within `[low[i], high[i]]`.
///
/// Bounds may be infinite (observations often are); action boxes are always finite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    /// Lower bounds; in JSON an infinite bound is the string `"-inf"` (or `null`, as older
    /// files wrote it), so every space round-trips.
    #[serde(with = "bounds::low")]
    pub low: Vec<f32>,
    /// Upper bounds; `"inf"` (or `null`) in JSON for an unbounded dimension.
    #[serde(with = "bounds::high")]
    pub high: Vec<f32>,
}

impl BoxSpace {
    /// A box with per-dimension bounds. Panics only on programmer error (length mismatch or
    /// `low > high`), never on user input.
    pub fn new(low: Vec<f32>, high: Vec<f32>) -> Self {
        assert_eq!(low.len(), high.len(), "BoxSpace bounds differ in length");
        assert!(
            low.iter().zip(&high).all(|(l, h)| l <= h),
            "BoxSpace has low > high"
        );
        Self { low, high }
    }

    /// `dim` values, each within `[low, high]`.
    pub fn uniform(dim: usize, low: f32, high: f32) -> Self {
        Self::new(vec![low; dim], vec![high; dim])
    }

    /// `dim` unbounded values.
    pub fn unbounded(dim: usize) -> Self {
        Self::uniform(dim, f32::NEG_INFINITY, f32::INFINITY)
    }

    /// The number of values (the length of `low` and of `high`).
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether every bound is finite (required for action spaces).
    pub fn is_bounded(&self) -> bool {
        self.low.iter().chain(&self.high).all(|v| v.is_finite())
    }

    /// Clip `x` into the box, in place.
    pub fn clip(&self, x: &mut [f32]) {
        for ((v, l), h) in x.iter_mut().zip(&self.low).zip(&self.high) {
            *v = v.clamp(*l, *h);
        }
    }

    /// Check `x` against the box, naming the agent and the first offending index.
    pub fn check(&self, agent: usize, x: &[f32]) -> Result<(), EnvError> {
        if x.len() != self.dim() {
            return Err(EnvError::ActionLength {
                agent,
                expected: self.dim(),
                got: x.len(),
            });
        }
        for (index, ((&v, &l), &h)) in x.iter().zip(&self.low).zip(&self.high).enumerate() {
            if !v.is_finite() {
                return Err(EnvError::NonFinite {
                    agent,
                    index,
                    value: v,
                });
            }
            if v < l || v > h {
                return Err(EnvError::OutOfRange {
                    agent,
                    index,
                    value: v,
                    low: l,
                    high: h,
                });
            }
        }
        Ok(())
    }
}

/// `n` discrete choices, the integers `start, start + 1, ..., start + n - 1`.
///
/// The paper's lane change `{-W..W}` is [`DiscreteSpace::symmetric`]`(W)`: `n = 2W + 1`,
/// `start = -W`. MPE's five movement choices are `DiscreteSpace::new(5)` (0..=4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiscreteSpace {
    /// How many choices (at least 1).
    pub n: u32,
    /// The smallest choice; the largest is `start + n - 1`.
    pub start: i32,
}

impl DiscreteSpace {
    /// Choices `0..n`.
    pub fn new(n: u32) -> Self {
        assert!(n > 0, "DiscreteSpace needs at least one choice");
        Self { n, start: 0 }
    }

    /// Choices `-w..=w` (`n = 2w + 1`), the paper's `{-W..W}`.
    pub fn symmetric(w: u32) -> Self {
        Self {
            n: 2 * w + 1,
            start: -(w as i32),
        }
    }

    /// The paper's `W` when the space is symmetric around zero, else `None`.
    pub fn half_width(&self) -> Option<u32> {
        (self.n % 2 == 1 && self.start == -((self.n / 2) as i32)).then_some(self.n / 2)
    }

    /// The smallest choice (`start`).
    pub fn min(&self) -> i32 {
        self.start
    }

    /// The largest choice (`start + n - 1`, inclusive).
    pub fn max(&self) -> i32 {
        self.start + self.n as i32 - 1
    }

    /// Whether `v` is one of the choices (`min() <= v <= max()`).
    pub fn contains(&self, v: i32) -> bool {
        v >= self.min() && v <= self.max()
    }

    /// Zero-based index of `v` among the choices.
    pub fn index_of(&self, v: i32) -> usize {
        (v - self.start) as usize
    }

    /// The choice at zero-based `index`.
    pub fn value_at(&self, index: usize) -> i32 {
        self.start + index as i32
    }
}

/// A hybrid action space: a continuous box, a discrete part, or both (paper Sec. 3.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionSpace {
    /// The box an action's continuous vector must lie in (always finite); `None` when the
    /// action has no continuous part and its vector must be empty.
    pub continuous: Option<BoxSpace>,
    /// The range an action's discrete value must lie in; `None` when the action must carry no
    /// discrete value.
    pub discrete: Option<DiscreteSpace>,
}

impl ActionSpace {
    /// Only a continuous box (MPE with `continuous_actions`).
    pub fn continuous(b: BoxSpace) -> Self {
        Self {
            continuous: Some(b),
            discrete: None,
        }
    }

    /// Only a discrete part (MPE's five movement choices, SMAX's unit actions).
    pub fn discrete(d: DiscreteSpace) -> Self {
        Self {
            continuous: None,
            discrete: Some(d),
        }
    }

    /// Both parts, the paper's `{a^c, a^d}` (the driving world's acceleration and lane change).
    pub fn hybrid(b: BoxSpace, d: DiscreteSpace) -> Self {
        Self {
            continuous: Some(b),
            discrete: Some(d),
        }
    }

    /// Dimension of the continuous part (0 when absent).
    pub fn continuous_dim(&self) -> usize {
        self.continuous.as_ref().map_or(0, BoxSpace::dim)
    }

    /// Check an action against the space, naming what is wrong.
    pub fn check(&self, agent: usize, a: &crate::Action) -> Result<(), EnvError> {
        match &self.continuous {
            Some(b) => b.check(agent, &a.continuous)?,
            None if !a.continuous.is_empty() => {
                return Err(EnvError::ActionLength {
                    agent,
                    expected: 0,
                    got: a.continuous.len(),
                })
            }
            None => {}
        }
        match (&self.discrete, a.discrete) {
            (Some(d), Some(v)) if !d.contains(v) => Err(EnvError::DiscreteOutOfRange {
                agent,
                value: v,
                min: d.min(),
                max: d.max(),
            }),
            (Some(_), Some(_)) => Ok(()),
            (Some(d), None) => Err(EnvError::MissingDiscrete {
                agent,
                min: d.min(),
                max: d.max(),
            }),
            (None, Some(v)) => Err(EnvError::UnexpectedDiscrete { agent, value: v }),
            (None, None) => Ok(()),
        }
    }

    /// Human-readable description, e.g. `box[2] in [-3,3] + discrete {-1..1}`.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(b) = &self.continuous {
            parts.push(describe_box(b));
        }
        if let Some(d) = &self.discrete {
            parts.push(format!("discrete {{{}..{}}}", d.min(), d.max()));
        }
        parts.join(" + ")
    }
}

/// Human-readable description of a box, e.g. `box[14] in [-1,1]`.
pub fn describe_box(b: &BoxSpace) -> String {
    let lo = b.low.iter().cloned().fold(f32::INFINITY, f32::min);
    let hi = b.high.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let uniform = b.low.iter().all(|&v| v == lo) && b.high.iter().all(|&v| v == hi);
    let fmt = |v: f32| {
        if v.is_infinite() {
            if v > 0.0 { "inf" } else { "-inf" }.to_string()
        } else {
            format!("{v}")
        }
    };
    if uniform {
        format!("box[{}] in [{},{}]", b.dim(), fmt(lo), fmt(hi))
    } else {
        format!(
            "box[{}] within [{},{}] (per-dimension bounds)",
            b.dim(),
            fmt(lo),
            fmt(hi)
        )
    }
}

/// JSON for box bounds: finite values as numbers, infinities as `"inf"` / `"-inf"`. JSON has no
/// infinity and serde_json writes one as `null`; a `null` read back is the infinity of that side.
mod bounds {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Bound {
        Number(f32),
        Text(String),
        Null(()),
    }

    fn write<S: Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
        let b: Vec<Bound> = v
            .iter()
            .map(|&x| {
                if x.is_finite() {
                    Bound::Number(x)
                } else if x.is_nan() {
                    Bound::Text("nan".into())
                } else if x > 0.0 {
                    Bound::Text("inf".into())
                } else {
                    Bound::Text("-inf".into())
                }
            })
            .collect();
        b.serialize(s)
    }

    fn read<'de, D: Deserializer<'de>>(d: D, null: f32) -> Result<Vec<f32>, D::Error> {
        let b: Vec<Option<Bound>> = Vec::deserialize(d)?;
        b.into_iter()
            .map(|x| match x {
                Some(Bound::Number(v)) => Ok(v),
                None | Some(Bound::Null(())) => Ok(null),
                Some(Bound::Text(t)) => match t.as_str() {
                    "inf" | "+inf" | "infinity" => Ok(f32::INFINITY),
                    "-inf" | "-infinity" => Ok(f32::NEG_INFINITY),
                    other => Err(D::Error::custom(format!(
                        "box bound `{other}`: allowed a number, \"inf\" or \"-inf\""
                    ))),
                },
            })
            .collect()
    }

    pub mod low {
        use serde::{Deserializer, Serializer};
        pub fn serialize<S: Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
            super::write(v, s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
            super::read(d, f32::NEG_INFINITY)
        }
    }

    pub mod high {
        use serde::{Deserializer, Serializer};
        pub fn serialize<S: Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
            super::write(v, s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
            super::read(d, f32::INFINITY)
        }
    }
}

#[cfg(test)]
mod bound_json {
    use super::BoxSpace;

    #[test]
    fn infinite_bounds_round_trip_and_old_nulls_load() {
        let b = BoxSpace::new(vec![f32::NEG_INFINITY, -1.0], vec![f32::INFINITY, 2.5]);
        let text = serde_json::to_string(&b).unwrap();
        assert!(
            text.contains("\"-inf\"") && text.contains("\"inf\""),
            "{text}"
        );
        let back: BoxSpace = serde_json::from_str(&text).unwrap();
        assert_eq!(back, b);
        let old: BoxSpace =
            serde_json::from_str(r#"{"low":[null,-1.0],"high":[null,2.5]}"#).unwrap();
        assert_eq!(old, b);
        let e = serde_json::from_str::<BoxSpace>(r#"{"low":["x"],"high":[1.0]}"#).unwrap_err();
        assert!(e.to_string().contains("box bound"), "{e}");
    }
}
