//! A step's outputs: the buffers it returns ([`Outputs`]), the per-copy rows each copy writes
//! into ([`Rows`], [`CopyOut`]), and the NumPy arrays they become (`[E, N, last]`, `[E, N]`,
//! `[E]`).

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::{Dims, Slot};

/// What one step returns, copy-major: observations `[E, N, D]`, rewards, terminations and
/// truncations `[E, N]`, `done` `[E]`.
pub(super) struct Outputs {
    pub(super) obs: Vec<f32>,
    pub(super) rewards: Vec<f32>,
    pub(super) terminated: Vec<bool>,
    pub(super) truncated: Vec<bool>,
    pub(super) done: Vec<bool>,
}

impl Outputs {
    /// Zeroed buffers for `dims`; with `obs_zeroed` false the observations are only reserved
    /// (length 0), for the two-thread path that zeroes each half on its own thread.
    pub(super) fn new(dims: Dims, obs_zeroed: bool) -> Self {
        let Dims { e: ne, n, d, .. } = dims;
        let mut obs = Vec::with_capacity(ne * n * d);
        if obs_zeroed {
            obs.resize(ne * n * d, 0.0);
        }
        Outputs {
            obs,
            rewards: vec![0.0; ne * n],
            terminated: vec![false; ne * n],
            truncated: vec![false; ne * n],
            done: vec![false; ne],
        }
    }

    /// `(obs, rewards, terminated, truncated, done)` as NumPy arrays of the shapes above.
    pub(super) fn into_tuple(self, py: Python<'_>, dims: Dims) -> PyResult<Bound<'_, PyTuple>> {
        PyTuple::new(
            py,
            [
                array3(py, dims, self.obs, dims.d)?,
                array2(py, dims, self.rewards)?,
                array2(py, dims, self.terminated)?,
                array2(py, dims, self.truncated)?,
                PyArray1::from_vec(py, self.done).into_any(),
            ],
        )
    }
}

/// `v` as an array `[E, N, last]`.
pub(super) fn array3(
    py: Python<'_>,
    dims: Dims,
    v: Vec<f32>,
    last: usize,
) -> PyResult<Bound<'_, PyAny>> {
    let (e, n) = (dims.e, dims.n);
    Ok(PyArray1::from_vec(py, v).reshape([e, n, last])?.into_any())
}

/// `v` as an array `[E, N]`.
pub(super) fn array2<T: numpy::Element>(
    py: Python<'_>,
    dims: Dims,
    v: Vec<T>,
) -> PyResult<Bound<'_, PyAny>> {
    let (e, n) = (dims.e, dims.n);
    Ok(PyArray1::from_vec(py, v).reshape([e, n])?.into_any())
}

/// One copy's slot and its parts of the step's outputs: observations, rewards, terminations,
/// truncations, done, components, fixed terms, final observations, and its characters.
pub(super) type CopyOut<'a> = (
    &'a mut Slot,
    &'a mut [f32],
    &'a mut [f32],
    &'a mut [bool],
    &'a mut [bool],
    &'a mut bool,
    &'a mut [f32],
    &'a mut [f32],
    &'a mut [f32],
    &'a [f32],
);

/// The output rows of a run of consecutive copies, all but the observations (which the
/// two-thread path zeroes per half first): rewards, terminations, truncations `[.., N]`, done
/// `[..]`, components `[.., N, K]`, fixed terms `[.., N]`, final observations `[.., N, D]`, and
/// the copies' characters `[.., N, K]`.
pub(super) struct Rows<'a> {
    pub(super) rewards: &'a mut [f32],
    pub(super) terminated: &'a mut [bool],
    pub(super) truncated: &'a mut [bool],
    pub(super) done: &'a mut [bool],
    pub(super) components: &'a mut [f32],
    pub(super) fixed: &'a mut [f32],
    pub(super) final_obs: &'a mut [f32],
    pub(super) characters: &'a [f32],
}

impl<'a> Rows<'a> {
    /// The rows of the first `h` copies and those of the rest.
    pub(super) fn split_at(self, h: usize, dims: Dims) -> (Rows<'a>, Rows<'a>) {
        let Dims { n, d, k, .. } = dims;
        let (r0, r1) = self.rewards.split_at_mut(h * n);
        let (t0, t1) = self.terminated.split_at_mut(h * n);
        let (u0, u1) = self.truncated.split_at_mut(h * n);
        let (d0, d1) = self.done.split_at_mut(h);
        let (c0, c1) = self.components.split_at_mut(h * n * k);
        let (f0, f1) = self.fixed.split_at_mut(h * n);
        let (x0, x1) = self.final_obs.split_at_mut(h * n * d);
        let (h0, h1) = self.characters.split_at(h * n * k);
        (
            Rows {
                rewards: r0,
                terminated: t0,
                truncated: u0,
                done: d0,
                components: c0,
                fixed: f0,
                final_obs: x0,
                characters: h0,
            },
            Rows {
                rewards: r1,
                terminated: t1,
                truncated: u1,
                done: d1,
                components: c1,
                fixed: f1,
                final_obs: x1,
                characters: h1,
            },
        )
    }
}

/// `s` set to zeros, as the initialised slice it now is.
pub(super) fn zeroed(s: &mut [std::mem::MaybeUninit<f32>]) -> &mut [f32] {
    s.fill(std::mem::MaybeUninit::new(0.0));
    // SAFETY: every element was just written; `MaybeUninit<f32>` has `f32`'s layout.
    unsafe { &mut *(s as *mut [std::mem::MaybeUninit<f32>] as *mut [f32]) }
}
