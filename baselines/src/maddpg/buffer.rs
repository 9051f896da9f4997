//! A ring buffer of *joint* transitions: one row per environment step holding every agent's
//! observation, action vector, reward and flags (and the global state when the backend has one
//! of its own; the default global state is the concatenation of the observations, so it is read
//! from the observations instead of being stored twice).

use crate::state::{StateError, StateReader, StateWriter};

/// One joint step, as the learner hands it to [`JointBuffer::push`].
pub struct JointStep<'a> {
    /// The backend's own global state before and after (empty when it is the observations).
    pub state: &'a [f32],
    /// The backend's own global state after the step (empty like `state`).
    pub next_state: &'a [f32],
    /// Every agent's observation, concatenated in agent order.
    pub obs: &'a [f32],
    /// Every agent's observation after the step, concatenated in agent order.
    pub next_obs: &'a [f32],
    /// Every agent's action vector `[u, onehot]` (zeros for agents that did not act).
    pub act: &'a [f32],
    /// Each agent's reward under its training character.
    pub reward: &'a [f32],
    /// Per agent: terminated by the task on this step (no bootstrap).
    pub terminal: &'a [bool],
    /// Per agent: acted on this step (its row counts in the losses).
    pub active: &'a [bool],
    /// Per agent: acts after this step (else its slot of the next joint action is zero).
    pub next_active: &'a [bool],
    /// Every agent's discrete-action mask now and after, concatenated (empty without discrete
    /// parts).
    pub mask: &'a [bool],
    /// The masks after the step, laid out like `mask`.
    pub next_mask: &'a [bool],
}

/// Widths of one row's parts.
#[derive(Clone, Copy, Debug)]
pub struct Widths {
    /// Agents in the environment (one reward and three flags per agent per row).
    pub agents: usize,
    /// Values of the stored global state; 0 when it is the observations (or for `iddpg`).
    pub state: usize,
    /// Values of the joint observation (every agent's, concatenated).
    pub obs: usize,
    /// Values of the joint action vector (each agent's continuous part plus one-hot choice).
    pub act: usize,
    /// Values of the joint discrete-action mask (the agents' choice counts summed).
    pub mask: usize,
}

/// A ring of at most `capacity` joint transitions, column per part; the columns grow as rows
/// arrive and the oldest row is overwritten once full.
pub struct JointBuffer {
    capacity: usize,
    w: Widths,
    len: usize,
    next: usize,
    state: Vec<f32>,
    next_state: Vec<f32>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    act: Vec<f32>,
    reward: Vec<f32>,
    terminal: Vec<bool>,
    active: Vec<bool>,
    next_active: Vec<bool>,
    mask: Vec<bool>,
    next_mask: Vec<bool>,
}

/// Write row `i` (width `w`) of a ring column: append while growing, overwrite once full.
fn put<T: Copy>(col: &mut Vec<T>, i: usize, src: &[T]) {
    let w = src.len();
    if col.len() == i * w {
        col.extend_from_slice(src);
    } else {
        col[i * w..(i + 1) * w].copy_from_slice(src);
    }
}

impl JointBuffer {
    /// Bytes one joint transition takes (states, observations, actions, rewards, flags,
    /// masks): a full buffer takes `capacity` times this.
    pub fn bytes_per_row(w: Widths) -> usize {
        4 * (2 * w.state + 2 * w.obs + w.act + w.agents) + 3 * w.agents + 2 * w.mask
    }

    /// An empty ring for `capacity` rows (must be positive) of widths `w`; nothing is allocated up
    /// front.
    pub fn new(capacity: usize, w: Widths) -> Self {
        assert!(capacity > 0, "replay capacity must be positive");
        Self {
            capacity,
            w,
            len: 0,
            next: 0,
            state: Vec::new(),
            next_state: Vec::new(),
            obs: Vec::new(),
            next_obs: Vec::new(),
            act: Vec::new(),
            reward: Vec::new(),
            terminal: Vec::new(),
            active: Vec::new(),
            next_active: Vec::new(),
            mask: Vec::new(),
            next_mask: Vec::new(),
        }
    }

    /// Rows stored (at most the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Store one joint step; the oldest is overwritten once the buffer is full. Returns the
    /// row it went to.
    pub fn push(&mut self, s: &JointStep) -> usize {
        let w = self.w;
        assert_eq!(s.state.len(), w.state);
        assert_eq!(s.next_state.len(), w.state);
        assert_eq!(s.obs.len(), w.obs);
        assert_eq!(s.next_obs.len(), w.obs);
        assert_eq!(s.act.len(), w.act);
        assert_eq!(s.mask.len(), w.mask);
        assert_eq!(s.next_mask.len(), w.mask);
        for v in [s.terminal, s.active, s.next_active] {
            assert_eq!(v.len(), w.agents);
        }
        assert_eq!(s.reward.len(), w.agents);
        let i = self.next;
        put(&mut self.state, i, s.state);
        put(&mut self.next_state, i, s.next_state);
        put(&mut self.obs, i, s.obs);
        put(&mut self.next_obs, i, s.next_obs);
        put(&mut self.act, i, s.act);
        put(&mut self.reward, i, s.reward);
        put(&mut self.terminal, i, s.terminal);
        put(&mut self.active, i, s.active);
        put(&mut self.next_active, i, s.next_active);
        put(&mut self.mask, i, s.mask);
        put(&mut self.next_mask, i, s.next_mask);
        self.len = (self.len + 1).min(self.capacity);
        self.next = (self.next + 1) % self.capacity;
        i
    }

