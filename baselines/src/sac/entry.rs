//! The registry entries of `sac`, `isac` and `masac`: their config checks, construction and
//! checkpoint loading.

use eftb_api::EnvSpec;
use serde_json::Value;

use super::{Sac, SacConfig, SacPolicy, Variant};
use crate::learner::{AlgoEntry, Learner, LearnerError, LearnerSetup, Supports};
use crate::policy::Policy;

fn check_config(v: &Value, variant: Variant) -> Result<Value, LearnerError> {
    let c: SacConfig = crate::config::parse(variant.name(), v)?;
    c.validate(variant.name())?;
    Ok(crate::config::to_value(&c))
}

fn new_learner(
    spec: &EnvSpec,
    setup: &LearnerSetup,
    variant: Variant,
) -> Result<Box<dyn Learner>, LearnerError> {
    let c: SacConfig = crate::config::parse(variant.name(), &setup.config)?;
    Ok(Box::new(Sac::new(
        spec,
        setup.characters.clone(),
        c,
        setup.seed,
        variant,
    )?))
}

fn load_policy(v: &Value) -> Result<Box<dyn Policy>, LearnerError> {
    let p: SacPolicy = serde_json::from_value(v.clone())
        .map_err(|e| LearnerError::Checkpoint(format!("SAC policy: {e}")))?;
    p.units.check(
        "SAC policy: ",
        "actor",
        "unit",
        |a| (&a.actor, a.input_dim(), a.out_dim()),
        |u, a| {
            if a.log_std_min.is_finite()
                && a.log_std_max.is_finite()
                && a.log_std_min < a.log_std_max
            {
                Ok(())
            } else {
                Err(LearnerError::Checkpoint(format!(
                    "SAC policy: unit {u}'s log-std bounds [{}, {}] are not an interval",
                    a.log_std_min, a.log_std_max
                )))
            }
        },
    )?;
    Ok(Box::new(p))
}

fn entry(variant: Variant) -> AlgoEntry {
    AlgoEntry {
        name: variant.name(),
        summary: match variant {
            Variant::Sac => "SAC (Haarnoja et al. 2018): a stochastic actor and twin critics per team over each agent's observation and action; automatic entropy tuning, squashed Gaussian x categorical (discrete SAC)",
            Variant::Isac => "independent SAC: SAC with one actor and twin critics per agent, nothing shared",
            Variant::Masac => "MASAC (BenchMARL): SAC's decentralised actors with twin critics per team over the global state and every agent's action",
        },
        supports: Supports::ALL,
        character_conditioned: false,
        family: "off-policy",
        centralised: variant.centralised(),
        default_config: || crate::config::to_value(&SacConfig::default()),
        config_help: super::config::help,
        check_config: match variant {
            Variant::Sac => |v| check_config(v, Variant::Sac),
            Variant::Isac => |v| check_config(v, Variant::Isac),
            Variant::Masac => |v| check_config(v, Variant::Masac),
        },
        new: match variant {
            Variant::Sac => |s, setup| new_learner(s, setup, Variant::Sac),
            Variant::Isac => |s, setup| new_learner(s, setup, Variant::Isac),
            Variant::Masac => |s, setup| new_learner(s, setup, Variant::Masac),
        },
        load_policy,
        upgrade_v1: None,
        recurrent: false,
    }
}

/// `sac`: one actor and twin critics per team.
pub fn entry_sac() -> AlgoEntry {
    entry(Variant::Sac)
}

/// `isac`: one actor and twin critics per agent.
pub fn entry_isac() -> AlgoEntry {
    entry(Variant::Isac)
}

/// `masac`: twin critics per team over the global state and the joint action.
pub fn entry_masac() -> AlgoEntry {
    entry(Variant::Masac)
}
