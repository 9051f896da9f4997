//! Reading a suite file: its TOML parsed into the schema ([`super::file`]), then validated
//! ([`super::validate`]); every error names the file, the line and the key.

use std::path::Path;

use super::checks::Ctx;
use super::file::{Suite, SuiteError, SuiteFile};
use super::validate::validate;

impl Suite {
    /// Read and validate `path`; every error names the file, the line and the key.
    pub fn load(path: &Path) -> Result<Suite, SuiteError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| SuiteError::Read(path.to_path_buf(), e))?;
        Self::parse(path, &text)
    }

    /// [`Suite::load`] of text already read; `path` only names the file in errors and is kept in [`Suite::path`].
    pub fn parse(path: &Path, text: &str) -> Result<Suite, SuiteError> {
        let fname = path.display().to_string();
        let file: SuiteFile = toml::from_str(text).map_err(|e| SuiteError::Parse {
            file: fname.clone(),
            detail: e.to_string().trim_end().to_string(),
        })?;
        let cx = Ctx { file: fname, text };
        validate(&cx, &file)?;
        Ok(Suite {
            path: path.to_path_buf(),
            text: text.to_string(),
            file,
        })
    }

    /// The suite's `name`.
    pub fn name(&self) -> &str {
        self.file.name.get_ref()
    }
}
