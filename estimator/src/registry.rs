//! Name tables: each kind of component (solver here, robust loss in `robust`, the
//! calibration schemes in navcal-models) is listed once, with the name a user types, its
//! aliases and its constructor, so parsers, help text and clap value lists all come from
//! one place.

use thiserror::Error;

use crate::argmin_glue::{ArgminGaussNewton, ArgminLevenbergMarquardt};
use crate::lm::LevenbergMarquardt;
use crate::solver::{GaussNewton, Solver};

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

/// A constructor of a default-configured solver.
pub type MakeSolver = fn() -> Box<dyn Solver>;

/// Every solver: the name of `--solver`, then its typetag `kind` and report name as
/// aliases.
pub static SOLVERS: Registry<MakeSolver> = Registry::new(
    "solver",
    &[
        Entry {
            name: "gauss-newton",
            aliases: &["gauss_newton"],
            make: || Box::new(GaussNewton::default()),
        },
        Entry {
            name: "lm",
            aliases: &["levenberg_marquardt", "levenberg-marquardt"],
            make: || Box::new(LevenbergMarquardt::default()),
        },
        Entry {
            name: "argmin-gauss-newton",
            aliases: &["argmin_gauss_newton"],
            make: || Box::new(ArgminGaussNewton::default()),
        },
        Entry {
            name: "argmin-lm",
            aliases: &["argmin_lm", "argmin-levenberg-marquardt"],
            make: || Box::new(ArgminLevenbergMarquardt::default()),
        },
    ],
);

/// The default-configured solver of a name in [`SOLVERS`].
pub fn solver_by_name(name: &str) -> Result<Box<dyn Solver>, UnknownName> {
    SOLVERS.parse(name).map(|make| make())
}
