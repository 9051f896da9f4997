//! The characters a diversity run studies: `--characters` parsed ([`Selection::parse`]),
//! expanded over the character space ([`Selection::characters`]) and checked against it
//! ([`check_character`]).

use eftb_baselines::CharacterSpace;

use super::{DiversityError, MAX_CHARACTERS};

/// Which characters to study (`--characters`).
#[derive(Clone, Debug, PartialEq)]
pub enum Selection {
    /// The corners of the space's box, then its centre (of a union: box by box).
    CornersCentre,
    /// `N` evenly spaced values per component.
    Grid(usize),
    /// An explicit list.
    List(Vec<Vec<f32>>),
}

impl Selection {
    /// Parse `corners+centre`, `grid:N` (`N >= 2`), `@FILE` (a JSON list of characters,
    /// `[[c1, c2, ...], ...]`, read now) or such a list inline.
    pub fn parse(s: &str) -> Result<Self, DiversityError> {
        let bad = |d: String| DiversityError::Characters(d);
        if s == "corners+centre" || s == "corners+center" {
            return Ok(Self::CornersCentre);
        }
        if let Some(n) = s.strip_prefix("grid:") {
            let n: usize = n
                .parse()
                .map_err(|_| bad(format!("`{s}`: grid:N needs a whole number N >= 2")))?;
            if n < 2 {
                return Err(bad(format!(
                    "`{s}`: grid:N needs N >= 2 (2 gives the corners)"
                )));
            }
            return Ok(Self::Grid(n));
        }
        if s.trim_start().starts_with('[') {
            let list: Vec<Vec<f32>> = serde_json::from_str(s).map_err(|e| {
                bad(format!(
                    "`{s}`: {e}; expected a JSON list of characters [[c1, c2, ...], ...]"
                ))
            })?;
            if list.is_empty() {
                return Err(bad("the list of characters is empty".into()));
            }
            return Ok(Self::List(list));
        }
        if let Some(path) = s.strip_prefix('@') {
            let text =
                std::fs::read_to_string(path).map_err(|e| bad(format!("reading {path}: {e}")))?;
            let list: Vec<Vec<f32>> = serde_json::from_str(&text).map_err(|e| {
                bad(format!(
                    "{path}: {e}; expected a JSON list of characters [[c1, c2, ...], ...]"
                ))
            })?;
            if list.is_empty() {
                return Err(bad(format!("{path}: the list of characters is empty")));
            }
            return Ok(Self::List(list));
        }
        Err(bad(format!(
            "`{s}`: allowed corners+centre, grid:N (N values per component) or @FILE (a JSON list)"
        )))
    }

    /// The characters, checked against `space` (components named by `names`).
    pub fn characters(
        &self,
        space: &CharacterSpace,
        names: &[String],
    ) -> Result<Vec<Vec<f32>>, DiversityError> {
        let k = space.dim();
        // A grid of `n` values per component over the box `lo..hi`.
        let grid = |lo: &[f32], hi: &[f32], n: usize| -> Vec<Vec<f32>> {
            let mut out: Vec<Vec<f32>> = vec![Vec::new()];
            for i in 0..k {
                let vals: Vec<f32> = if hi[i] <= lo[i] {
                    vec![lo[i]]
                } else {
                    (0..n)
                        .map(|j| lo[i] + (hi[i] - lo[i]) * j as f32 / (n - 1) as f32)
                        .collect()
                };
                out = out
                    .iter()
                    .flat_map(|p| {
                        vals.iter().map(move |v| {
                            let mut q = p.clone();
                            q.push(*v);
                            q
                        })
                    })
                    .collect();
            }
            out
        };
        // The boxes the grids are laid over: a union's own boxes, one after the other (its
        // bounding box would put most grid points in the gaps between them: driving/ring-eftm's
        // v* boxes), else the space's box.
        let boxes: Vec<(Vec<f32>, Vec<f32>)> = match space {
            CharacterSpace::Union { boxes } => boxes
                .iter()
                .map(|b| (b.low.clone(), b.high.clone()))
                .collect(),
            _ => vec![space.bounds()],
        };
        let centre = |lo: &[f32], hi: &[f32]| -> Vec<f32> {
            lo.iter().zip(hi).map(|(l, h)| 0.5 * (l + h)).collect()
        };
        let mut list = match (self, space) {
            (Self::List(l), _) => l.clone(),
            (_, CharacterSpace::Finite { points }) => points.clone(),
            (Self::Grid(n), _) => boxes.iter().flat_map(|(l, h)| grid(l, h, *n)).collect(),
            (Self::CornersCentre, _) => boxes
                .iter()
                .flat_map(|(l, h)| {
                    let mut g = grid(l, h, 2);
                    g.push(centre(l, h));
                    g
                })
                .collect(),
        };
        if !matches!(self, Self::List(_)) {
            list.retain(|c| space.contains(c));
            let mut seen: Vec<Vec<f32>> = Vec::new();
            list.retain(|c| {
                let new = !seen.contains(c);
                if new {
                    seen.push(c.clone());
                }
                new
            });
        }
        if list.len() > MAX_CHARACTERS {
            return Err(DiversityError::Characters(format!(
                "{} characters; allowed at most {MAX_CHARACTERS} (the swap-regret matrix runs \
                 their square of cells): use a coarser grid",
                list.len()
            )));
        }
        for (index, c) in list.iter().enumerate() {
            check_character(index, c, space, names)?;
        }
        Ok(list)
    }
}

