//! The modules' imports go one way: in every crate of the workspace, among the children of any
//! module (the top-level modules of a crate, the files of a folder), no two import each other,
//! directly or around a circle. Read from the `crate::` / `super::` / `self::` paths of the
//! sources (comments left out), so a new circle fails here, naming it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The source folders of the workspace's crates (and of the bindings' crate).
const CRATES: &[&str] = &[
    "src",
    "baselines/src",
    "envs/api/src",
    "envs/mpe/src",
    "envs/driving/src",
    "envs/python/src",
    "bindings/python/src",
];

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a source file: `lib.rs`/`main.rs` -> `[]`, `a.rs` and `a/mod.rs` ->
/// `[a]`, `a/b.rs` -> `[a, b]`.
fn module_of(root: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(root).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if !matches!(stem, "mod" | "lib" | "main") {
        parts.push(stem.to_string());
    }
    parts
}

/// The source without comments (line comments, doc comments, block comments).
fn code(text: &str) -> String {
    let mut out = String::new();
    let mut chars = text.chars().peekable();
    let (mut in_str, mut depth) = (false, 0usize);
    while let Some(c) = chars.next() {
        if depth > 0 {
            if c == '*' && chars.peek() == Some(&'/') {
                chars.next();
                depth -= 1;
            } else if c == '/' && chars.peek() == Some(&'*') {
                chars.next();
                depth += 1;
            }
            continue;
        }
        if in_str {
            out.push(c);
            if c == '\\' {
                if let Some(n) = chars.next() {
                    out.push(n);
                }
            } else if c == '"' {
                in_str = false;
            }
            continue;
        }
        match c {
            '"' => {
                in_str = true;
                out.push(c);
            }
            '/' if chars.peek() == Some(&'/') => {
                for n in chars.by_ref() {
                    if n == '\n' {
                        out.push('\n');
                        break;
                    }
                }
            }
            '/' if chars.peek() == Some(&'*') => {
                chars.next();
                depth = 1;
            }
            _ => out.push(c),
        }
    }
    out
}

fn ident(s: &[char], mut i: usize) -> (String, usize) {
    let start = i;
    while i < s.len() && (s[i].is_alphanumeric() || s[i] == '_') {
        i += 1;
    }
    (s[start..i].iter().collect(), i)
}

/// The paths of a `use`-style tree at `s[i..]` (after `crate::` etc.), each a list of
/// segments appended to `prefix`.
fn tree(s: &[char], mut i: usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) -> usize {
    let mut path = prefix;
    loop {
        if i < s.len() && s[i] == '{' {
            i += 1;
            loop {
                while i < s.len() && (s[i].is_whitespace() || s[i] == ',') {
                    i += 1;
                }
                if i >= s.len() || s[i] == '}' {
                    return i + 1;
                }
                i = tree(s, i, path.clone(), out);
            }
        }
        let (id, j) = ident(s, i);
        if id.is_empty() {
            out.push(path);
            return j;
        }
        path.push(id);
        i = j;
        if s.get(i) == Some(&':') && s.get(i + 1) == Some(&':') {
            i += 2;
        } else {
            out.push(path);
            return i;
        }
    }
}

/// Every module path `code` refers to from module `here` (absolute, from the crate root; the
/// last segments may be items).
fn references(code: &str, here: &[String]) -> Vec<Vec<String>> {
    let s: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let boundary =
            i == 0 || !(s[i - 1].is_alphanumeric() || s[i - 1] == '_' || s[i - 1] == ':');
        let rest: String = s[i..s.len().min(i + 7)].iter().collect();
        if boundary
            && (rest.starts_with("crate::")
                || rest.starts_with("super::")
                || rest.starts_with("self::"))
        {
            // The module the path starts from.
            let mut base: Vec<String> = here.to_vec();
            let mut j = i;
            if rest.starts_with("crate::") {
                base.clear();
                j += 7;
            } else if rest.starts_with("self::") {
                j += 6;
            } else {
                // `super` of module `a::b` (`a/b.rs` or `a/b/mod.rs`) is `a`.
                while s[j..].iter().take(7).collect::<String>() == "super::" {
                    base.pop();
                    j += 7;
                }
            }
            let mut paths = Vec::new();
            i = tree(&s, j, base, &mut paths);
            out.extend(paths);
        } else {
            i += 1;
        }
    }
    out
}

