//! Typed errors of the contract. Every variant names what was wrong and what is allowed.

use thiserror::Error;

/// Why a call of the contract was refused; the `Display` text is the message a user reads.
/// A step that returns one of these has changed nothing.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EnvError {
    /// A joint action with the wrong number of entries.
    #[error("expected one action per agent ({expected} agents), got {got}")]
    ActionCount {
        /// The number of agents, `N`.
        expected: usize,
        /// The number of actions given.
        got: usize,
    },

    /// A continuous vector whose length is not the box's dimension.
    #[error("agent {agent}: continuous action has length {got}, expected {expected}")]
    ActionLength {
        /// Index of the offending agent.
        agent: usize,
        /// The box's dimension (0 when the space has no box).
        expected: usize,
        /// The length given.
        got: usize,
    },

    /// A NaN or infinite entry in a continuous action.
    #[error("agent {agent}: continuous action[{index}] is {value}, which is not finite")]
    NonFinite {
        /// Index of the offending agent.
        agent: usize,
        /// The first non-finite entry.
        index: usize,
        /// The NaN or infinity found there.
        value: f32,
    },

    #[error("step {step}: agent {agent}'s {quantity} is {value}, which is not finite (a numeric fault; the run stops here)")]
    /// A NaN or infinity coming out of an environment or a policy during a run (found by the
    /// harness, not by a backend's `step`).
    NonFiniteOutput {
        /// The episode step at which it appeared.
        step: usize,
        /// Index of the agent it belongs to.
        agent: usize,
        /// What was not finite and where it came from, e.g. `observation[3] from the
        /// environment`, `reward component 'progress'`, `action[0] from the policy`.
        quantity: String,
        /// The NaN or infinity found.
        value: f32,
    },

    /// A finite continuous entry outside the box's bounds (actions are refused, not clipped).
    #[error("agent {agent}: continuous action[{index}] = {value} is outside [{low}, {high}]")]
    OutOfRange {
        /// Index of the offending agent.
        agent: usize,
        /// The first entry out of range.
        index: usize,
        /// The value given there.
        value: f32,
        /// The box's lower bound for that entry.
        low: f32,
        /// The box's upper bound for that entry.
        high: f32,
    },

    /// A discrete value outside the space's `{min..max}`.
    #[error("agent {agent}: discrete action {value} is outside {{{min}..{max}}}")]
    DiscreteOutOfRange {
        /// Index of the offending agent.
        agent: usize,
        /// The value given.
        value: i32,
        /// The smallest allowed choice.
        min: i32,
        /// The largest allowed choice (inclusive).
        max: i32,
    },

    /// No discrete value for a space that has a discrete part.
    #[error("agent {agent}: the action needs a discrete part in {{{min}..{max}}}")]
    MissingDiscrete {
        /// Index of the offending agent.
        agent: usize,
        /// The smallest allowed choice.
        min: i32,
        /// The largest allowed choice (inclusive).
        max: i32,
    },

    /// A discrete value for a space that has no discrete part.
    #[error("agent {agent}: this backend has no discrete action part, got {value}")]
    UnexpectedDiscrete {
        /// Index of the offending agent.
        agent: usize,
        /// The value given.
        value: i32,
    },

    /// A discrete value in range but refused by [`Env::action_mask`](crate::Env::action_mask).
    #[error("agent {agent}: discrete action {value} is masked (not available now); available: {allowed}")]
    MaskedAction {
        /// Index of the offending agent.
        agent: usize,
        /// The masked value given.
        value: i32,
        /// The values the mask allows now, comma-separated (`0, 2, 3`).
        allowed: String,
    },

    /// A step after every agent was terminated or truncated.
    #[error("the episode has finished (every agent terminated or truncated); a new episode must be started (reset) before stepping again")]
    EpisodeFinished,

    /// A call that needs a state before the first `reset` or `set_state`.
    #[error("no episode has been started; start one (reset with a seed, or set_state from a state file, as `eftb replay --init` does) first")]
    NotReset,

    /// A `--param` key the scenario does not declare.
    #[error("unknown parameter '{name}'; allowed: {allowed}")]
    UnknownParameter {
        /// The key given.
        name: String,
        /// The declared keys, comma-separated, or a note that there are none.
        allowed: String,
    },

    /// A `--param` value that does not parse or is out of range, or a malformed `KEY=VALUE`.
    #[error("parameter '{name}' = '{value}' is invalid: {allowed}")]
    InvalidParameter {
        /// The key (the whole pair when it could not be split at `=`).
        name: String,
        /// The value given (empty when there was no `=`).
        value: String,
        /// What is accepted ([`ParamSpec::allowed`](crate::ParamSpec::allowed)) or what is wrong.
        allowed: String,
    },

    /// An input that cannot be used: most often a state given to `set_state`; the harness
    /// also uses it for other inputs (`inference`, `env`).
    #[error("invalid state: {field}: {reason}")]
    InvalidState {
        /// Which part is wrong (`x/goal`, `world.vehicles`; `state` for the whole).
        field: String,
        /// What is wrong with it and what is allowed.
        reason: String,
    },

    /// An environment id no backend offers.
    #[error("unknown environment '{name}'; known: {known}")]
    UnknownEnv {
        /// The id given.
        name: String,
        /// The ids on offer, comma-separated.
        known: String,
    },

    /// A failure inside a backend (the Python process, a simulator, a file), as its text.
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
