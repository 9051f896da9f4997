//! Phase 1 of a step: the action arrays checked against the spaces (shape, contiguity, given
//! exactly when the space has that part), then every copy's joint action loaded from them and
//! checked by its environment. Nothing steps if any copy's actions are wrong; the error names
//! the field, or the copy and agent.

use eftb_api::Action;
use numpy::{PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use rayon::prelude::*;

use super::{run, CopyError, Dims, Inner, Slot};
use crate::errors;
use eftb_pair as pair;

/// An `ActionError` on the field `field` (`continuous` or `discrete`) of the step's arrays.
fn field_err(py: Python<'_>, field: &str, msg: String) -> PyErr {
    errors::action(py, format!("field '{field}': {msg}"))
}

/// The continuous actions `[E, N, A]` as one slice, when the space has a continuous part
/// (`dims.a > 0`; `None` exactly when it has none).
pub(super) fn continuous<'a>(
    py: Python<'_>,
    array: Option<&'a PyReadonlyArray3<'_, f32>>,
    dims: Dims,
) -> PyResult<Option<&'a [f32]>> {
    match (array, dims.a > 0) {
        (Some(c), true) => {
            if c.shape() != [dims.e, dims.n, dims.a] {
                return Err(field_err(
                    py,
                    "continuous",
                    format!(
                        "expected shape ({}, {}, {}) (num_envs, agents, action dim), got {:?}",
                        dims.e,
                        dims.n,
                        dims.a,
                        c.shape()
                    ),
                ));
            }
            Ok(Some(c.as_slice().map_err(|_| {
                field_err(py, "continuous", "the array must be C-contiguous".into())
            })?))
        }
        (None, true) => Err(field_err(
            py,
            "continuous",
            "missing: this environment's actions have a continuous part".into(),
        )),
        (Some(_), false) => Err(field_err(
            py,
            "continuous",
            "this environment's actions have no continuous part".into(),
        )),
        (None, false) => Ok(None),
    }
}

/// The discrete actions `[E, N]` as one slice, when some agent's space has a discrete part
/// (`has_discrete`; `None` exactly when none has).
pub(super) fn discrete<'a>(
    py: Python<'_>,
    array: Option<&'a PyReadonlyArray2<'_, i64>>,
    dims: Dims,
    has_discrete: bool,
) -> PyResult<Option<&'a [i64]>> {
    match (array, has_discrete) {
        (Some(x), true) => {
            if x.shape() != [dims.e, dims.n] {
                return Err(field_err(
                    py,
                    "discrete",
                    format!(
                        "expected shape ({}, {}) (num_envs, agents), got {:?}",
                        dims.e,
                        dims.n,
                        x.shape()
                    ),
                ));
            }
            Ok(Some(x.as_slice().map_err(|_| {
                field_err(py, "discrete", "the array must be C-contiguous".into())
            })?))
        }
        (None, true) => Err(field_err(
            py,
            "discrete",
            "missing: this environment's actions have a discrete part".into(),
        )),
        (Some(_), false) => Err(field_err(
            py,
            "discrete",
            "this environment's actions have no discrete part".into(),
        )),
        (None, false) => Ok(None),
    }
}

impl Inner {
    /// Every copy's joint action loaded from `cont` `[E, N, A]` and `disc` `[E, N]` (an agent
    /// already done gets its null action from `nulls`; a discrete value outside `i32` is
    /// saturated so the check reports it), then checked by its environment. `Some` with the
    /// lowest failing copy's error, and then nothing must step.
    pub(super) fn load_actions(
        &mut self,
        dims: Dims,
        nulls: &[Action],
        cont: Option<&[f32]>,
        disc: Option<&[i64]>,
    ) -> Option<CopyError> {
        let Dims { n, a, .. } = dims;
        let min_len = self.min_len(dims.e);
        let sequential = self.sequential(dims.e);
        let one = |(e, slot): (usize, &mut Slot)| {
            for (i, act) in slot.actions.iter_mut().enumerate() {
                if slot.some_done && slot.env.status(i).done() {
                    act.clone_from(&nulls[i]);
                    continue;
                }
                let dim = act.continuous.len();
                if let Some(c) = cont {
                    let at = (e * n + i) * a;
                    act.continuous.copy_from_slice(&c[at..at + dim]);
                }
                if let (Some(dsc), Some(v)) = (disc, act.discrete.as_mut()) {
                    // Out of i32: certainly outside the space; the nearest representable
                    // value makes the contract report it.
                    let raw = dsc[e * n + i];
                    *v = i32::try_from(raw).unwrap_or(if raw < 0 { i32::MIN } else { i32::MAX });
                }
            }
            slot.env
                .check_actions(&slot.actions)
                .err()
                .map(|err| (e, err))
        };
        let two_way = self.two_way();
        let slots = &mut self.slots;
        if sequential {
            return slots.iter_mut().enumerate().find_map(one);
        }
        if two_way {
            let h = dims.e / 2;
            let (lo, hi) = slots.split_at_mut(h);
            let (a, b) = pair::join(
                || lo.iter_mut().enumerate().find_map(&one),
                || {
                    hi.iter_mut()
                        .enumerate()
                        .map(|(e, s)| (h + e, s))
                        .find_map(&one)
                },
            );
            return a.or(b);
        }
        run(&self.pool, || {
            slots
                .par_iter_mut()
                .enumerate()
                .with_min_len(min_len)
                .filter_map(one)
                .min_by_key(|(e, _)| *e)
        })
    }
}
