//! With the `python` feature, give every binary of this package (tests, benches) an rpath to the
//! libpython pyo3 was configured against. Without it the dynamic loader may pick up an older
//! libpython of the base system, whose standard library and ABI do not match.
fn main() {
    #[cfg(feature = "python")]
    pyo3_build_config::add_libpython_rpath_link_args();
}
