//! Character spaces `C subset R^K`, given as data: a box, a union of boxes (the paper's OOD study
//! trains on `[0, 0.6] U [0.8, 1]`), or a finite set. Each can sample, contain and project.
//!
//! JSON shapes (serde, tagged by `kind`):
//! `{"kind":"box","low":[1.5,0.1,0.1],"high":[2,0.5,0.5]}`,
//! `{"kind":"union","boxes":[{"low":[0],"high":[0.6]},{"low":[0.8],"high":[1]}]}`,
//! `{"kind":"finite","points":[[1,0.1],[0.5,0.5]]}`.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// An axis-aligned box `[low, high]` in `R^K`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharBox {
    /// Lower corner, one value per reward component (`K` long, like `high`).
    pub low: Vec<f32>,
    /// Upper corner; `high[k] >= low[k]` (equal gives a degenerate, point-like dimension).
    pub high: Vec<f32>,
}

impl CharBox {
    fn volume_weight(&self) -> f64 {
        // Degenerate dimensions count as width 1 so a box of points still gets sampled.
        self.low
            .iter()
            .zip(&self.high)
            .map(|(l, h)| {
                let w = (h - l) as f64;
                if w > 0.0 {
                    w
                } else {
                    1.0
                }
            })
            .product()
    }

    fn project(&self, c: &[f32], out: &mut [f32]) {
        for i in 0..c.len() {
            out[i] = c[i].clamp(self.low[i], self.high[i]);
        }
    }

    fn contains(&self, c: &[f32]) -> bool {
        c.iter()
            .zip(self.low.iter().zip(&self.high))
            .all(|(v, (l, h))| v >= l && v <= h)
    }

    fn sample(&self, rng: &mut impl Rng, out: &mut [f32]) {
        for ((o, &l), &h) in out.iter_mut().zip(&self.low).zip(&self.high) {
            *o = if h > l { rng.gen_range(l..=h) } else { l };
        }
    }
}

/// Why a character space description is unusable.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CharacterSpaceError {
    /// A union without boxes or a finite set without points.
    #[error("character space `{field}` is empty")]
    Empty {
        /// The part that is empty (`boxes`, `points`).
        field: &'static str,
    },
    /// A bound or point whose length is not the `K` reward components.
    #[error("character space `{field}`: expected {expected} values (K), got {got}")]
    Dim {
        /// The offending part (`box`, `boxes` or `points`).
        field: &'static str,
        /// `K`, the environment's reward components.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A box with `low > high` in one dimension.
    #[error("character space `{field}`[{index}]: low {low} > high {high}")]
    Inverted {
        /// The offending part (`box` or `boxes`).
        field: &'static str,
        /// The dimension (0-based).
        index: usize,
        /// Its lower bound.
        low: f32,
        /// Its upper bound.
        high: f32,
    },
    /// A NaN or infinite bound or point.
    #[error("character space `{field}` has a non-finite value")]
    NonFinite {
        /// The offending part (`box`, `boxes` or `points`).
        field: &'static str,
    },
    /// Text that is not a space (JSON) or a character (`c1,c2,...`).
    #[error("character {what}: {detail}")]
    Parse {
        /// What was parsed, e.g. ``space JSON`` or `` `--character` = `1,x` ``.
        what: String,
        /// The parser's message.
        detail: String,
    },
}

/// A set of characters to sample from and project onto.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CharacterSpace {
    /// One axis-aligned box, sampled uniformly.
    Box {
        /// Lower corner (`K` values).
        low: Vec<f32>,
        /// Upper corner (`K` values, each `>=` its `low`).
        high: Vec<f32>,
    },
    /// A union of boxes (the OOD study's `[0, 0.6] U [0.8, 1]`), a box drawn by volume.
    Union {
        /// The boxes, at least one; they may overlap.
        boxes: Vec<CharBox>,
    },
    /// Finitely many characters, each drawn with equal probability.
    Finite {
        /// The characters, at least one, each `K` values.
        points: Vec<Vec<f32>>,
    },
}

impl CharacterSpace {
    /// A checked box space: `low` and `high` of one length, finite, `low <= high`.
    pub fn new_box(low: Vec<f32>, high: Vec<f32>) -> Result<Self, CharacterSpaceError> {
        let s = CharacterSpace::Box { low, high };
        s.validate(None)?;
        Ok(s)
    }

    /// The number of components `K`.
    pub fn dim(&self) -> usize {
        match self {
            CharacterSpace::Box { low, .. } => low.len(),
            CharacterSpace::Union { boxes } => boxes.first().map_or(0, |b| b.low.len()),
            CharacterSpace::Finite { points } => points.first().map_or(0, Vec::len),
        }
    }

