//! The TraCI session of one [`SumoEnv`]: the embedded `eftb_sumo` module (loaded once per
//! process), starting its `SumoSim` (one SUMO process and TraCI connection), every call into it
//! with the environment's id in the error, reading the vehicle states it returns, and disposing
//! of it on drop. A backend error poisons the environment until the next reset.

use std::ffi::CString;
use std::sync::OnceLock;

use eftb_api::EnvError;
use eftb_driving::{ScenarioConfig, VehicleState};
use pyo3::prelude::*;
use pyo3::types::PyModule;

use super::network::description;
use super::SumoEnv;
use crate::runtime::{bridge, format_err};

const SUMO_SRC: &str = include_str!("../sumo.py");
static MODULE: OnceLock<Result<Py<PyModule>, String>> = OnceLock::new();

/// The SUMO module and the bridge (whose `build` serialises first imports across threads).
fn module_and_bridge(id: &str) -> Result<(Py<PyModule>, Py<PyModule>), EnvError> {
    let bridge_module = bridge(id)?;
    let r = MODULE.get_or_init(|| {
        Python::attach(|py| {
            let code = CString::new(SUMO_SRC).expect("sumo.py has no NUL byte");
            PyModule::from_code(py, &code, c"eftb_sumo.py", c"eftb_sumo")
                .map(|m| m.unbind())
                .map_err(|e| format_err(py, &e))
        })
    });
    match r {
        Ok(m) => Ok((Python::attach(|py| m.clone_ref(py)), bridge_module)),
        Err(msg) => Err(EnvError::Backend(format!(
            "{id}: the SUMO module did not load: {msg}"
        ))),
    }
}

/// A Python exception from the SUMO side as a contained backend error: SUMO missing from the
/// venv gives the install hint alone, anything else the traceback.
pub(super) fn sumo_err(py: Python<'_>, context: &str, err: &PyErr) -> EnvError {
    let missing = PyModule::import(py, "eftb_sumo")
        .and_then(|m| m.getattr("SumoMissing"))
        .map(|c| err.is_instance(py, &c))
        .unwrap_or(false);
    if missing {
        return EnvError::Backend(format!("{context}: {}", err.value(py)));
    }
    EnvError::Backend(format!(
        "{context}: SUMO (through TraCI) raised an exception\n{}",
        format_err(py, err)
    ))
}

/// Start the `SumoSim` of `cfg` for environment `id` (through the bridge's `build`, which
/// serialises first imports across threads).
pub(super) fn start(id: &str, cfg: &ScenarioConfig) -> Result<Py<PyAny>, EnvError> {
    let (m, bridge_module) = module_and_bridge(id)?;
    Python::attach(|py| -> Result<Py<PyAny>, EnvError> {
        let build = || -> PyResult<Py<PyAny>> {
            let d = description(py, cfg)?;
            let sim = m.bind(py).getattr("SumoSim")?;
            Ok(bridge_module
                .bind(py)
                .getattr("build")?
                .call1((sim, d))?
                .unbind())
        };
        build().map_err(|e| sumo_err(py, &format!("building {id}"), &e))
    })
}

impl SumoEnv {
    /// For tests: kill the SUMO process (a crash). The next call fails with a backend error.
    pub fn kill_simulation(&self) -> Result<(), EnvError> {
        self.call("kill", |py, sim| sim.call_method0(py, "kill").map(|_| ()))
    }

    /// For tests: have SUMO remove vehicle `vehicle` now, as it does with a vehicle it gives up
    /// on (the next step terminates an agent so removed, with the reason).
    pub fn remove_vehicle(&self, vehicle: usize) -> Result<(), EnvError> {
        self.call("remove", |py, sim| {
            sim.call_method1(py, "remove", (vehicle,)).map(|_| ())
        })
    }

    /// Run `f` on the simulation under the GIL; a Python exception becomes a backend error
    /// with context `"{id}: {what}"`. Once the environment is broken every call returns that
    /// error instead, and a fork whose copy failed has no simulation.
    pub(super) fn call<R>(
        &self,
        what: &str,
        f: impl FnOnce(Python<'_>, &Py<PyAny>) -> PyResult<R>,
    ) -> Result<R, EnvError> {
        if let Some(msg) = &self.broken {
            return Err(EnvError::Backend(msg.clone()));
        }
        let sim = self
            .sim
            .as_ref()
            .ok_or_else(|| EnvError::Backend(format!("{}: no simulation", self.spec.id)))?;
        Python::attach(|py| {
            f(py, sim).map_err(|e| sumo_err(py, &format!("{}: {what}", self.spec.id), &e))
        })
    }

    /// Keep a backend error as the environment's break (every later call returns it until
    /// `reset`); other errors pass through unrecorded. Returns `e`.
    pub(super) fn fail(&mut self, e: EnvError) -> EnvError {
        if let EnvError::Backend(m) = &e {
            self.broken = Some(m.clone());
        }
        e
    }

    /// Read `(flat, teleported, collided)` from `read()`/`step()` into the vehicle states;
    /// returns (teleported, collided) vehicle indices.
    pub(super) fn pull(&mut self, r: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<usize>)> {
        let (flat, tele, coll): (Vec<f64>, Vec<usize>, Vec<usize>) = r.extract()?;
        if flat.len() != 4 * self.states.len() {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "SUMO returned {} values for {} vehicles",
                flat.len(),
                self.states.len()
            )));
        }
        for (s, v) in self.states.iter_mut().zip(flat.chunks_exact(4)) {
            *s = (v[0] != 0.0).then(|| VehicleState {
                lane: v[1] as usize,
                position: v[2],
                speed: v[3],
            });
        }
        Ok((tele, coll))
    }
}

impl Drop for SumoEnv {
    fn drop(&mut self) {
        if let Some(sim) = self.sim.take() {
            Python::attach(|py| {
                let _ = sim.call_method0(py, "dispose");
            });
        }
    }
}
