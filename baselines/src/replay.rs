//! A ring replay buffer that stores reward *components* and the fixed term, not rewards.
//!
//! A sampled reward is formed at sampling time as `c . components + fixed` from the transition's
//! character, or (with probability `relabel`) from a fresh character drawn from the space. This is
//! valid because the reward is linear in `c` and the character is an input of the policy, not of
//! the world: the same `(o, a, o')` is a correct transition for any character.

use rand::Rng;

use crate::character::CharacterSpace;
use crate::state::{StateError, StateReader, StateWriter};

/// A sampled minibatch, row-major; `obs` and `next_obs` rows are `[o, c]` (the character appended,
/// `K = 0` for plain TD3).
#[derive(Clone, Debug, Default)]
pub struct Batch {
    pub size: usize,
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// `1 - terminated` (truncation is not termination: it still bootstraps).
    pub not_done: Vec<f32>,
    /// Sampling's scratch: per row its buffer index and `usize::MAX` where its character was
    /// relabelled (else the index again), and the relabelled characters in row order.
    index: Vec<usize>,
    relabelled: Vec<f32>,
}

#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    k: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    action: Vec<f32>,
    components: Vec<f32>,
    fixed: Vec<f32>,
    character: Vec<f32>,
    terminal: Vec<bool>,
}

