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
    /// Rows in this batch (the configured `batch_size`).
    pub size: usize,
    /// `size x (obs_dim + K)`: the observation and the character.
    pub obs: Vec<f32>,
    /// `size x act_dim` actions in actor space `[-1, 1]` (continuous part, then proto-action).
    pub action: Vec<f32>,
    /// `size` rewards `c . components + fixed`, with each row's (possibly relabelled) character.
    pub reward: Vec<f32>,
    /// `size x (obs_dim + K)`: the next observation with the same character as `obs`.
    pub next_obs: Vec<f32>,
    /// `1 - terminated` (truncation is not termination: it still bootstraps).
    pub not_done: Vec<f32>,
    /// Sampling's scratch: per row its buffer index and `usize::MAX` where its character was
    /// relabelled (else the index again), and the relabelled characters in row order.
    index: Vec<usize>,
    relabelled: Vec<f32>,
}

/// Transitions stored row by row: each row is `[o, o', a, components, character, fixed,
/// terminal]` (the terminal flag as 0.0 or 1.0), so sampling a transition reads one contiguous
/// run of memory (three or four cache lines on `driving/ring`) instead of one line or two from
/// each of seven arrays.
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    k: usize,
    len: usize,
    next: usize,
    /// `len` rows of [`ReplayBuffer::stride`] values.
    rows: Vec<f32>,
}