    fn row<T>(col: &[T], i: usize, w: usize) -> &[T] {
        &col[i * w..(i + 1) * w]
    }

    /// The joint observation of row `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        Self::row(&self.obs, i, self.w.obs)
    }

    /// The joint observation after the step of row `i`.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        Self::row(&self.next_obs, i, self.w.obs)
    }

    /// The global state of row `i` (the observations when the backend has no state of its own).
    pub fn state(&self, i: usize) -> &[f32] {
        if self.w.state == 0 {
            self.obs(i)
        } else {
            Self::row(&self.state, i, self.w.state)
        }
    }

    /// The global state after the step of row `i` (the next observations without a state of its own).
    pub fn next_state(&self, i: usize) -> &[f32] {
        if self.w.state == 0 {
            self.next_obs(i)
        } else {
            Self::row(&self.next_state, i, self.w.state)
        }
    }

    /// The joint action vector of row `i`.
    pub fn act(&self, i: usize) -> &[f32] {
        Self::row(&self.act, i, self.w.act)
    }

    /// The joint discrete-action mask row `i` acted under (empty without discrete parts).
    pub fn mask(&self, i: usize) -> &[bool] {
        Self::row(&self.mask, i, self.w.mask)
    }

    /// The joint mask after the step of row `i`, for the target action.
    pub fn next_mask(&self, i: usize) -> &[bool] {
        Self::row(&self.next_mask, i, self.w.mask)
    }

    /// Agent `agent`'s reward in row `i`, under its training character.
    pub fn reward(&self, i: usize, agent: usize) -> f32 {
        self.reward[i * self.w.agents + agent]
    }

    /// Whether the task terminated `agent` on row `i`'s step (no bootstrap).
    pub fn terminal(&self, i: usize, agent: usize) -> bool {
        self.terminal[i * self.w.agents + agent]
    }

    /// Whether `agent` acted on row `i`'s step (its row counts in the losses).
    pub fn active(&self, i: usize, agent: usize) -> bool {
        self.active[i * self.w.agents + agent]
    }

    /// Whether `agent` acts after row `i`'s step (else its slot of the target joint action is zero).
    pub fn next_active(&self, i: usize, agent: usize) -> bool {
        self.next_active[i * self.w.agents + agent]
    }
}

impl JointBuffer {
    /// Write the stored rows (only the filled part) and the ring position, column by column
    /// (`eftb train --resume` of the learners that replay joint transitions).
    pub fn save_state(&self, w: &mut StateWriter) -> std::io::Result<()> {
        w.usize(self.capacity)?;
        w.usize(self.len)?;
        w.usize(self.next)?;
        for col in [
            &self.state,
            &self.next_state,
            &self.obs,
            &self.next_obs,
            &self.act,
            &self.reward,
        ] {
            w.f32s(col)?;
        }
        for col in [
            &self.terminal,
            &self.active,
            &self.next_active,
            &self.mask,
            &self.next_mask,
        ] {
            w.bools(col)?;
        }
        Ok(())
    }

    /// Read back what [`JointBuffer::save_state`] wrote into this (same-shaped) buffer; `field`
    /// names it in errors.
    pub fn load_state(&mut self, r: &mut StateReader, field: &str) -> Result<(), StateError> {
        r.expect_usize(&format!("{field} capacity"), self.capacity)?;
        let len = r.usize(&format!("{field} length"))?;
        let next = r.usize(&format!("{field} ring position"))?;
        if len > self.capacity || next >= self.capacity || (len < self.capacity && next != len) {
            return Err(StateError::Corrupt(format!(
                "{field}: length {len} and ring position {next} do not fit capacity {}",
                self.capacity
            )));
        }
        let w = self.w;
        let f = |what: &str| format!("{field} {what}");
        for (what, col, width) in [
            ("states", &mut self.state, w.state),
            ("next states", &mut self.next_state, w.state),
            ("observations", &mut self.obs, w.obs),
            ("next observations", &mut self.next_obs, w.obs),
            ("actions", &mut self.act, w.act),
            ("rewards", &mut self.reward, w.agents),
        ] {
            r.f32s_into(&f(what), Some(len * width), col)?;
        }
        for (what, col, width) in [
            ("terminal flags", &mut self.terminal, w.agents),
            ("active flags", &mut self.active, w.agents),
            ("next active flags", &mut self.next_active, w.agents),
            ("masks", &mut self.mask, w.mask),
            ("next masks", &mut self.next_mask, w.mask),
        ] {
            r.bools_into(&f(what), len * width, col)?;
        }
        self.len = len;
        self.next = next;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_overwrites_the_oldest_and_reads_state_from_obs() {
        let w = Widths {
            agents: 1,
            state: 0,
            obs: 2,
            act: 1,
            mask: 0,
        };
        let mut b = JointBuffer::new(2, w);
        for k in 0..3 {
            let v = k as f32;
            b.push(&JointStep {
                state: &[],
                next_state: &[],
                obs: &[v, v],
                next_obs: &[v + 1.0, v + 1.0],
                act: &[v],
                reward: &[v],
                terminal: &[k == 2],
                active: &[true],
                next_active: &[k != 2],
                mask: &[],
                next_mask: &[],
            });
        }
        assert_eq!(b.len(), 2);
        // Row 0 now holds step 2, row 1 step 1.
        assert_eq!(b.obs(0), &[2.0, 2.0]);
        assert_eq!(b.state(1), &[1.0, 1.0]);
        assert_eq!(b.next_state(0), &[3.0, 3.0]);
        assert!(b.terminal(0, 0) && !b.terminal(1, 0));
        assert_eq!(b.reward(1, 0), 1.0);
    }
}
