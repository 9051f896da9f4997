//! The primitives of suite validation ([`super::validate`]): where an error is ([`Ctx`]: the
//! file and its text, so that a byte offset becomes a line) and the checks every section uses.

use std::ops::Range;

use toml::Spanned;

use super::file::{line_of, SuiteError};

/// Where validation is: the file's name and text (to turn byte offsets into lines).
pub(super) struct Ctx<'a> {
    /// The file's name as errors print it.
    pub(super) file: String,
    /// The file's text.
    pub(super) text: &'a str,
}

impl Ctx<'_> {
    /// A [`SuiteError::Value`] at the line of `span`, naming `key`.
    pub(super) fn err(
        &self,
        span: Range<usize>,
        key: &str,
        detail: impl Into<String>,
    ) -> SuiteError {
        SuiteError::Value {
            file: self.file.clone(),
            line: line_of(self.text, span.start),
            key: key.to_string(),
            detail: detail.into(),
        }
    }
}

/// Whether `s` is a name: non-empty, lower-case letters, digits, `_` and `-`.
pub(super) fn is_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-')
}

/// Refuse 0 for `key`.
pub(super) fn positive(cx: &Ctx, v: &Spanned<u64>, key: &str) -> Result<(), SuiteError> {
    if *v.get_ref() == 0 {
        return Err(cx.err(v.span(), key, "must be at least 1"));
    }
    Ok(())
}

/// Refuse an empty list of noise levels, or a level not finite or below 0, for `key`.
pub(super) fn noise_levels(cx: &Ctx, v: &Spanned<Vec<f64>>, key: &str) -> Result<(), SuiteError> {
    if v.get_ref().is_empty() {
        return Err(cx.err(v.span(), key, "give at least one level (e.g. [0.0])"));
    }
    for x in v.get_ref() {
        if !(x.is_finite() && *x >= 0.0) {
            return Err(cx.err(v.span(), key, format!("{x}: allowed finite values >= 0")));
        }
    }
    Ok(())
}
