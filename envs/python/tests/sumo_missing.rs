//! SUMO missing from the venv: building a `sumo/` env is a clear error saying how to install it.
//! A test binary of its own, since it hides the `sumo` package from the whole interpreter.
#![cfg(feature = "python")]

use eftb_api::{EnvError, Params};
use eftb_python::pyo3::prelude::*;

#[test]
fn sumo_missing_from_the_venv_says_how_to_install_it() {
    eftb_python::add_python_path(std::path::Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap();
    // `import sumo` now raises ImportError, as in a venv without eclipse-sumo.
    Python::attach(|py| py.run(c"import sys; sys.modules['sumo'] = None", None, None)).unwrap();
    let err = match eftb_python::make("sumo/ring", &Params::new()) {
        Ok(_) => panic!("built without SUMO"),
        Err(e) => e,
    };
    let EnvError::Backend(msg) = &err else {
        panic!("{err:?}")
    };
    assert!(
        msg.starts_with("building sumo/ring: SUMO is not installed"),
        "{msg}"
    );
    assert!(
        msg.contains("scripts/setup-python.sh") && msg.contains("eclipse-sumo"),
        "{msg}"
    );
    assert!(
        !msg.contains("Traceback"),
        "the hint alone, no traceback: {msg}"
    );
    // Back in place, the same call builds.
    Python::attach(|py| py.run(c"import sys; del sys.modules['sumo']", None, None)).unwrap();
    assert!(eftb_python::make("sumo/ring", &Params::new()).is_ok());
}