/// The circles among the children of each module: for every parent, its children's import
/// graph, and the strongly connected components of more than one child.
fn circles(root: &Path) -> Vec<String> {
    let mut files = Vec::new();
    rs_files(root, &mut files);
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(root, f)).collect();
    // parent -> child -> children it imports.
    let mut graph: BTreeMap<Vec<String>, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for f in &files {
        let here = module_of(root, f);
        let text = std::fs::read_to_string(f).unwrap();
        for target in references(&code(&text), &here) {
            let common = here.iter().zip(&target).take_while(|(a, b)| a == b).count();
            if common >= here.len() || common >= target.len() {
                continue; // a module and its own descendants or ancestors
            }
            let parent = here[..common].to_vec();
            let (from, to) = (&here[common], &target[common]);
            let mut to_mod = parent.clone();
            to_mod.push(to.clone());
            if !modules.contains(&to_mod) {
                continue; // an item of the parent (a re-export), not a sibling module
            }
            graph
                .entry(parent)
                .or_default()
                .entry(from.clone())
                .or_default()
                .insert(to.clone());
        }
    }
    let mut found = Vec::new();
    for (parent, g) in &graph {
        for scc in components(g) {
            if scc.len() > 1 {
                found.push(format!(
                    "{}: {}::{{{}}}",
                    root.display(),
                    if parent.is_empty() {
                        "crate".to_string()
                    } else {
                        format!("crate::{}", parent.join("::"))
                    },
                    scc.join(", ")
                ));
            }
        }
    }
    found
}

/// Tarjan's strongly connected components.
fn components(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<String, usize>,
        low: BTreeMap<String, usize>,
        stack: Vec<String>,
        on: BTreeSet<String>,
        out: Vec<Vec<String>>,
    }
    fn visit(t: &mut T, v: &str) {
        let i = t.index.len();
        t.index.insert(v.to_string(), i);
        t.low.insert(v.to_string(), i);
        t.stack.push(v.to_string());
        t.on.insert(v.to_string());
        let next: Vec<String> =
            t.g.get(v)
                .map(|s| s.iter().cloned().collect())
                .unwrap_or_default();
        for w in next {
            if !t.index.contains_key(&w) {
                visit(t, &w);
                let lw = t.low[&w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(&w) {
                let iw = t.index[&w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut scc = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(&w);
                let done = w == v;
                scc.push(w);
                if done {
                    break;
                }
            }
            scc.sort();
            t.out.push(scc);
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out
}

#[test]
fn no_module_imports_a_sibling_that_imports_it_back() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let found: Vec<String> = CRATES.iter().flat_map(|c| circles(&root.join(c))).collect();
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
}

/// The checker finds a circle where there is one, in a brace group too, and not in comments.
#[test]
fn the_checker_sees_circles() {
    let dir = std::env::temp_dir().join(format!("eftb-layering-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("a")).unwrap();
    std::fs::write(dir.join("lib.rs"), "mod a;\nmod b;\n// use crate::c;\n").unwrap();
    std::fs::write(
        dir.join("a/mod.rs"),
        "mod x;\nmod y;\nuse crate::b::Thing;\n",
    )
    .unwrap();
    std::fs::write(dir.join("a/x.rs"), "use super::{y::Y, z};\n").unwrap();
    std::fs::write(dir.join("a/y.rs"), "fn f() { super::x::g() }\n").unwrap();
    std::fs::write(dir.join("b.rs"), "/// [`crate::a`]\nfn h() {}\n").unwrap();
    std::fs::write(dir.join("c.rs"), "use crate::b;\n").unwrap();
    let found = circles(&dir);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].ends_with("crate::a::{x, y}"), "{found:?}");
    std::fs::write(dir.join("b.rs"), "use crate::a::{self, x};\n").unwrap();
    let found = circles(&dir);
    assert_eq!(found.len(), 2, "a <-> b now too: {found:?}");
}
