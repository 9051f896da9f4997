//! The `--param` keys of the `sumo/` scenarios and their resolution: the driving scenario's
//! keys, parsing and validation, then the limits of SUMO (no IDM noise, instant lane changes,
//! LC2013 instead of MOBIL), refused with the value SUMO can take.

use eftb_api::{Env, EnvError, ParamSpec, Params};
use eftb_driving::ScenarioConfig;

/// Keys of the driving scenarios that SUMO honours only at one value, with why.
const ONLY_ZERO: [(&str, &str); 2] = [
    (
        "idm_noise",
        "0 (SUMO's IDM has no acceleration noise; the sumo/ humans are noise-free)",
    ),
    (
        "lane_change_time",
        "0 (SUMO changes lanes at once here: --lanechange.duration 0)",
    ),
];

/// The `--param` keys of `sumo/<name>`: the driving scenario's, with the two SUMO takes at one
/// value only.
pub fn param_specs(name: &str) -> Vec<ParamSpec> {
    let base = eftb_driving::builtin(name).expect("built-in driving scenario");
    let mut specs = eftb_driving::param_specs(&base);
    for s in &mut specs {
        if let Some((_, allowed)) = ONLY_ZERO.iter().find(|(k, _)| *k == s.name) {
            s.default = "0".into();
            s.allowed = (*allowed).into();
        }
        if s.name == "safety" {
            s.description = "agents' speed mode: true = 31 (SUMO's default, every check), \
                             false = 6 (no safe-speed check; collisions end the episode)"
                .into();
        }
        if s.name == "lc_humans" {
            s.description = "lane-changing (IDM + SUMO's LC2013) human drivers".into();
        }
        if s.name == "safety_gap" {
            s.description = "the agents' minGap in SUMO (the gap its safe speed keeps)".into();
        }
    }
    specs
}

/// Resolve the parameters: the driving crate's parsing and validation, then SUMO's limits.
pub(super) fn config(
    name: &str,
    params: &Params,
) -> Result<(ScenarioConfig, Vec<(String, String)>), EnvError> {
    let mut p = params.clone();
    for (key, allowed) in ONLY_ZERO {
        match p.get(key) {
            Some(v) if v.trim().parse::<f64>() != Ok(0.0) => {
                return Err(EnvError::InvalidParameter {
                    name: key.into(),
                    value: v.clone(),
                    allowed: allowed.into(),
                })
            }
            Some(_) => {}
            None => {
                p.insert(key.to_string(), "0".to_string());
            }
        }
    }
    let env = eftb_driving::build(name, &p)?;
    let cfg = env.config().clone();
    // A scenario file can set what the keys above guard, and MOBIL's constants.
    let file_bad = |what: &str| EnvError::InvalidParameter {
        name: "file".into(),
        value: p.get("file").cloned().unwrap_or_default(),
        allowed: format!("a scenario SUMO can honour: {what}"),
    };
    if cfg.idm.noise != 0.0 {
        return Err(file_bad("idm.noise = 0 (SUMO's IDM has no noise)"));
    }
    if cfg.lane_change_time != 0.0 {
        return Err(file_bad("lane_change_time = 0"));
    }
    if cfg.mobil != eftb_driving::config::MobilConfig::default() {
        return Err(file_bad(
            "no [mobil] table (SUMO's lane-changing humans use LC2013, not MOBIL)",
        ));
    }
    Ok((cfg, env.spec().params.clone()))
}
