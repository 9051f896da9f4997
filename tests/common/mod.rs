//! Helpers shared by the command-line tests.

use std::path::PathBuf;
use std::process::Command;

/// Run `eftb` with `args`: (succeeded, stdout, stderr).
pub fn eftb(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_eftb"))
        .args(args)
        .output()
        .expect("eftb runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A path `name` inside this test binary's own temporary folder `eftb-<tag>-<pid>`.
pub fn tmp(tag: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("eftb-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}
