//! SPICE text kernels (the kernel-pool assignments of NAIF's "Kernel Required Reading"):
//! reading `\begindata` … `\begintext` blocks of `NAME = value`, `NAME = ( v1 v2 … )` and
//! `NAME += …`, numbers (exponent `E` or `D`) or quoted strings (`''` a quote), and writing
//! them with lines well under SPICE's 132-character limit and 17 significant digits.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::InteropError;

/// One kernel-pool value.
#[derive(Clone, Debug, PartialEq)]
pub enum PoolValue {
    Number(f64),
    Text(String),
}

/// Where a variable was assigned: file and 1-based line.
#[derive(Clone, Debug, PartialEq)]
pub struct Origin {
    pub path: std::path::PathBuf,
    pub line: usize,
}

/// The kernel pool of the files read so far.
#[derive(Clone, Debug, Default)]
pub struct Pool {
    pub vars: BTreeMap<String, (Vec<PoolValue>, Origin)>,
}

impl Pool {
    /// Adds the assignments of the text kernel `text` (named `path` in errors).
    pub fn load(&mut self, text: &str, path: &Path) -> Result<(), InteropError> {
        let mut in_data = false;
        let mut pending: Option<(String, bool, Vec<PoolValue>, usize, bool)> = None;
        for (i, raw) in text.lines().enumerate() {
            let line_no = i + 1;
            let line = raw.trim();
            if line == "\\begindata" {
                in_data = true;
                continue;
            }
            if line == "\\begintext" {
                in_data = false;
                continue;
            }
            if !in_data || line.is_empty() {
                continue;
            }
            let bad = |m: String| InteropError::input(path, format!("line {line_no}: {m}"));
            let rest = if let Some(p) = pending.as_mut() {
                let (done, more) = parse_values(line).map_err(bad)?;
                p.2.extend(more);
                p.4 = !done;
                None
            } else {
                let (lhs, rhs, append) = if let Some(p) = line.find("+=") {
                    (&line[..p], &line[p + 2..], true)
                } else if let Some(p) = line.find('=') {
                    (&line[..p], &line[p + 1..], false)
                } else {
                    return Err(bad(format!("expected `NAME = value`, found {line:?}")));
                };
                Some((lhs.trim().to_string(), rhs.trim().to_string(), append))
            };
            if let Some((name, rhs, append)) = rest {
                if name.is_empty() || name.contains(char::is_whitespace) {
                    return Err(bad(format!("bad variable name {name:?}")));
                }
                let (done, vals) = if let Some(body) = rhs.strip_prefix('(') {
                    parse_values(body).map_err(bad)?
                } else {
                    let (_, v) = parse_values(&format!("{rhs} )")).map_err(bad)?;
                    (true, v)
                };
                pending = Some((name, append, vals, line_no, !done));
            }
            if let Some((_, _, _, _, false)) = &pending {
                let (name, append, vals, start, _) = pending.take().unwrap();
                let origin = Origin {
                    path: path.to_path_buf(),
                    line: start,
                };
                match (append, self.vars.get_mut(&name)) {
                    (true, Some((old, _))) => old.extend(vals),
                    _ => {
                        self.vars.insert(name, (vals, origin));
                    }
                }
            }
        }
        if let Some((name, _, _, start, _)) = pending {
            return Err(InteropError::input(
                path,
                format!("line {start}: the value list of `{name}` is never closed with `)`"),
            ));
        }
        Ok(())
    }

    pub fn get(&self, name: &str) -> Option<&(Vec<PoolValue>, Origin)> {
        self.vars.get(name)
    }