    /// Check shapes and bounds; with `k`, also that the space has `k` components.
    pub fn validate(&self, k: Option<usize>) -> Result<(), CharacterSpaceError> {
        let check_box = |field: &'static str, low: &[f32], high: &[f32], k: usize| {
            if low.len() != k {
                return Err(CharacterSpaceError::Dim {
                    field,
                    expected: k,
                    got: low.len(),
                });
            }
            if high.len() != k {
                return Err(CharacterSpaceError::Dim {
                    field,
                    expected: k,
                    got: high.len(),
                });
            }
            for (index, (&l, &h)) in low.iter().zip(high).enumerate() {
                if !l.is_finite() || !h.is_finite() {
                    return Err(CharacterSpaceError::NonFinite { field });
                }
                if l > h {
                    return Err(CharacterSpaceError::Inverted {
                        field,
                        index,
                        low: l,
                        high: h,
                    });
                }
            }
            Ok(())
        };
        let k = k.unwrap_or_else(|| self.dim());
        match self {
            CharacterSpace::Box { low, high } => check_box("box", low, high, k),
            CharacterSpace::Union { boxes } => {
                if boxes.is_empty() {
                    return Err(CharacterSpaceError::Empty { field: "boxes" });
                }
                boxes
                    .iter()
                    .try_for_each(|b| check_box("boxes", &b.low, &b.high, k))
            }
            CharacterSpace::Finite { points } => {
                if points.is_empty() {
                    return Err(CharacterSpaceError::Empty { field: "points" });
                }
                for p in points {
                    if p.len() != k {
                        return Err(CharacterSpaceError::Dim {
                            field: "points",
                            expected: k,
                            got: p.len(),
                        });
                    }
                    if p.iter().any(|v| !v.is_finite()) {
                        return Err(CharacterSpaceError::NonFinite { field: "points" });
                    }
                }
                Ok(())
            }
        }
    }

    /// Parse JSON, validating against `k` components.
    pub fn from_json(s: &str, k: usize) -> Result<Self, CharacterSpaceError> {
        let space: CharacterSpace =
            serde_json::from_str(s).map_err(|e| CharacterSpaceError::Parse {
                what: "space JSON".into(),
                detail: e.to_string(),
            })?;
        space.validate(Some(k))?;
        Ok(space)
    }

    /// Draw a character (boxes of a union are chosen in proportion to their volume).
    pub fn sample(&self, rng: &mut impl Rng, out: &mut [f32]) {
        match self {
            CharacterSpace::Box { low, high } => CharBox {
                low: low.clone(),
                high: high.clone(),
            }
            .sample(rng, out),
            CharacterSpace::Union { boxes } => {
                let total: f64 = boxes.iter().map(CharBox::volume_weight).sum();
                let mut u = rng.gen::<f64>() * total;
                let mut pick = boxes.len() - 1;
                for (i, b) in boxes.iter().enumerate() {
                    let w = b.volume_weight();
                    if u < w {
                        pick = i;
                        break;
                    }
                    u -= w;
                }
                boxes[pick].sample(rng, out);
            }
            CharacterSpace::Finite { points } => {
                let p = &points[rng.gen_range(0..points.len())];
                out.copy_from_slice(p);
            }
        }
    }

    /// One draw of [`CharacterSpace::sample`] into a new vector of length [`CharacterSpace::dim`].
    pub fn sample_vec(&self, rng: &mut impl Rng) -> Vec<f32> {
        let mut c = vec![0.0; self.dim()];
        self.sample(rng, &mut c);
        c
    }

    /// Whether `c` lies in the space (bounds inclusive; a finite set needs an exact match).
    pub fn contains(&self, c: &[f32]) -> bool {
        match self {
            CharacterSpace::Box { low, high } => c
                .iter()
                .zip(low.iter().zip(high))
                .all(|(v, (l, h))| v >= l && v <= h),
            CharacterSpace::Union { boxes } => boxes.iter().any(|b| b.contains(c)),
            CharacterSpace::Finite { points } => points.iter().any(|p| p.as_slice() == c),
        }
    }

    /// Euclidean projection of `c` onto the space, in place.
    pub fn project(&self, c: &mut [f32]) {
        match self {
            CharacterSpace::Box { low, high } => {
                for i in 0..c.len() {
                    c[i] = c[i].clamp(low[i], high[i]);
                }
            }
            CharacterSpace::Union { boxes } => {
                let mut best = vec![0.0; c.len()];
                let mut cand = vec![0.0; c.len()];
                let mut best_d = f32::INFINITY;
                for b in boxes {
                    b.project(c, &mut cand);
                    let d = dist2(c, &cand);
                    if d < best_d {
                        best_d = d;
                        best.copy_from_slice(&cand);
                    }
                }
                c.copy_from_slice(&best);
            }
            CharacterSpace::Finite { points } => {
                let p = points
                    .iter()
                    .min_by(|a, b| dist2(c, a).total_cmp(&dist2(c, b)))
                    .expect("validated non-empty");
                c.copy_from_slice(p);
            }
        }
    }

    /// Where an optimisation over the space starts before any random restart: the centre of the
    /// box; for a union, the centre of each box in order (a start in one box would otherwise stay
    /// there, the gap between boxes being outside the space); for a finite set, the point
    /// nearest the centre of its bounding box.
    pub fn starts(&self) -> Vec<Vec<f32>> {
        let centre = |l: &[f32], h: &[f32]| -> Vec<f32> {
            l.iter().zip(h).map(|(l, h)| 0.5 * (l + h)).collect()
        };
        match self {
            CharacterSpace::Box { low, high } => vec![centre(low, high)],
            CharacterSpace::Union { boxes } => {
                boxes.iter().map(|b| centre(&b.low, &b.high)).collect()
            }
            CharacterSpace::Finite { .. } => {
                let (lo, hi) = self.bounds();
                let mut c = centre(&lo, &hi);
                self.project(&mut c);
                vec![c]
            }
        }
    }

    /// The smallest box containing the space (used to draw restarts and report ranges).
    pub fn bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let k = self.dim();
        let mut lo = vec![f32::INFINITY; k];
        let mut hi = vec![f32::NEG_INFINITY; k];
        let mut add = |l: &[f32], h: &[f32]| {
            for i in 0..k {
                lo[i] = lo[i].min(l[i]);
                hi[i] = hi[i].max(h[i]);
            }
        };
        match self {
            CharacterSpace::Box { low, high } => add(low, high),
            CharacterSpace::Union { boxes } => boxes.iter().for_each(|b| add(&b.low, &b.high)),
            CharacterSpace::Finite { points } => points.iter().for_each(|p| add(p, p)),
        }
        (lo, hi)
    }
}

