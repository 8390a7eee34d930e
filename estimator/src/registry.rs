//! The solvers' name table ([`SOLVERS`], over the mechanism of `named`): the name of
//! `--solver`, its aliases and its default-configured constructor, listed once.

use crate::argmin_glue::{ArgminGaussNewton, ArgminLevenbergMarquardt};
use crate::lm::LevenbergMarquardt;
use crate::named::{Entry, Registry, UnknownName};
use crate::solver::{GaussNewton, Solver};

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
