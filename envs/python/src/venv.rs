//! Finding the Python virtual environment: `$VIRTUAL_ENV` when set, else `.venv` in the working
//! directory or the nearest parent that has one (so tests run from a crate folder find the
//! repository's `.venv`).

use std::path::{Path, PathBuf};

/// A located virtual environment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Venv {
    /// The venv's folder (the one holding `pyvenv.cfg`): `$VIRTUAL_ENV` as given, or the
    /// `.venv` found.
    pub root: PathBuf,
    /// `lib/pythonX.Y/site-packages` folders, in name order.
    pub site_packages: Vec<PathBuf>,
    /// `version` (or `version_info`) from `pyvenv.cfg`, e.g. `3.11.7`.
    pub version: Option<String>,
}

impl Venv {
    /// `X.Y` of [`Venv::version`].
    pub fn major_minor(&self) -> Option<String> {
        let v = self.version.as_deref()?;
        let mut parts = v.split('.');
        Some(format!("{}.{}", parts.next()?, parts.next()?))
    }
}

const HOW: &str = "run scripts/setup-python.sh at the repository root, or set VIRTUAL_ENV";

/// Locate from explicit inputs (testable); see the module docs for the rule.
pub fn locate_from(virtual_env: Option<&Path>, cwd: &Path) -> Result<Venv, String> {
    let root = match virtual_env {
        Some(v) => v.to_path_buf(),
        None => cwd
            .ancestors()
            .map(|d| d.join(".venv"))
            .find(|d| d.join("pyvenv.cfg").is_file())
            .ok_or_else(|| {
                format!(
                    "no Python virtual environment: VIRTUAL_ENV is not set and no .venv in {} \
                     or its parents; {HOW}",
                    cwd.display()
                )
            })?,
    };
    let cfg = root.join("pyvenv.cfg");
    let text = std::fs::read_to_string(&cfg).map_err(|e| {
        format!(
            "{} is not a virtual environment ({}: {e}); {HOW}",
            root.display(),
            cfg.display()
        )
    })?;
    let version = text.lines().find_map(|line| {
        let (k, v) = line.split_once('=')?;
        matches!(k.trim(), "version" | "version_info").then(|| v.trim().to_string())
    });
    let mut site_packages: Vec<PathBuf> = std::fs::read_dir(root.join("lib"))
        .map_err(|e| format!("{}: cannot read lib/ ({e}); {HOW}", root.display()))?
        .filter_map(Result::ok)
        .map(|e| e.path().join("site-packages"))
        .filter(|p| p.is_dir())
        .collect();
    site_packages.sort();
    if site_packages.is_empty() {
        return Err(format!(
            "{}: no lib/python*/site-packages; {HOW}",
            root.display()
        ));
    }
    Ok(Venv {
        root,
        site_packages,
        version,
    })
}

/// Locate from the process environment and working directory.
pub fn locate() -> Result<Venv, String> {
    let cwd = std::env::current_dir().map_err(|e| format!("no working directory: {e}"))?;
    let ve = std::env::var_os("VIRTUAL_ENV").filter(|v| !v.is_empty());
    locate_from(ve.as_deref().map(Path::new), &cwd)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake_venv(dir: &Path, version: &str) {
        std::fs::create_dir_all(dir.join("lib/python3.11/site-packages")).unwrap();
        std::fs::write(
            dir.join("pyvenv.cfg"),
            format!("home = /usr/bin\nversion = {version}\n"),
        )
        .unwrap();
    }

    #[test]
    fn finds_dot_venv_in_a_parent_and_prefers_virtual_env() {
        let tmp = std::env::temp_dir().join(format!("eftb-venv-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        fake_venv(&tmp.join(".venv"), "3.11.7");
        let deep = tmp.join("a/b");
        std::fs::create_dir_all(&deep).unwrap();
        let v = locate_from(None, &deep).unwrap();
        assert_eq!(v.root, tmp.join(".venv"));
        assert_eq!(v.major_minor().as_deref(), Some("3.11"));
        assert_eq!(v.site_packages.len(), 1);

        let other = tmp.join("other");
        fake_venv(&other, "3.12.1");
        let v = locate_from(Some(&other), &deep).unwrap();
        assert_eq!(v.root, other);
        assert_eq!(v.major_minor().as_deref(), Some("3.12"));

        let err = locate_from(Some(&tmp.join("missing")), &deep).unwrap_err();
        assert!(err.contains("setup-python.sh"), "{err}");
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    #[test]
    fn missing_venv_is_a_clear_error() {
        let err = locate_from(None, Path::new("/")).unwrap_err();
        assert!(
            err.contains("VIRTUAL_ENV") && err.contains("setup-python.sh"),
            "{err}"
        );
    }
}
