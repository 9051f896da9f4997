//! With the `python` feature, the `eftb` binary embeds CPython: give it an rpath to the libpython
//! pyo3 was configured against, or the loader may pick an older system libpython.
fn main() {
    #[cfg(feature = "python")]
    pyo3_build_config::add_libpython_rpath_link_args();
}
