//! `--param` values as Python values: `3` is an int, `0.5` a float, `true`/`false` a bool,
//! `none` is None, `[1, 2.5, x]` a list, `'text'` or `"text"` a string, anything else a string.

/// A parameter value on its way to Python.
#[derive(Clone, Debug, PartialEq)]
pub enum PyValue {
    /// `none`, `None` or `null`: Python's `None`.
    None,
    /// `true`/`True` or `false`/`False`.
    Bool(bool),
    /// Anything `i64` parses (`3`, `-4`); larger integers are read as floats.
    Int(i64),
    /// Digits, signs, `.` and exponents only (`0.5`, `1e-3`); `inf` and `nan` stay strings.
    Float(f64),
    /// A quoted value without its quotes, or any other text as it stands (trimmed).
    Str(String),
    /// `[a, b, ...]`: the items split at top-level commas, each parsed the same way.
    List(Vec<PyValue>),
}

/// Split `a, [b, c], d` at top-level commas.
fn split_top(s: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let (mut depth, mut start, mut quote) = (0i32, 0usize, None::<char>);
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '\'' | '"') => quote = Some(c),
            (None, '[') => depth += 1,
            (None, ']') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&s[start..]);
    out
}

/// Parse one `--param` value.
pub fn parse_value(raw: &str) -> PyValue {
    let s = raw.trim();
    match s {
        "true" | "True" => return PyValue::Bool(true),
        "false" | "False" => return PyValue::Bool(false),
        "none" | "None" | "null" => return PyValue::None,
        _ => {}
    }
    if let Ok(v) = s.parse::<i64>() {
        return PyValue::Int(v);
    }
    let numeric = s.chars().all(|c| c.is_ascii_digit() || "+-.eE".contains(c))
        && s.chars().any(|c| c.is_ascii_digit());
    if numeric {
        if let Ok(v) = s.parse::<f64>() {
            return PyValue::Float(v);
        }
    }
    if s.len() >= 2 && s.starts_with('[') && s.ends_with(']') {
        let inner = s[1..s.len() - 1].trim();
        if inner.is_empty() {
            return PyValue::List(Vec::new());
        }
        return PyValue::List(split_top(inner).into_iter().map(parse_value).collect());
    }
    for q in ['\'', '"'] {
        if s.len() >= 2 && s.starts_with(q) && s.ends_with(q) {
            return PyValue::Str(s[1..s.len() - 1].to_string());
        }
    }
    PyValue::Str(s.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use PyValue::*;

    #[test]
    fn parses_scalars() {
        assert_eq!(parse_value("3"), Int(3));
        assert_eq!(parse_value("-4"), Int(-4));
        assert_eq!(parse_value("0.5"), Float(0.5));
        assert_eq!(parse_value("1e-3"), Float(1e-3));
        assert_eq!(parse_value("true"), Bool(true));
        assert_eq!(parse_value("False"), Bool(false));
        assert_eq!(parse_value("None"), None);
        assert_eq!(
            parse_value("ContinuousAction"),
            Str("ContinuousAction".into())
        );
        assert_eq!(parse_value("'3'"), Str("3".into()));
        // Words Rust would read as floats stay strings.
        assert_eq!(parse_value("inf"), Str("inf".into()));
        assert_eq!(parse_value("nan"), Str("nan".into()));
    }

    #[test]
    fn parses_lists() {
        assert_eq!(parse_value("[]"), List(vec![]));
        assert_eq!(parse_value("[20, 30]"), List(vec![Int(20), Int(30)]));
        assert_eq!(
            parse_value("[x, [1, 2.5], 'a,b']"),
            List(vec![
                Str("x".into()),
                List(vec![Int(1), Float(2.5)]),
                Str("a,b".into())
            ])
        );
    }
}
