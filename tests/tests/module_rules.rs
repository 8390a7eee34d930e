//! Rules inside each crate (docs/architecture.md, issue "One engine, thin front ends"), read
//! from the sources so a new circle or a new long function fails here rather than in a
//! review: the top-level modules of a crate import each other without a circle (`crate::a`
//! naming `crate::b` is an edge a → b; a module's own submodules are part of it), and no
//! non-test function is longer than [`MAX_FUNCTION_LINES`] lines.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The longest a function outside tests may be, signature to closing brace.
const MAX_FUNCTION_LINES: usize = 120;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// Every workspace member's `src/` directory.
fn source_dirs() -> Vec<PathBuf> {
    let root = root();
    let text = std::fs::read_to_string(root.join("Cargo.toml")).expect("Cargo.toml");
    let manifest: toml::Table = text.parse().expect("Cargo.toml parses");
    manifest["workspace"]["members"]
        .as_array()
        .expect("workspace.members")
        .iter()
        .map(|m| root.join(m.as_str().expect("a path")).join("src"))
        .filter(|d| d.is_dir())
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The file's code outside its test module (by this workspace's convention, a
/// `#[cfg(test)]` module closes the file), each line without its `//` comment and with
/// string and character literals emptied, so braces and paths in them do not count.
fn code_lines(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    let mut in_string = false;
    for line in text.lines() {
        if !in_string && line.trim_start().starts_with("#[cfg(test)]") {
            break;
        }
        let (code, still) = strip_literals(line, in_string);
        in_string = still;
        out.push(code);
    }
    out
}

/// One line with its literals emptied and its comment cut; `in_string` says whether the
/// line starts inside a (multi-line) string, the result whether it ends inside one.
fn strip_literals(line: &str, mut in_string: bool) -> (String, bool) {
    let chars: Vec<char> = line.chars().collect();
    let mut code = String::with_capacity(line.len());
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if in_string {
            match c {
                '\\' => i += 1,
                '"' => {
                    in_string = false;
                    code.push('"');
                }
                _ => {}
            }
        } else if c == '"' {
            in_string = true;
            code.push('"');
        } else if c == '/' && chars.get(i + 1) == Some(&'/') {
            break;
        } else if c == '\'' && chars.get(i + 2) == Some(&'\'') {
            // A character literal such as '{' (lifetimes have no closing quote there).
            code.push_str("' '");
            i += 2;
        } else if c == '\'' && chars.get(i + 1) == Some(&'\\') {
            let close = (i + 2..chars.len()).find(|&k| chars[k] == '\'');
            code.push_str("' '");
            i = close.unwrap_or(i);
        } else {
            code.push(c);
        }
        i += 1;
    }
    (code, in_string)
}

/// The top-level module a file of `src` belongs to (None: the crate root).
fn top_module(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).expect("under src");
    let first = rel
        .components()
        .next()?
        .as_os_str()
        .to_string_lossy()
        .to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (!matches!(name.as_str(), "lib" | "main")).then_some(name)
}

/// The top-level modules `crate::…` paths in `code` name: `crate::a::x` and each first
/// segment of `crate::{a::x, b}`.
fn crate_paths(code: &str) -> BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(k) = rest.find("crate::") {
        let before = rest[..k].chars().last();
        rest = &rest[k + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut start = 0;
            for (j, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        out.insert(ident(&group[start..j]));
                        break;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.insert(ident(&group[start..j]));
                        start = j + 1;
                    }
                    _ => {}
                }
            }
        } else {
            out.insert(ident(rest));
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// The strongly connected components with more than one module (Tarjan's algorithm).
fn circles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct Walk<'g> {
        graph: &'g BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        found: Vec<Vec<String>>,
    }
    fn visit<'g>(w: &mut Walk<'g>, v: &'g str) {
        let n = w.index.len();
        w.index.insert(v, n);
        w.low.insert(v, n);
        w.stack.push(v);
        for u in w.graph.get(v).into_iter().flatten() {
            let u = u.as_str();
            if !w.index.contains_key(u) {
                visit(w, u);
                let l = w.low[u].min(w.low[v]);
                w.low.insert(v, l);
            } else if w.stack.contains(&u) {
                let l = w.index[u].min(w.low[v]);
                w.low.insert(v, l);
            }
        }
        if w.low[v] == w.index[v] {
            let mut comp = Vec::new();
            while let Some(u) = w.stack.pop() {
                comp.push(u.to_string());
                if u == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                w.found.push(comp);
            }
        }
    }
    let mut w = Walk {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        found: Vec::new(),
    };
    for v in graph.keys() {
        if !w.index.contains_key(v.as_str()) {
            visit(&mut w, v);
        }
    }
    w.found
}