/// Refuse a character of the wrong length, not finite or outside `space`, naming its index,
/// the component and the allowed range.
pub fn check_character(
    index: usize,
    c: &[f32],
    space: &CharacterSpace,
    names: &[String],
) -> Result<(), DiversityError> {
    let k = space.dim();
    let bad = |d: String| DiversityError::Characters(format!("character {index}: {d}"));
    if c.len() != k {
        return Err(bad(format!(
            "{} values; allowed {k}, one per reward component ({})",
            c.len(),
            names.join(", ")
        )));
    }
    let (lo, hi) = space.bounds();
    for (i, v) in c.iter().enumerate() {
        let name = names.get(i).map_or("?", String::as_str);
        if !v.is_finite() || *v < lo[i] || *v > hi[i] {
            return Err(bad(format!(
                "component {} ({name}) = {v} is outside the character space: allowed [{}, {}]",
                i + 1,
                lo[i],
                hi[i]
            )));
        }
    }
    if !space.contains(c) {
        return Err(bad(format!(
            "{c:?} is outside the character space (inside its bounds, but in none of its parts: {})",
            serde_json::to_string(space).unwrap_or_default()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space() -> CharacterSpace {
        CharacterSpace::new_box(vec![1.5, 0.1, 0.1], vec![2.0, 0.5, 0.5]).unwrap()
    }

    fn names() -> Vec<String> {
        ["R1", "R2", "R3"].iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn selections_expand_over_the_space() {
        let cc = Selection::parse("corners+centre").unwrap();
        let c = cc.characters(&space(), &names()).unwrap();
        assert_eq!(c.len(), 9);
        assert_eq!(c[0], [1.5, 0.1, 0.1]);
        assert_eq!(c[7], [2.0, 0.5, 0.5]);
        assert_eq!(c[8], [1.75, 0.3, 0.3]);
        let g = Selection::parse("grid:3").unwrap();
        assert_eq!(g.characters(&space(), &names()).unwrap().len(), 27);
        // A degenerate component gives one value.
        let flat = CharacterSpace::new_box(vec![1.0, 0.2], vec![2.0, 0.2]).unwrap();
        let two = ["a".to_string(), "b".to_string()];
        assert_eq!(cc.characters(&flat, &two).unwrap().len(), 3);
        // A union, box by box: driving/ring-eftm's one box per v* gives both v* values (its
        // bounding box's corners would have both R1 weights 0 or both 2.1, outside the space).
        let eftm = CharacterSpace::from_json(
            r#"{"kind": "union", "boxes": [
                {"low": [1.5, 0, 0.1, 0.1], "high": [2.1, 0, 0.5, 0.5]},
                {"low": [0, 1.5, 0.1, 0.1], "high": [0, 2.1, 0.5, 0.5]}]}"#,
            4,
        )
        .unwrap();
        let four: Vec<String> = ["R1@3.5", "R1@4.0", "R2", "R3"].map(String::from).to_vec();
        let c = cc.characters(&eftm, &four).unwrap();
        assert_eq!(c.len(), 18);
        assert_eq!(c[0], [1.5, 0.0, 0.1, 0.1]);
        assert_eq!(c[8], [1.8, 0.0, 0.3, 0.3]);
        assert_eq!(c[17], [0.0, 1.8, 0.3, 0.3]);
        assert!(c.iter().all(|x| (x[0] == 0.0) != (x[1] == 0.0)));
        assert_eq!(g.characters(&eftm, &four).unwrap().len(), 54);
        // Touching boxes: a shared corner once.
        let touching = CharacterSpace::from_json(
            r#"{"kind": "union", "boxes": [{"low": [0, 0], "high": [1, 1]},
                {"low": [1, 0], "high": [2, 1]}]}"#,
            2,
        )
        .unwrap();
        assert_eq!(cc.characters(&touching, &two).unwrap().len(), 8);
        for bad in ["grid:1", "grid:x", "corners", "@/nonexistent/x.json"] {
            let e = Selection::parse(bad).unwrap_err().to_string();
            assert!(e.starts_with("--characters"), "{e}");
        }
    }

    #[test]
    fn a_character_outside_the_space_is_refused_by_index_component_and_range() {
        let l = Selection::List(vec![vec![1.6, 0.2, 0.2], vec![1.6, 0.9, 0.2]]);
        let e = l.characters(&space(), &names()).unwrap_err().to_string();
        assert!(e.contains("character 1"), "{e}");
        assert!(e.contains("component 2 (R2) = 0.9"), "{e}");
        assert!(e.contains("[0.1, 0.5]"), "{e}");
        let l = Selection::List(vec![vec![1.6, 0.2]]);
        let e = l.characters(&space(), &names()).unwrap_err().to_string();
        assert!(e.contains("character 0: 2 values; allowed 3"), "{e}");
    }
}