/// A buffer of `elems` values, allocated whole up front (pages not yet written cost no memory,
/// so a buffer's resident size still grows with what it holds) and, on Linux, advised to use
/// huge pages: sampling reads rows at random from hundreds of megabytes, and with 4 KB pages
/// nearly every row missed the TLB as well as the caches.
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
    /// An empty ring of `capacity` transitions (must be positive) with observations of `obs_dim`,
    /// actions of `act_dim` and `k` reward components; the whole ring is allocated up front.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize, k: usize) -> Self {
        assert!(capacity > 0, "replay capacity must be positive");
        Self {
            capacity,
            obs_dim,
            act_dim,
            k,
            len: 0,
            next: 0,
            rows: column(capacity * Self::row_len(obs_dim, act_dim, k)),
        }
    }

    /// Values in one row: both observations, the action, the components and the character,
    /// the fixed term and the terminal flag.
    fn row_len(obs_dim: usize, act_dim: usize, k: usize) -> usize {
        2 * obs_dim + act_dim + 2 * k + 2
    }

    fn stride(&self) -> usize {
        Self::row_len(self.obs_dim, self.act_dim, self.k)
    }

    /// Where each part of a row starts: `[o, o', a, components, character, fixed, terminal]`.
    fn offsets(&self) -> [usize; 7] {
        let (od, ad, k) = (self.obs_dim, self.act_dim, self.k);
        [
            0,
            od,
            2 * od,
            2 * od + ad,
            2 * od + ad + k,
            2 * od + ad + 2 * k,
            2 * od + ad + 2 * k + 1,
        ]
    }

    /// Bytes one stored transition takes (observations, action, components, character, fixed
    /// term, terminal flag, four bytes each): a full buffer takes `capacity` times this.
    pub fn bytes_per_transition(obs_dim: usize, act_dim: usize, k: usize) -> usize {
        4 * Self::row_len(obs_dim, act_dim, k)
    }

    /// Transitions stored (at most the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Reward components `K` per transition (0 for plain TD3).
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
    ) -> usize {
        assert_eq!(obs.len(), self.obs_dim);
        assert_eq!(next_obs.len(), self.obs_dim);
        assert_eq!(action.len(), self.act_dim);
        assert_eq!(components.len(), self.k);
        assert_eq!(character.len(), self.k);
        let (s, offsets) = (self.stride(), self.offsets());
        let at = if self.len < self.capacity {
            self.rows.resize((self.len + 1) * s, 0.0);
            self.len += 1;
            (self.len - 1) * s
        } else {
            self.next * s
        };
        let row = &mut self.rows[at..at + s];
        let parts: [&[f32]; 7] = [
            obs,
            next_obs,
            action,
            components,
            character,
            &[fixed],
            &[if terminal { 1.0 } else { 0.0 }],
        ];
        for (part, &off) in parts.iter().zip(&offsets) {
            row[off..off + part.len()].copy_from_slice(part);
        }
        self.next = (self.next + 1) % self.capacity;
        at / s
    }

    /// Part `p` of every stored row, `width` values each, in row order.
    fn part(&self, p: usize, width: usize) -> impl Iterator<Item = &[f32]> + '_ {
        let off = self.offsets()[p];
        self.rows
            .chunks_exact(self.stride())
            .map(move |r| &r[off..off + width])
    }

    /// Write the stored transitions (only the filled part) and the ring position: each part of
    /// the rows as one column, as the buffer stored them before it kept rows (the same file).
    pub fn save_state(&self, w: &mut StateWriter) -> std::io::Result<()> {
        let (od, ad, k, n) = (self.obs_dim, self.act_dim, self.k, self.len);
        w.usize(self.capacity)?;
        w.usize(self.len)?;
        w.usize(self.next)?;
        w.f32s_from(n * od, self.part(0, od))?;
        w.f32s_from(n * od, self.part(1, od))?;
        w.f32s_from(n * ad, self.part(2, ad))?;
        w.f32s_from(n * k, self.part(3, k))?;
        w.f32s_from(n, self.part(5, 1))?;
        w.f32s_from(n * k, self.part(4, k))?;
        w.bools_from(n, self.part(6, 1).map(|t| t[0] != 0.0))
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
        let (od, ad, k, s) = (self.obs_dim, self.act_dim, self.k, self.stride());
        let off = self.offsets();
        let f = |what: &str| format!("{field} {what}");
        self.rows.clear();
        self.rows.resize(len * s, 0.0);
        let rows = &mut self.rows;
        // Each column's `i`-th run of `width` values is part `p` of row `i`.
        let mut into = |what: &str, p: usize, width: usize| {
            if width == 0 {
                return r.f32s_into(&f(what), Some(0), &mut Vec::new());
            }
            r.f32s_rows(&f(what), Some(len * width), width, |_, i, v| {
                rows[i * s + off[p]..i * s + off[p] + width].copy_from_slice(v);
            })
        };
        into("observations", 0, od)?;
        into("next observations", 1, od)?;
        into("actions", 2, ad)?;
        into("reward components", 3, k)?;
        into("fixed rewards", 5, 1)?;
        into("characters", 4, k)?;
        r.bools_each(&f("terminal flags"), len, |i, t| {
            rows[i * s + off[6]] = if t { 1.0 } else { 0.0 };
        })?;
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
            let s = self.stride();
            let base = self.rows[i * s..(i + 1) * s].as_ptr();
            let mut p = 0;
            while p < s {
                // SAFETY: prefetching reads nothing and cannot fault; `p` is inside row `i`.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(base.add(p) as *const i8) };
                p += 16;
            }
            // The row's last value may sit on the next line.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(base.add(s - 1) as *const i8) };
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
    pub fn sample<R: Rng>(
        &self,
        size: usize,
        rng: &mut R,
        character_in_input: bool,
        relabel: f32,
        space: Option<&CharacterSpace>,
        fixed_character: Option<&[f32]>,
        out: &mut Batch,
    ) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let len = self.len;
        self.fill(
            size,
            &mut |rng: &mut R| rng.gen_range(0..len),
            rng,
            character_in_input,
            relabel,
            space,
            fixed_character,
            out,
        );
    }

    /// As [`ReplayBuffer::sample`], the rows being `slots` (drawn elsewhere, e.g. by a
    /// prioritized sampler) in order; relabelling still draws from `rng`.
    #[allow(clippy::too_many_arguments)]
    pub fn sample_slots<R: Rng>(
        &self,
        slots: &[usize],
        rng: &mut R,
        character_in_input: bool,
        relabel: f32,
        space: Option<&CharacterSpace>,
        fixed_character: Option<&[f32]>,
        out: &mut Batch,
    ) {
        assert!(
            slots.iter().all(|&i| i < self.len),
            "a slot beyond the filled buffer"
        );
        let mut at = 0;
        self.fill(
            slots.len(),
            &mut |_: &mut R| {
                at += 1;
                slots[at - 1]
            },
            rng,
            character_in_input,
            relabel,
            space,
            fixed_character,
            out,
        );
    }

    /// The rows `pick` names, one per draw, with their relabelled characters.
    #[allow(clippy::too_many_arguments)]
    fn fill<R: Rng>(
        &self,
        size: usize,
        pick: &mut dyn FnMut(&mut R) -> usize,
        rng: &mut R,
        character_in_input: bool,
        relabel: f32,
        space: Option<&CharacterSpace>,
        fixed_character: Option<&[f32]>,
        out: &mut Batch,
    ) {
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
            let i = pick(rng);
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
        let (s, off) = (self.stride(), self.offsets());
        let mut relabelled = out.relabelled.chunks(k.max(1));
        for (r, pair) in out.index.chunks(2).enumerate() {
            if let Some(ahead) = out.index.get(2 * (r + AHEAD)) {
                self.prefetch(*ahead);
            }
            let i = pair[0];
            let rw = &self.rows[i * s..(i + 1) * s];
            let c: &[f32] = match (fixed_character, pair[1]) {
                (Some(fc), _) => fc,
                (None, usize::MAX) => relabelled.next().expect("a relabelled character"),
                (None, _) => &rw[off[4]..off[4] + k],
            };
            out.obs.extend_from_slice(&rw[..od]);
            out.next_obs.extend_from_slice(&rw[od..2 * od]);
            if character_in_input {
                out.obs.extend_from_slice(c);
                out.next_obs.extend_from_slice(c);
            }
            out.action.extend_from_slice(&rw[off[2]..off[2] + ad]);
            let comps = &rw[off[3]..off[3] + k];
            out.reward.push(eftb_api::reward(c, comps, rw[off[5]]));
            out.not_done.push(1.0 - rw[off[6]]);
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

    /// A buffer with `n` pushes of distinct values into capacity `cap`.
    fn filled(cap: usize, n: usize) -> ReplayBuffer {
        let mut buf = ReplayBuffer::new(cap, 3, 2, 2);
        for t in 0..n {
            let v = |j: usize| (100 * t + j) as f32;
            buf.push(
                &[v(0), v(1), v(2)],
                &[v(3), v(4)],
                &[v(5), v(6)],
                v(7),
                &[v(8), v(9), v(10)],
                t % 3 == 0,
                &[v(11), v(12)],
            );
        }
        buf
    }

    #[test]
    fn saved_state_is_the_column_file_and_reads_back_row_by_row() {
        use crate::state::{verify, StateReader, StateWriter};
        // 7 pushes into 5 slots: the ring has wrapped, rows 0 and 1 hold pushes 5 and 6.
        let buf = filled(5, 7);
        let mut got = Vec::new();
        let mut w = StateWriter::new(&mut got);
        buf.save_state(&mut w).unwrap();
        w.finish().unwrap();
        // The file as the column-per-part buffer wrote it: each part's values in slot order.
        let slot_push = [5usize, 6, 2, 3, 4];
        let col = |j: &[usize]| -> Vec<f32> {
            slot_push
                .iter()
                .flat_map(|&t| j.iter().map(move |&j| (100 * t + j) as f32))
                .collect()
        };
        let mut want = Vec::new();
        let mut w = StateWriter::new(&mut want);
        w.usize(5).unwrap();
        w.usize(5).unwrap();
        w.usize(2).unwrap();
        w.f32s(&col(&[0, 1, 2])).unwrap();
        w.f32s(&col(&[8, 9, 10])).unwrap();
        w.f32s(&col(&[3, 4])).unwrap();
        w.f32s(&col(&[5, 6])).unwrap();
        w.f32s(&col(&[7])).unwrap();
        w.f32s(&col(&[11, 12])).unwrap();
        let terminal: Vec<bool> = slot_push.iter().map(|t| t % 3 == 0).collect();
        w.bools(&terminal).unwrap();
        w.finish().unwrap();
        assert_eq!(got, want);

        // Read back: the same rows, so the same samples from the same stream.
        let len = verify(&mut got.as_slice()).unwrap();
        let mut back = ReplayBuffer::new(5, 3, 2, 2);
        back.load_state(&mut StateReader::new(&mut got.as_slice(), len), "buffer")
            .unwrap();
        assert_eq!(back.rows, buf.rows);
        assert_eq!((back.len, back.next), (buf.len, buf.next));
        let draw = |b: &ReplayBuffer| {
            let mut batch = Batch::default();
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            b.sample(64, &mut rng, true, 0.0, None, None, &mut batch);
            batch
        };
        let (b1, b2) = (draw(&buf), draw(&back));
        assert_eq!(
            (b1.obs, b1.reward, b1.not_done),
            (b2.obs, b2.reward, b2.not_done)
        );
    }

    #[test]
    fn sampled_rows_hold_their_own_transition() {
        let buf = filled(8, 6);
        let mut b = Batch::default();
        buf.sample(
            200,
            &mut ChaCha8Rng::seed_from_u64(1),
            true,
            0.0,
            None,
            None,
            &mut b,
        );
        for r in 0..200 {
            let t = (b.obs[5 * r] / 100.0) as usize;
            let v = |j: usize| (100 * t + j) as f32;
            assert_eq!(&b.obs[5 * r..5 * r + 5], &[v(0), v(1), v(2), v(11), v(12)]);
            assert_eq!(
                &b.next_obs[5 * r..5 * r + 5],
                &[v(8), v(9), v(10), v(11), v(12)]
            );
            assert_eq!(&b.action[2 * r..2 * r + 2], &[v(3), v(4)]);
            assert_eq!(
                b.reward[r],
                eftb_api::reward(&[v(11), v(12)], &[v(5), v(6)], v(7))
            );
            assert_eq!(b.not_done[r], if t.is_multiple_of(3) { 0.0 } else { 1.0 });
        }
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