/// The module graph of one crate: top-level module → the top-level modules it names.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let modules: BTreeSet<String> = files.iter().filter_map(|f| top_module(src, f)).collect();
    for f in &files {
        let Some(me) = top_module(src, f) else {
            continue;
        };
        let named = graph.entry(me.clone()).or_default();
        for line in code_lines(f) {
            for m in crate_paths(&line) {
                if m != me && modules.contains(&m) {
                    named.insert(m);
                }
            }
        }
    }
    graph
}

#[test]
fn no_crate_has_an_import_circle_among_its_modules() {
    let mut all = Vec::new();
    for src in source_dirs() {
        for c in circles(&module_graph(&src)) {
            all.push(format!("{}: {}", src.display(), c.join(" ↔ ")));
        }
    }
    assert!(all.is_empty(), "module circles:\n{}", all.join("\n"));
}

/// Each function of a file's code that is longer than the limit: (name, first line, lines).
fn long_functions(lines: &[String]) -> Vec<(String, usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let Some(name) = fn_name(&lines[i]) else {
            i += 1;
            continue;
        };
        let (mut depth, mut opened, mut j) = (0i64, false, i);
        while j < lines.len() {
            for c in lines[j].chars() {
                match c {
                    '{' => (depth, opened) = (depth + 1, true),
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if (opened && depth <= 0) || (!opened && lines[j].trim_end().ends_with(';')) {
                break;
            }
            j += 1;
        }
        let len = j + 1 - i;
        if opened && len > MAX_FUNCTION_LINES {
            out.push((name, i + 1, len));
        }
        // Nested functions are counted inside their parent only.
        i = if opened { j + 1 } else { i + 1 };
    }
    out
}

/// The name of the function a line starts (`pub(crate) const fn name…`), if it does.
fn fn_name(line: &str) -> Option<String> {
    let mut words = line.split_whitespace().peekable();
    while let Some(w) = words.next() {
        let w = if w.starts_with("pub") { "pub" } else { w };
        match w {
            "pub" | "const" | "async" | "unsafe" | "extern" | "\"C\"" | "\"" => continue,
            "fn" => {
                let name: String = words
                    .next()?
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                return (!name.is_empty()).then_some(name);
            }
            _ => return None,
        }
    }
    None
}

#[test]
fn no_function_outside_tests_is_longer_than_120_lines() {
    let mut all = Vec::new();
    for src in source_dirs() {
        let mut files = Vec::new();
        rust_files(&src, &mut files);
        for f in files {
            for (name, line, len) in long_functions(&code_lines(&f)) {
                all.push(format!("{}:{line}: {name} is {len} lines", f.display()));
            }
        }
    }
    assert!(
        all.is_empty(),
        "{} functions over {MAX_FUNCTION_LINES} lines:\n{}",
        all.len(),
        all.join("\n")
    );
}

#[test]
fn the_rules_see_what_they_look_for() {
    // The scanners themselves, on made-up code.
    let paths =
        crate_paths("use crate::{alpha::X, beta, gamma::{d, e}}; let y = crate::delta::f();");
    let want: BTreeSet<String> = ["alpha", "beta", "gamma", "delta"].map(String::from).into();
    assert_eq!(paths, want);
    assert!(crate_paths("navcal_crate::x; // crate::gone").len() <= 1);
    assert_eq!(
        strip_literals(r#"let s = "{ // crate::no"; // crate::nor"#, false).0,
        "let s = \"\"; "
    );
    let mut body = vec!["pub(crate) fn long(a: u8) -> u8 {".to_string()];
    body.extend((0..MAX_FUNCTION_LINES).map(|_| "    let c = '{';".to_string()));
    body.push("}".to_string());
    body.push("fn short() {}".to_string());
    let lines: Vec<String> = body.iter().map(|l| strip_literals(l, false).0).collect();
    assert_eq!(
        long_functions(&lines),
        vec![("long".to_string(), 1, MAX_FUNCTION_LINES + 2)]
    );
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["c".to_string()]));
    g.insert("c".to_string(), BTreeSet::from(["a".to_string()]));
    g.insert("d".to_string(), BTreeSet::from(["a".to_string()]));
    assert_eq!(
        circles(&g),
        vec![vec!["a".to_string(), "b".into(), "c".into()]]
    );
}