/// A column of `elems` values, allocated whole up front (pages not yet written cost no memory,
/// so a buffer's resident size still grows with what it holds) and, on Linux, advised to use
/// huge pages: sampling reads rows at random from hundreds of megabytes, and with 4 KB pages
/// nearly every row's every column missed the TLB as well as the caches.
fn column<T>(elems: usize) -> Vec<T> {
    let v = Vec::with_capacity(elems);
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let (at, bytes) = (v.as_ptr() as usize, elems * std::mem::size_of::<T>());
        let (start, end) = ((at + HUGE - 1) & !(HUGE - 1), (at + bytes) & !(HUGE - 1));
        if end > start {
            // SAFETY: the range lies inside `v`'s allocation; advice changes no contents, and
            // a refusal (no transparent huge pages) only leaves the default.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    v
}

impl ReplayBuffer {
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize, k: usize) -> Self {
        assert!(capacity > 0, "replay capacity must be positive");
        Self {
            capacity,
            obs_dim,
            act_dim,
            k,
            len: 0,
            next: 0,
            obs: column(capacity * obs_dim),
            next_obs: column(capacity * obs_dim),
            action: column(capacity * act_dim),
            components: column(capacity * k),
            fixed: column(capacity),
            character: column(capacity * k),
            terminal: column(capacity),
        }
    }

    /// Bytes one stored transition takes (observations, action, components, character, fixed
    /// term, terminal flag): a full buffer takes `capacity` times this.
    pub fn bytes_per_transition(obs_dim: usize, act_dim: usize, k: usize) -> usize {
        4 * (2 * obs_dim + act_dim + 2 * k + 1) + 1
    }

    /// Grow every column for at least one more transition, by doubling but never past the
    /// capacity, so a full buffer holds exactly `capacity` x [`Self::bytes_per_transition`]
    /// (plain doubling could leave up to twice that allocated).
    fn reserve_one(&mut self) {
        if self.fixed.len() < self.fixed.capacity() {
            return;
        }
        let more = self.len.max(1024).min(self.capacity - self.len);
        self.obs.reserve_exact(more * self.obs_dim);
        self.next_obs.reserve_exact(more * self.obs_dim);
        self.action.reserve_exact(more * self.act_dim);
        self.components.reserve_exact(more * self.k);
        self.character.reserve_exact(more * self.k);
        self.fixed.reserve_exact(more);
        self.terminal.reserve_exact(more);
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn components_dim(&self) -> usize {
        self.k
    }

    /// Store one transition; the oldest is overwritten once the buffer is full.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        components: &[f32],
        fixed: f32,
        next_obs: &[f32],
        terminal: bool,
        character: &[f32],
    ) {
        assert_eq!(obs.len(), self.obs_dim);
        assert_eq!(next_obs.len(), self.obs_dim);
        assert_eq!(action.len(), self.act_dim);
        assert_eq!(components.len(), self.k);
        assert_eq!(character.len(), self.k);
        if self.len < self.capacity {
            self.reserve_one();
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.action.extend_from_slice(action);
            self.components.extend_from_slice(components);
            self.character.extend_from_slice(character);
            self.fixed.push(fixed);
            self.terminal.push(terminal);
            self.len += 1;
        } else {
            let i = self.next;
            self.obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(obs);
            self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(next_obs);
            self.action[i * self.act_dim..(i + 1) * self.act_dim].copy_from_slice(action);
            self.components[i * self.k..(i + 1) * self.k].copy_from_slice(components);
            self.character[i * self.k..(i + 1) * self.k].copy_from_slice(character);
            self.fixed[i] = fixed;
            self.terminal[i] = terminal;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// Write the stored transitions (only the filled part) and the ring position.
    pub fn save_state(&self, w: &mut StateWriter) -> std::io::Result<()> {
        w.usize(self.capacity)?;
        w.usize(self.len)?;
        w.usize(self.next)?;
        w.f32s(&self.obs)?;
        w.f32s(&self.next_obs)?;
        w.f32s(&self.action)?;
        w.f32s(&self.components)?;
        w.f32s(&self.fixed)?;
        w.f32s(&self.character)?;
        w.bools(&self.terminal)
    }

    /// Read back what [`ReplayBuffer::save_state`] wrote into this (empty, same-shaped) buffer;
    /// `field` names it in errors.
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
        let (od, ad, k) = (self.obs_dim, self.act_dim, self.k);
        let f = |what: &str| format!("{field} {what}");
        r.f32s_into(&f("observations"), Some(len * od), &mut self.obs)?;
        r.f32s_into(&f("next observations"), Some(len * od), &mut self.next_obs)?;
        r.f32s_into(&f("actions"), Some(len * ad), &mut self.action)?;
        r.f32s_into(&f("reward components"), Some(len * k), &mut self.components)?;
        r.f32s_into(&f("fixed rewards"), Some(len), &mut self.fixed)?;
        r.f32s_into(&f("characters"), Some(len * k), &mut self.character)?;
        r.bools_into(&f("terminal flags"), len, &mut self.terminal)?;
        self.len = len;
        self.next = next;
        Ok(())
    }

    /// Ask the memory system for every cache line of row `i` (no effect on results).
    #[inline]
    fn prefetch(&self, i: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let (od, ad, k) = (self.obs_dim, self.act_dim, self.k);
            let lines = |v: &[f32], at: usize, len: usize| {
                let mut p = at;
                while p < at + len {
                    // SAFETY: prefetching reads nothing and cannot fault; `p` is in bounds.
                    unsafe { _mm_prefetch::<_MM_HINT_T0>(v.as_ptr().add(p) as *const i8) };
                    p += 16;
                }
                // The row's last value may sit on the next line.
                if len > 0 {
                    unsafe {
                        _mm_prefetch::<_MM_HINT_T0>(v.as_ptr().add(at + len - 1) as *const i8)
                    };
                }
            };
            lines(&self.obs, i * od, od);
            lines(&self.next_obs, i * od, od);
            lines(&self.action, i * ad, ad);
            lines(&self.components, i * k, k);
            lines(&self.character, i * k, k);
            lines(&self.fixed, i, 1);
            // SAFETY: as above; `i < len`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(self.terminal.as_ptr().add(i) as *const i8) };
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = i;
    }

    /// Sample `size` transitions uniformly (with replacement). With `character_dim_in_input`
    /// the character is appended to the observations (multi-character TD3); the reward is always
    /// `c . components + fixed`. `relabel` in `[0, 1]` is the probability of replacing a
    /// transition's character with a fresh draw from `space` (ignored when `space` is `None`).
    /// When the character is not an input, `fixed_character` (length K) weights the components.
    #[allow(clippy::too_many_arguments)]
    pub fn sample(
        &self,
        size: usize,
        rng: &mut impl Rng,
        character_in_input: bool,
        relabel: f32,
        space: Option<&CharacterSpace>,
        fixed_character: Option<&[f32]>,
        out: &mut Batch,
    ) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let (od, ad, k) = (self.obs_dim, self.act_dim, self.k);
        let row = od + if character_in_input { k } else { 0 };
        out.size = size;
        out.obs.clear();
        out.next_obs.clear();
        out.action.clear();
        out.reward.clear();
        out.not_done.clear();
        // First every random draw, in the order the rows use them (the index, then a relabelled
        // character where one is drawn); then the rows' data, fetched from memory ahead of use:
        // a full buffer is hundreds of megabytes, and one row at a time would wait for each of
        // its seven arrays' cache misses in turn.
        out.index.clear();
        out.relabelled.clear();
        for _ in 0..size {
            let i = rng.gen_range(0..self.len);
            out.index.push(i);
            if fixed_character.is_none() {
                if let Some(sp) = space.filter(|_| relabel > 0.0 && rng.gen::<f32>() < relabel) {
                    let at = out.relabelled.len();
                    out.relabelled.resize(at + k, 0.0);
                    sp.sample(rng, &mut out.relabelled[at..]);
                    out.index.push(usize::MAX);
                    continue;
                }
            }
            out.index.push(i);
        }
        // Rows `AHEAD` further on are being fetched while one is copied (all of them at once
        // would not fit in the first-level cache).
        const AHEAD: usize = 12;
        for pair in out.index.chunks(2).take(AHEAD) {
            self.prefetch(pair[0]);
        }
        let mut relabelled = out.relabelled.chunks(k.max(1));
        for (r, pair) in out.index.chunks(2).enumerate() {
            if let Some(ahead) = out.index.get(2 * (r + AHEAD)) {
                self.prefetch(*ahead);
            }
            let i = pair[0];
            let c: &[f32] = match (fixed_character, pair[1]) {
                (Some(fc), _) => fc,
                (None, usize::MAX) => relabelled.next().expect("a relabelled character"),
                (None, _) => &self.character[i * k..(i + 1) * k],
            };
            out.obs.extend_from_slice(&self.obs[i * od..(i + 1) * od]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * od..(i + 1) * od]);
            if character_in_input {
                out.obs.extend_from_slice(c);
                out.next_obs.extend_from_slice(c);
            }
            out.action
                .extend_from_slice(&self.action[i * ad..(i + 1) * ad]);
            let comps = &self.components[i * k..(i + 1) * k];
            out.reward.push(eftb_api::reward(c, comps, self.fixed[i]));
            out.not_done.push(if self.terminal[i] { 0.0 } else { 1.0 });
        }
        debug_assert_eq!(out.obs.len(), size * row);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn reward_is_formed_from_the_character_at_sampling_time() {
        let mut buf = ReplayBuffer::new(4, 1, 1, 2);
        buf.push(
            &[0.0],
            &[0.5],
            &[2.0, -1.0],
            0.25,
            &[1.0],
            false,
            &[1.0, 0.0],
        );
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut b = Batch::default();
        buf.sample(3, &mut rng, true, 0.0, None, None, &mut b);
        assert_eq!(b.reward, vec![2.25; 3]);
        assert_eq!(&b.obs[..3], &[0.0, 1.0, 0.0]);
        // A fresh character relabels both the reward and the character input.
        let space = CharacterSpace::Finite {
            points: vec![vec![0.0, 2.0]],
        };
        buf.sample(3, &mut rng, true, 1.0, Some(&space), None, &mut b);
        assert_eq!(b.reward, vec![-1.75; 3]);
        assert_eq!(&b.next_obs[..3], &[1.0, 0.0, 2.0]);
        // Plain TD3: no character input, a fixed weighting.
        buf.sample(2, &mut rng, false, 0.0, None, Some(&[1.0, 1.0]), &mut b);
        assert_eq!(b.obs, vec![0.0, 0.0]);
        assert_eq!(b.reward, vec![1.25; 2]);
    }

    #[test]
    fn ring_overwrites_oldest() {
        let mut buf = ReplayBuffer::new(2, 1, 1, 1);
        for i in 0..5 {
            let v = i as f32;
            buf.push(&[v], &[0.0], &[v], 0.0, &[v], i == 4, &[1.0]);
        }
        assert_eq!(buf.len(), 2);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut b = Batch::default();
        buf.sample(50, &mut rng, false, 0.0, None, Some(&[1.0]), &mut b);
        assert!(b.reward.iter().all(|&r| r == 3.0 || r == 4.0));
        assert!(b.reward.contains(&4.0) && b.reward.contains(&3.0));
        for (r, nd) in b.reward.iter().zip(&b.not_done) {
            assert_eq!(*nd, if *r == 4.0 { 0.0 } else { 1.0 });
        }
    }
}
