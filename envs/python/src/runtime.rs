//! The embedded interpreter: started once per process, pointed at the venv, with the bridge's
//! Python half (`bridge.py`) loaded as the module `eftb_bridge`, and its highway-env adapter
//! (`highway.py`) as `eftb_highway`.

use std::ffi::CString;
use std::sync::OnceLock;

use eftb_api::EnvError;
use pyo3::prelude::*;
use pyo3::types::{PyList, PyModule};

use crate::venv;

const BRIDGE_SRC: &str = include_str!("bridge.py");
/// The highway-env adapter, loaded as `eftb_highway` right after the bridge (whose base class
/// and space readers it imports; highway-env itself is imported only when an environment is built).
const HIGHWAY_SRC: &str = include_str!("highway.py");
/// The SMAX adapter, loaded as `eftb_smax` only when a `smax/` environment is built (it imports
/// jax, which the other environments never need).
const SMAX_SRC: &str = include_str!("smax.py");

static BRIDGE: OnceLock<Result<Py<PyModule>, String>> = OnceLock::new();
static SMAX: OnceLock<Result<Py<PyModule>, String>> = OnceLock::new();

/// A Python exception as text: type, message and traceback, as Python prints them.
pub(crate) fn format_err(py: Python<'_>, err: &PyErr) -> String {
    let formatted = (|| -> PyResult<String> {
        let tb = PyModule::import(py, "traceback")?;
        let lines = tb.call_method1(
            "format_exception",
            (err.get_type(py), err.value(py), err.traceback(py)),
        )?;
        let parts: Vec<String> = lines.extract()?;
        Ok(parts.concat())
    })();
    match formatted {
        Ok(s) => s.trim_end().to_string(),
        Err(_) => err.to_string(),
    }
}

/// A Python exception as the contract's typed error.
pub(crate) fn backend_err(py: Python<'_>, context: &str, err: &PyErr) -> EnvError {
    EnvError::Backend(format!(
        "{context}: Python raised an exception\n{}",
        format_err(py, err)
    ))
}

/// Start CPython with a fixed hash seed (so set and dict orders of strings, and anything that
/// depends on them, repeat from process to process), no signal handlers (Ctrl-C stays Rust's)
/// and no user site-packages. Safe to call again; does nothing when already started.
fn start_interpreter() -> Result<(), String> {
    use pyo3::ffi;
    // SAFETY: plain CPython embedding calls, made once (guarded by the OnceLock in `bridge`)
    // before any other use of the interpreter in this process; the GIL is released at the end,
    // as pyo3 expects of an initialised interpreter.
    unsafe {
        if ffi::Py_IsInitialized() != 0 {
            return Ok(());
        }
        let mut config = std::mem::MaybeUninit::<ffi::PyConfig>::uninit();
        ffi::PyConfig_InitPythonConfig(config.as_mut_ptr());
        let mut config = config.assume_init();
        config.use_hash_seed = 1;
        config.hash_seed = 0;
        config.install_signal_handlers = 0;
        config.user_site_directory = 0;
        config.parse_argv = 0;
        let status = ffi::Py_InitializeFromConfig(&config);
        ffi::PyConfig_Clear(&mut config);
        if ffi::PyStatus_Exception(status) != 0 {
            let msg = if status.err_msg.is_null() {
                "unknown error".to_string()
            } else {
                std::ffi::CStr::from_ptr(status.err_msg)
                    .to_string_lossy()
                    .into_owned()
            };
            return Err(format!("could not start the embedded Python: {msg}"));
        }
        ffi::PyEval_SaveThread();
    }
    Ok(())
}

