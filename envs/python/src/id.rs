//! Environment ids the bridge understands.
//!
//! * `pz/<module>` builds `<module>.parallel_env(**params)`, e.g. `pz/mpe2.simple_spread_v3`;
//! * `pz/<module>:<callable>` names another constructor, e.g. `pz/mypkg.envs:make_parallel`;
//! * `highway/<gymnasium id>` builds a highway-env environment, e.g. `highway/highway-fast-v0`;
//! * `smax/<map>` builds JaxMARL's SMAX on a SMAC map, e.g. `smax/2s3z` (the known maps are
//!   SMAX's `map_name_to_scenario` table; an unknown one is refused with the list).

use eftb_api::EnvError;

/// The PettingZoo prefix.
pub const PZ_PREFIX: &str = "pz/";
/// The highway-env prefix.
pub const HIGHWAY_PREFIX: &str = "highway/";
/// The SUMO prefix (`sumo/ring`, `sumo/ring-humans`, `sumo/ring-single`; see the `sumo` module).
pub const SUMO_PREFIX: &str = "sumo/";
/// The SMAX (JaxMARL) prefix.
pub const SMAX_PREFIX: &str = "smax/";
/// The constructor `pz/<module>` calls when none is named.
pub const DEFAULT_PZ_CTOR: &str = "parallel_env";

/// A parsed bridge id.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PyEnvId {
    /// A PettingZoo ParallelEnv: `module.ctor(**params)`.
    Pz {
        /// The dotted module path, every part a Python identifier (`mpe2.simple_spread_v3`).
        module: String,
        /// The callable in it: after `:` in the id, else [`DEFAULT_PZ_CTOR`].
        ctor: String,
    },
    /// A highway-env environment registered with gymnasium under `gym_id`.
    Highway {
        /// Everything after `highway/` (ASCII letters, digits and `-_./:`), e.g.
        /// `highway-fast-v0`.
        gym_id: String,
    },
    /// JaxMARL's SMAX on the SMAC map `map` (allies against SMAX's heuristic enemy).
    Smax {
        /// Everything after `smax/` (letters, digits, `_`), e.g. `2s3z`; not checked against
        /// SMAX's maps until the adapter is built.
        map: String,
    },
}

/// Whether `id` is one of the bridge's (starts with `pz/`, `highway/`, `sumo/` or `smax/`).
pub fn is_python_id(id: &str) -> bool {
    [PZ_PREFIX, HIGHWAY_PREFIX, SUMO_PREFIX, SMAX_PREFIX]
        .iter()
        .any(|p| id.starts_with(p))
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c == '_' || c.is_ascii_alphabetic())
        && chars.all(|c| c == '_' || c.is_ascii_alphanumeric())
}

fn bad(id: &str, allowed: &str) -> EnvError {
    EnvError::UnknownEnv {
        name: id.to_string(),
        known: allowed.to_string(),
    }
}

/// Parse a bridge id; `None` when `id` has none of the prefixes.
pub fn parse_id(id: &str) -> Option<Result<PyEnvId, EnvError>> {
    if let Some(rest) = id.strip_prefix(PZ_PREFIX) {
        let (module, ctor) = match rest.split_once(':') {
            Some((m, c)) => (m, c),
            None => (rest, DEFAULT_PZ_CTOR),
        };
        let ok = !module.is_empty() && module.split('.').all(is_identifier) && is_identifier(ctor);
        return Some(if ok {
            Ok(PyEnvId::Pz {
                module: module.to_string(),
                ctor: ctor.to_string(),
            })
        } else {
            Err(bad(
                id,
                "pz/<python.module> or pz/<python.module>:<constructor>, \
                 e.g. pz/mpe2.simple_spread_v3",
            ))
        });
    }
    if let Some(rest) = id.strip_prefix(HIGHWAY_PREFIX) {
        let ok = !rest.is_empty()
            && rest
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./:".contains(c));
        return Some(if ok {
            Ok(PyEnvId::Highway {
                gym_id: rest.to_string(),
            })
        } else {
            Err(bad(
                id,
                "highway/<gymnasium id>, e.g. highway/highway-fast-v0",
            ))
        });
    }
    if let Some(map) = id.strip_prefix(SMAX_PREFIX) {
        let ok = !map.is_empty() && map.chars().all(|c| c == '_' || c.is_ascii_alphanumeric());
        return Some(if ok {
            Ok(PyEnvId::Smax {
                map: map.to_string(),
            })
        } else {
            Err(bad(id, "smax/<SMAX map name>, e.g. smax/2s3z"))
        });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_pz_ids() {
        assert_eq!(
            parse_id("pz/mpe2.simple_spread_v3"),
            Some(Ok(PyEnvId::Pz {
                module: "mpe2.simple_spread_v3".into(),
                ctor: "parallel_env".into()
            }))
        );
        assert_eq!(
            parse_id("pz/pkg.mod:make_env"),
            Some(Ok(PyEnvId::Pz {
                module: "pkg.mod".into(),
                ctor: "make_env".into()
            }))
        );
        for bad in [
            "pz/",
            "pz/mpe2..x",
            "pz/1mod",
            "pz/a:b:c",
            "pz/a:",
            "pz/a b",
        ] {
            let err = parse_id(bad).unwrap().unwrap_err();
            assert!(
                err.to_string().contains("pz/<python.module>"),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn parses_highway_ids() {
        assert_eq!(
            parse_id("highway/highway-fast-v0"),
            Some(Ok(PyEnvId::Highway {
                gym_id: "highway-fast-v0".into()
            }))
        );
        assert!(parse_id("highway/").unwrap().is_err());
        assert!(parse_id("highway/a b").unwrap().is_err());
        assert_eq!(parse_id("mpe/simple_spread"), None);
        assert!(is_python_id("pz/x") && is_python_id("highway/x") && !is_python_id("toy/line"));
    }

    #[test]
    fn parses_smax_ids() {
        assert_eq!(
            parse_id("smax/3s5z_vs_3s6z"),
            Some(Ok(PyEnvId::Smax {
                map: "3s5z_vs_3s6z".into()
            }))
        );
        assert!(is_python_id("smax/2s3z"));
        for bad in ["smax/", "smax/2s 3z", "smax/a/b", "smax/x.y"] {
            let err = parse_id(bad).unwrap().unwrap_err();
            assert!(
                err.to_string().contains("smax/<SMAX map name>"),
                "{bad}: {err}"
            );
        }
    }
}
