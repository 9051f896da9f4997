//! The crate's import arrows point one way: the registry lists the learners, and no module
//! below it (a learner, the traits and entry types of `learner.rs`, `team.rs`) names the
//! registry back. A new `use crate::registry` in a learner fails here.

use std::path::{Path, PathBuf};

/// Every `.rs` file below `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn nothing_below_the_registry_names_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut checked = 0;
    let mut offenders = Vec::new();
    for p in &files {
        let name = p.strip_prefix(&src).unwrap().to_string_lossy().into_owned();
        if name == "registry.rs" || name == "lib.rs" {
            continue;
        }
        checked += 1;
        for (n, line) in std::fs::read_to_string(p).unwrap().lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if code.contains("registry") {
                offenders.push(format!("src/{name}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        files.iter().any(|p| p.ends_with("td3/mod.rs")) && checked > 20,
        "read {checked} files"
    );
    assert!(
        offenders.is_empty(),
        "modules below the registry name it:\n{}",
        offenders.join("\n")
    );
}
