//! Typed errors of the contract. Every variant names what was wrong and what is allowed.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum EnvError {
    #[error("expected one action per agent ({expected} agents), got {got}")]
    ActionCount { expected: usize, got: usize },

    #[error("agent {agent}: continuous action has length {got}, expected {expected}")]
    ActionLength {
        agent: usize,
        expected: usize,
        got: usize,
    },

    #[error("agent {agent}: continuous action[{index}] is {value}, which is not finite")]
    NonFinite {
        agent: usize,
        index: usize,
        value: f32,
    },

    #[error("step {step}: agent {agent}'s {quantity} is {value}, which is not finite (a numeric fault; the run stops here)")]
    NonFiniteOutput {
        step: usize,
        agent: usize,
        /// What was not finite and where it came from, e.g. `observation[3] from the
        /// environment`, `reward component 'progress'`, `action[0] from the policy`.
        quantity: String,
        value: f32,
    },

    #[error("agent {agent}: continuous action[{index}] = {value} is outside [{low}, {high}]")]
    OutOfRange {
        agent: usize,
        index: usize,
        value: f32,
        low: f32,
        high: f32,
    },

    #[error("agent {agent}: discrete action {value} is outside {{{min}..{max}}}")]
    DiscreteOutOfRange {
        agent: usize,
        value: i32,
        min: i32,
        max: i32,
    },

    #[error("agent {agent}: the action needs a discrete part in {{{min}..{max}}}")]
    MissingDiscrete { agent: usize, min: i32, max: i32 },

    #[error("agent {agent}: this backend has no discrete action part, got {value}")]
    UnexpectedDiscrete { agent: usize, value: i32 },

    #[error("agent {agent}: discrete action {value} is masked (not available now); available: {allowed}")]
    MaskedAction {
        agent: usize,
        value: i32,
        allowed: String,
    },

    #[error("the episode has finished (every agent terminated or truncated); a new episode must be started (reset) before stepping again")]
    EpisodeFinished,

    #[error("no episode has been started; start one (reset with a seed, or set_state from a state file, as `eftb replay --init` does) first")]
    NotReset,

    #[error("unknown parameter '{name}'; allowed: {allowed}")]
    UnknownParameter { name: String, allowed: String },

    #[error("parameter '{name}' = '{value}' is invalid: {allowed}")]
    InvalidParameter {
        name: String,
        value: String,
        allowed: String,
    },

    #[error("invalid state: {field}: {reason}")]
    InvalidState { field: String, reason: String },

    #[error("unknown environment '{name}'; known: {known}")]
    UnknownEnv { name: String, known: String },

    #[error("backend error: {0}")]
    Backend(String),
}

impl EnvError {
    /// Shorthand for [`EnvError::InvalidState`].
    pub fn state(field: impl Into<String>, reason: impl Into<String>) -> Self {
        EnvError::InvalidState {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What a command-line user reads: what to do (start an episode, load a state file), with
    /// the API call in brackets for library users.
    #[test]
    fn episode_errors_say_what_to_do() {
        let finished = EnvError::EpisodeFinished.to_string();
        assert!(
            finished.contains("a new episode must be started (reset)"),
            "{finished}"
        );
        let not_reset = EnvError::NotReset.to_string();
        assert!(
            not_reset.starts_with("no episode has been started; start one")
                && not_reset.contains("`eftb replay --init`"),
            "{not_reset}"
        );
        for m in [finished, not_reset] {
            assert!(!m.contains("call reset"), "{m}");
        }
    }
}