fn dist2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Parse `c1,c2,...` into `k` finite values, naming the field on error.
pub fn parse_character(s: &str, k: usize, field: &str) -> Result<Vec<f32>, CharacterSpaceError> {
    let vals: Result<Vec<f32>, _> = s.split(',').map(|t| t.trim().parse::<f32>()).collect();
    let vals = vals.map_err(|e| CharacterSpaceError::Parse {
        what: format!("`{field}` = `{s}`"),
        detail: format!("{e}; expected {k} comma-separated numbers"),
    })?;
    if vals.len() != k {
        return Err(CharacterSpaceError::Parse {
            what: format!("`{field}` = `{s}`"),
            detail: format!("expected {k} comma-separated numbers, got {}", vals.len()),
        });
    }
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(CharacterSpaceError::Parse {
            what: format!("`{field}` = `{s}`"),
            detail: "values must be finite".into(),
        });
    }
    Ok(vals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn union_samples_stay_inside_and_project_to_nearest_box() {
        let s = CharacterSpace::from_json(
            r#"{"kind":"union","boxes":[{"low":[0],"high":[0.6]},{"low":[0.8],"high":[1]}]}"#,
            1,
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut hits_high = 0;
        for _ in 0..1000 {
            let c = s.sample_vec(&mut rng);
            assert!(s.contains(&c), "{c:?}");
            assert!(!(0.6..0.8).contains(&c[0]) || c[0] == 0.6);
            if c[0] >= 0.8 {
                hits_high += 1;
            }
        }
        // volume-proportional: 0.2 / 0.8 = 25 %
        assert!((150..350).contains(&hits_high), "{hits_high}");
        let mut c = [0.65];
        s.project(&mut c);
        assert_eq!(c, [0.6]);
        let mut c = [0.75];
        s.project(&mut c);
        assert_eq!(c, [0.8]);
    }

    #[test]
    fn finite_set_and_box() {
        let f = CharacterSpace::Finite {
            points: vec![vec![0.0, 0.0], vec![1.0, 1.0]],
        };
        let mut c = [0.7, 0.6];
        f.project(&mut c);
        assert_eq!(c, [1.0, 1.0]);
        let b = CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 2.0]).unwrap();
        let mut c = [-1.0, 3.0];
        b.project(&mut c);
        assert_eq!(c, [0.0, 2.0]);
    }

    #[test]
    fn bad_spaces_name_the_field() {
        let e = CharacterSpace::new_box(vec![1.0], vec![0.0]).unwrap_err();
        assert!(e.to_string().contains("low 1 > high 0"), "{e}");
        let e = CharacterSpace::from_json(r#"{"kind":"box","low":[0],"high":[1]}"#, 3).unwrap_err();
        assert!(e.to_string().contains("expected 3"), "{e}");
        let e = CharacterSpace::from_json(r#"{"kind":"finite","points":[]}"#, 1).unwrap_err();
        assert!(e.to_string().contains("points"), "{e}");
        let e = parse_character("1,x", 2, "character").unwrap_err();
        assert!(e.to_string().contains("character"), "{e}");
        assert_eq!(parse_character("1, 0.5", 2, "c").unwrap(), vec![1.0, 0.5]);
    }
}
