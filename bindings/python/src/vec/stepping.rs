//! Phase 2 of a step: every copy stepped with its checked actions, its outputs written into its
//! rows, and a finished copy auto-reset (its last observation kept as the final one). The copies
//! run on the calling thread (one thread or one copy), in two halves on the calling thread and
//! the spinning partner of `eftb_pair` (exactly two threads), or on rayon's pool (more). Every
//! path gives the same outputs, and the lowest failing copy's error.

use eftb_api::Collect;
use eftb_pair as pair;
use rayon::prelude::*;

use super::outputs::{zeroed, CopyOut, Outputs, Rows};
use super::{episode_seed, run, CopyError, Dims, Inner, Slot};

impl Inner {
    /// Step every copy, collect outputs, auto-reset finished copies.
    pub(super) fn step(&mut self, dims: Dims) -> Result<Outputs, CopyError> {
        let sequential = self.sequential(dims.e);
        let two_way = self.two_way() && !sequential;
        // On two threads each half zeroes its own part of the observations (the largest
        // output) beside the other instead of one serial memset before the split.
        let mut out = Outputs::new(dims, !two_way);
        let res = if sequential {
            self.step_here(dims, &mut out)
        } else if two_way {
            self.step_two_way(dims, &mut out)
        } else {
            self.step_on_pool(dims, &mut out)
        };
        match res {
            Some(err) => Err(err),
            None => Ok(out),
        }
    }

    /// Every copy on the calling thread.
    fn step_here(&mut self, dims: Dims, out: &mut Outputs) -> Option<CopyError> {
        let seed = self.seed;
        let (slots, obs, rows) = parts(self, out);
        step_rows(seed, dims, 0, slots, obs, rows)
    }

    /// Two threads: the first half of the copies here, the second on the spinning partner
    /// (`pair`); the lower copy's error wins, as in the other paths.
    fn step_two_way(&mut self, dims: Dims, out: &mut Outputs) -> Option<CopyError> {
        let Dims { e: ne, n, d, .. } = dims;
        let seed = self.seed;
        let h = ne / 2;
        let (slots, obs, rows) = parts(self, out);
        let (s0, s1) = slots.split_at_mut(h);
        let (o0, o1) = obs.spare_capacity_mut()[..ne * n * d].split_at_mut(h * n * d);
        let (w0, w1) = rows.split_at(h, dims);
        let (a, b) = pair::join(
            || step_rows(seed, dims, 0, s0, zeroed(o0), w0),
            || step_rows(seed, dims, h, s1, zeroed(o1), w1),
        );
        // SAFETY: both halves zeroed their part (`zeroed`), so every element of the first
        // `ne * n * d` is initialised.
        unsafe { obs.set_len(ne * n * d) };
        a.or(b)
    }

    /// Every copy on rayon's pool (or `num_threads`' own), in tasks of at least `min_len`.
    fn step_on_pool(&mut self, dims: Dims, out: &mut Outputs) -> Option<CopyError> {
        let Dims { n, d, k, .. } = dims;
        let seed = self.seed;
        let min_len = self.min_len(dims.e);
        let Inner {
            slots,
            pool,
            characters,
            components,
            fixed,
            final_obs,
            ..
        } = self;
        let work = || {
            (
                slots.par_iter_mut(),
                out.obs.par_chunks_mut(n * d),
                out.rewards.par_chunks_mut(n),
                out.terminated.par_chunks_mut(n),
                out.truncated.par_chunks_mut(n),
                out.done.par_iter_mut(),
                components.par_chunks_mut(n * k),
                fixed.par_chunks_mut(n),
                final_obs.par_chunks_mut(n * d),
                characters.par_chunks(n * k),
            )
                .into_par_iter()
                .enumerate()
                .with_min_len(min_len)
                .filter_map(|x| step_copy(seed, d, x))
                .min_by_key(|(e, _)| *e)
        };
        run(pool, work)
    }
}

/// The slots, the observations and the other rows of the step, borrowed apart.
fn parts<'a>(
    inner: &'a mut Inner,
    out: &'a mut Outputs,
) -> (&'a mut [Slot], &'a mut Vec<f32>, Rows<'a>) {
    let rows = Rows {
        rewards: &mut out.rewards,
        terminated: &mut out.terminated,
        truncated: &mut out.truncated,
        done: &mut out.done,
        components: &mut inner.components,
        fixed: &mut inner.fixed,
        final_obs: &mut inner.final_obs,
        characters: &inner.characters,
    };
    (&mut inner.slots, &mut out.obs, rows)
}

/// Copies `e0..` of the step, on the calling thread: their slots, observation rows and other
/// rows; stops at the first error.
fn step_rows(
    seed: u64,
    dims: Dims,
    e0: usize,
    slots: &mut [Slot],
    obs: &mut [f32],
    rows: Rows<'_>,
) -> Option<CopyError> {
    let Dims { n, d, k, .. } = dims;
    let Rows {
        rewards,
        terminated,
        truncated,
        done,
        components,
        fixed,
        final_obs,
        characters,
    } = rows;
    // Indexed rather than a ten-way `zip`, whose iterator state did not fit in registers (8 %
    // of a step's time in profiles).
    let (nd, nk) = (n * d, n * k);
    for (j, slot) in slots.iter_mut().enumerate() {
        let x = (
            slot,
            &mut obs[j * nd..(j + 1) * nd],
            &mut rewards[j * n..(j + 1) * n],
            &mut terminated[j * n..(j + 1) * n],
            &mut truncated[j * n..(j + 1) * n],
            &mut done[j],
            &mut components[j * nk..(j + 1) * nk],
            &mut fixed[j * n..(j + 1) * n],
            &mut final_obs[j * nd..(j + 1) * nd],
            &characters[j * nk..(j + 1) * nk],
        );
        if let Some(err) = step_copy(seed, d, (e0 + j, x)) {
            return Some(err);
        }
    }
    None
}

/// Step copy `e` (under the base `seed`, observations padded to `d`): its outputs written into
/// its rows; if every agent is done, the final observation kept, `done` set and the next
/// episode reset. `Some` with the copy's error if its step or reset failed.
#[inline]
fn step_copy(
    seed: u64,
    d: usize,
    (e, (slot, obs, rew, term, trunc, done, comp, fix, fin, chr)): (usize, CopyOut<'_>),
) -> Option<CopyError> {
    let env = slot.env.as_mut();
    // The actions were checked in phase 1: one call steps and collects every agent's outputs
    // (`Env::step_collect`; a backend's override skips the second check).
    let out = Collect {
        components: comp,
        fixed: fix,
        rewards: rew,
        terminated: term,
        truncated: trunc,
    };
    let finished = match env.step_collect(&slot.actions, chr, out) {
        Ok(f) => f,
        Err(err) => return Some((e, err)),
    };
    if finished {
        env.observe_all(d, fin);
        slot.episode += 1;
        *done = true;
        if let Err(err) = env.reset(episode_seed(seed, e as u64, slot.episode)) {
            return Some((e, err));
        }
        slot.refresh_done();
    } else {
        slot.some_done = term.iter().zip(trunc.iter()).any(|(a, b)| *a || *b);
    }
    slot.env.observe_all(d, obs);
    None
}