fn setup(py: Python<'_>, venv: &venv::Venv) -> PyResult<Py<PyModule>> {
    let sys = PyModule::import(py, "sys")?;
    let info = sys.getattr("version_info")?;
    let major: u32 = info.getattr("major")?.extract()?;
    let minor: u32 = info.getattr("minor")?.extract()?;
    let embedded = format!("{major}.{minor}");
    if let Some(mm) = venv.major_minor() {
        if mm != embedded {
            return Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
                "the venv at {} is Python {mm} but eftb embeds Python {embedded}; recreate it \
                 with the interpreter eftb was built against (scripts/setup-python.sh)",
                venv.root.display()
            )));
        }
    }
    // pygame (under mpe2 and highway-env) wants a display and a sound card unless told not to.
    let os = PyModule::import(py, "os")?;
    let environ = os.getattr("environ")?;
    for (k, v) in [
        ("SDL_VIDEODRIVER", "dummy"),
        ("SDL_AUDIODRIVER", "dummy"),
        ("PYGAME_HIDE_SUPPORT_PROMPT", "1"),
    ] {
        environ.call_method1("setdefault", (k, v))?;
    }
    // The venv's site-packages go first, or older copies in the base installation win.
    let site = PyModule::import(py, "site")?;
    let path = sys.getattr("path")?.cast_into::<PyList>()?;
    let before: Vec<String> = path.extract()?;
    for sp in &venv.site_packages {
        site.call_method1("addsitedir", (sp.to_string_lossy().into_owned(),))?;
    }
    let after: Vec<String> = path.extract()?;
    let mut reordered: Vec<String> = after
        .iter()
        .filter(|p| !before.contains(p))
        .cloned()
        .collect();
    reordered.extend(before);
    sys.setattr("path", reordered)?;
    // As in a venv's own interpreter: prefix is the venv, base_prefix the installation.
    let root = venv.root.to_string_lossy().into_owned();
    sys.setattr("prefix", &root)?;
    sys.setattr("exec_prefix", &root)?;

    let code = CString::new(BRIDGE_SRC).expect("bridge.py has no NUL byte");
    let module = PyModule::from_code(py, &code, c"eftb_bridge.py", c"eftb_bridge")?;
    let code = CString::new(HIGHWAY_SRC).expect("highway.py has no NUL byte");
    PyModule::from_code(py, &code, c"eftb_highway.py", c"eftb_highway")?;
    Ok(module.unbind())
}

/// The bridge module, starting the interpreter and locating the venv on first use.
pub(crate) fn bridge(py_context: &str) -> Result<Py<PyModule>, EnvError> {
    let r = BRIDGE.get_or_init(|| {
        let venv = venv::locate()?;
        start_interpreter()?;
        Python::attach(|py| setup(py, &venv).map_err(|e| format_err(py, &e)))
    });
    match r {
        Ok(m) => Ok(Python::attach(|py| m.clone_ref(py))),
        Err(msg) => Err(EnvError::Backend(format!(
            "{py_context}: the Python bridge is unavailable: {msg}"
        ))),
    }
}

/// The SMAX adapter module (after the bridge itself; see [`bridge`]).
pub(crate) fn smax_module(py_context: &str) -> Result<Py<PyModule>, EnvError> {
    bridge(py_context)?;
    let r = SMAX.get_or_init(|| {
        Python::attach(|py| {
            let code = CString::new(SMAX_SRC).expect("smax.py has no NUL byte");
            PyModule::from_code(py, &code, c"eftb_smax.py", c"eftb_smax")
                .map(|m| m.unbind())
                .map_err(|e| format_err(py, &e))
        })
    });
    match r {
        Ok(m) => Ok(Python::attach(|py| m.clone_ref(py))),
        Err(msg) => Err(EnvError::Backend(format!(
            "{py_context}: the SMAX adapter did not load: {msg}"
        ))),
    }
}

/// Put `dir` at the front of the embedded interpreter's `sys.path` (starting it if needed), so
/// `pz/<module>` can name a module of your own. `PYTHONPATH` works as well, read once at start.
pub fn add_python_path(dir: &std::path::Path) -> Result<(), EnvError> {
    let dir = dir.to_string_lossy().into_owned();
    bridge("add_python_path")?;
    Python::attach(|py| {
        let sys = PyModule::import(py, "sys")?;
        let path = sys.getattr("path")?.cast_into::<PyList>()?;
        if !path.contains(&dir)? {
            path.insert(0, &dir)?;
        }
        Ok(())
    })
    .map_err(|e: PyErr| Python::attach(|py| backend_err(py, "add_python_path", &e)))
}
