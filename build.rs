//! Records the git commit the binary was built from (`EFTB_GIT_COMMIT`, for checkpoints) and,
//! with the `python` feature, links the libpython that pyo3 was configured against.
use std::process::Command;

fn main() {
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    println!(
        "cargo:rustc-env=EFTB_GIT_COMMIT={commit}{}",
        if dirty { "-dirty" } else { "" }
    );
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        println!("cargo:rerun-if-changed={dir}/HEAD");
        println!("cargo:rerun-if-changed={dir}/index");
    }
    println!("cargo:rerun-if-changed=build.rs");
    // With the `python` feature, the `eftb` binary embeds CPython: give it an rpath to the
    // libpython pyo3 was configured against, or the loader may pick an older system libpython.
    #[cfg(feature = "python")]
    pyo3_build_config::add_libpython_rpath_link_args();
}
