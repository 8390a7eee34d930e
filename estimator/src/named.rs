//! Name tables as a mechanism: each kind of component is listed once, with the name a user
//! types, its aliases and its constructor, so parsers, help text and clap value lists all
//! come from one place. The tables themselves live with their kinds (solvers in `registry`,
//! robust losses in `robust`, the calibration schemes in navcal-models).

use thiserror::Error;

/// A name no entry of a table carries.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown {kind} `{name}` ({})", valid.join(", "))]
pub struct UnknownName {
    pub kind: &'static str,
    pub name: String,
    pub valid: Vec<&'static str>,
}

/// One entry: the name users type, other spellings that mean it, and what it makes.
#[derive(Debug)]
pub struct Entry<F: 'static> {
    pub name: &'static str,
    pub aliases: &'static [&'static str],
    pub make: F,
}

/// A table of named constructors of one kind.
#[derive(Debug)]
pub struct Registry<F: 'static> {
    kind: &'static str,
    entries: &'static [Entry<F>],
}

impl<F: Copy + 'static> Registry<F> {
    pub const fn new(kind: &'static str, entries: &'static [Entry<F>]) -> Self {
        Self { kind, entries }
    }

    /// The entry whose name or alias is `name`.
    pub fn entry(&self, name: &str) -> Result<&'static Entry<F>, UnknownName> {
        self.entries
            .iter()
            .find(|e| e.name == name || e.aliases.contains(&name))
            .ok_or_else(|| UnknownName {
                kind: self.kind,
                name: name.to_string(),
                valid: self.names(),
            })
    }

    /// The constructor named `name`.
    pub fn parse(&self, name: &str) -> Result<F, UnknownName> {
        self.entry(name).map(|e| e.make)
    }

    /// The primary names, in table order (aliases are accepted but not listed).
    pub fn names(&self) -> Vec<&'static str> {
        self.entries.iter().map(|e| e.name).collect()
    }

    pub fn entries(&self) -> &'static [Entry<F>] {
        self.entries
    }
}