    /// The numbers of a variable; an error names it when it is absent (`needed_for` says why
    /// navcal wants it), holds strings, or has another count than `count` (when given).
    pub fn numbers(
        &self,
        name: &str,
        count: Option<usize>,
        needed_for: &str,
        files: &Path,
    ) -> Result<Vec<f64>, InteropError> {
        let (vals, origin) = self
            .get(name)
            .ok_or_else(|| InteropError::missing(files, name, needed_for))?;
        let nums: Option<Vec<f64>> = vals
            .iter()
            .map(|v| match v {
                PoolValue::Number(x) => Some(*x),
                PoolValue::Text(_) => None,
            })
            .collect();
        let nums = nums.ok_or_else(|| {
            InteropError::input(
                &origin.path,
                format!("line {}: `{name}` must hold numbers", origin.line),
            )
        })?;
        if let Some(n) = count {
            if nums.len() != n {
                return Err(InteropError::input(
                    &origin.path,
                    format!(
                        "line {}: `{name}` has {} values, navcal needs {n} ({needed_for})",
                        origin.line,
                        nums.len()
                    ),
                ));
            }
        }
        Ok(nums)
    }

    /// The string of a variable, `None` when absent.
    pub fn text(&self, name: &str) -> Option<String> {
        match self.get(name)?.0.first()? {
            PoolValue::Text(t) => Some(t.clone()),
            PoolValue::Number(_) => None,
        }
    }

    /// The first number of a variable, `None` when absent or not a number.
    pub fn number(&self, name: &str) -> Option<f64> {
        match self.get(name)?.0.first()? {
            PoolValue::Number(x) => Some(*x),
            PoolValue::Text(_) => None,
        }
    }
}

/// Values up to an optional closing `)`; returns whether it was closed.
fn parse_values(s: &str) -> Result<(bool, Vec<PoolValue>), String> {
    let mut out = Vec::new();
    let mut chars = s.chars().peekable();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace() || *c == ',') {
            chars.next();
        }
        match chars.peek() {
            None => return Ok((false, out)),
            Some(')') => {
                chars.next();
                let tail: String = chars.collect();
                if !tail.trim().is_empty() {
                    return Err(format!("unexpected {:?} after `)`", tail.trim()));
                }
                return Ok((true, out));
            }
            Some('\'') => {
                chars.next();
                let mut t = String::new();
                loop {
                    match chars.next() {
                        Some('\'') if chars.peek() == Some(&'\'') => {
                            chars.next();
                            t.push('\'');
                        }
                        Some('\'') => break,
                        Some(c) => t.push(c),
                        None => return Err("a string is not closed with `'`".into()),
                    }
                }
                out.push(PoolValue::Text(t));
            }
            Some('@') => return Err("time values (@…) are not supported".into()),
            Some(_) => {
                let mut tok = String::new();
                while chars
                    .peek()
                    .is_some_and(|c| !(c.is_whitespace() || *c == ',' || *c == ')'))
                {
                    tok.push(chars.next().unwrap());
                }
                let v: f64 = tok
                    .replace(['D', 'd'], "E")
                    .parse()
                    .map_err(|_| format!("{tok:?} is not a number"))?;
                out.push(PoolValue::Number(v));
            }
        }
    }
}

/// A number as written into a kernel: 17 significant digits, exponent `E`.
pub fn num(x: f64) -> String {
    format!("{x:.16E}")
}

/// `NAME = ( v1 … )` with at most three values a line.
pub fn assign_numbers(name: &str, values: &[f64]) -> String {
    if values.len() == 1 {
        return format!("{name} = ( {} )\n", num(values[0]));
    }
    let pad = " ".repeat(name.len() + 5);
    let lines: Vec<String> = values
        .chunks(3)
        .map(|c| c.iter().map(|&v| num(v)).collect::<Vec<_>>().join("  "))
        .collect();
    format!("{name} = ( {} )\n", lines.join(&format!("\n{pad}")))
}

/// `NAME = 'text'`.
pub fn assign_text(name: &str, text: &str) -> String {
    format!("{name} = '{}'\n", text.replace('\'', "''"))
}

/// `NAME = integer`.
pub fn assign_int(name: &str, v: i64) -> String {
    format!("{name} = {v}\n")
}
