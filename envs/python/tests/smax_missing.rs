//! `smax/<map>` with jaxmarl missing from the venv: a clear error saying how to install it.
//! Its own test binary (own interpreter): it hides jaxmarl from this process's imports.
#![cfg(feature = "python")]

use eftb_api::{EnvError, Params};
use eftb_python::pyo3::prelude::*;
use eftb_python::pyo3::types::PyModule;

#[test]
fn missing_jaxmarl_says_how_to_install_it() {
    // Start the bridge, then make `import jaxmarl` fail as it does where it is not installed
    // (a None entry in sys.modules raises ImportError on import).
    eftb_python::add_python_path(std::path::Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap();
    Python::attach(|py| -> PyResult<()> {
        let modules = PyModule::import(py, "sys")?.getattr("modules")?;
        modules.set_item("jaxmarl", py.None())
    })
    .unwrap();
    let err = match eftb_python::make("smax/2s3z", &Params::new()) {
        Ok(_) => panic!("built without jaxmarl"),
        Err(e) => e,
    };
    let text = err.to_string();
    assert!(matches!(err, EnvError::Backend(_)), "{text}");
    assert!(
        text.contains("smax/2s3z: jaxmarl is not installed in")
            && text.contains("scripts/setup-python.sh")
            && text.contains("requirements-smax.txt"),
        "{text}"
    );
    // Python's own reason is kept, and no traceback is dumped on the user.
    assert!(text.contains("(No module named"), "{text}");
    assert!(!text.contains("Traceback"), "{text}");
}
