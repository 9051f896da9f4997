//! Copying values between Rust and Python: `--param` values to Python objects, reward lists and
//! observations (numpy arrays read in place) into Rust buffers.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::value::PyValue;

pub(crate) fn to_py<'py>(py: Python<'py>, v: &PyValue) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        PyValue::None => py.None().into_bound(py),
        PyValue::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        PyValue::Int(i) => i.into_pyobject(py)?.into_any(),
        PyValue::Float(f) => f.into_pyobject(py)?.into_any(),
        PyValue::Str(s) => s.into_pyobject(py)?.into_any(),
        PyValue::List(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(to_py(py, item)?)?;
            }
            list.into_any()
        }
    })
}

/// Copy a list of Python floats into `out`.
pub(crate) fn fill_f32(list: &Bound<'_, PyAny>, out: &mut [f32]) -> PyResult<()> {
    let list = list.cast::<PyList>()?;
    check_len(list.len(), out.len(), "reward list")?;
    for (o, v) in out.iter_mut().zip(list.iter()) {
        *o = v.extract::<f64>()? as f32;
    }
    Ok(())
}

pub(crate) fn fill_f64(list: &Bound<'_, PyAny>, out: &mut [f64]) -> PyResult<()> {
    let list = list.cast::<PyList>()?;
    check_len(list.len(), out.len(), "native reward list")?;
    for (o, v) in out.iter_mut().zip(list.iter()) {
        *o = v.extract::<f64>()?;
    }
    Ok(())
}

pub(crate) fn check_len(got: usize, want: usize, what: &str) -> PyResult<()> {
    if got != want {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{what} has {got} values, expected {want}"
        )));
    }
    Ok(())
}

/// Copy one observation (a float32 1-D numpy array read in place, anything else converted with
/// `flat32` first) into `out`.
pub(crate) fn read_obs(
    flat32: &Bound<'_, PyAny>,
    value: &Bound<'_, PyAny>,
    out: &mut [f32],
) -> PyResult<()> {
    fn copy(arr: &Bound<'_, PyArray1<f32>>, out: &mut [f32]) -> PyResult<bool> {
        // SAFETY: we hold the GIL and run no Python code while copying, so nothing modifies
        // the array meanwhile, and no Rust reference aliases it mutably. (This skips numpy's
        // borrow tracking, which costs about as much as the copy.)
        match unsafe { arr.as_slice() } {
            Ok(s) => {
                check_len(s.len(), out.len(), "observation")?;
                out.copy_from_slice(s);
                Ok(true)
            }
            Err(_) => Ok(false), // not contiguous
        }
    }
    if let Ok(arr) = value.cast::<PyArray1<f32>>() {
        if copy(arr, out)? {
            return Ok(());
        }
    }
    let converted = flat32.call1((value,))?;
    let arr = converted.cast::<PyArray1<f32>>()?;
    if !copy(arr, out)? {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "flat32 gave a non-contiguous array",
        ));
    }
    Ok(())
}
