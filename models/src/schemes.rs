//! The paper's calibration schemes over the groups the calibration problem defines
//! (`docs/spec.md` §1, §4): `stepwise` is `[external], [internal]` (optionally repeated),
//! `joint` frees both at once, `internal-only` and `external-only` are single stages. The
//! estimator supplies the mechanism ([`Scheme`]); this module owns the names ([`SCHEMES`]).

use navcal_estimator::{Entry, Registry, Scheme, Stage, UnknownName};

/// The group of the mounting angles.
pub const EXTERNAL: &str = "external";
/// The group of the internal model's parameters.
pub const INTERNAL: &str = "internal";

/// External angles then internal model (the paper), repeated `rounds` times.
pub fn stepwise(rounds: usize) -> Scheme {
    Scheme {
        name: if rounds > 1 {
            format!("stepwise-x{rounds}")
        } else {
            "stepwise".into()
        },
        stages: vec![
            Stage::new("external", &[EXTERNAL]),
            Stage::new("internal", &[INTERNAL]),
        ],
        rounds: rounds.max(1),
    }
}

/// One solve with every parameter of both groups free.
pub fn joint() -> Scheme {
    single("joint", "joint", &[EXTERNAL, INTERNAL])
}

pub fn internal_only() -> Scheme {
    single("internal-only", "internal", &[INTERNAL])
}

pub fn external_only() -> Scheme {
    single("external-only", "external", &[EXTERNAL])
}

fn single(name: &str, stage: &str, free: &[&str]) -> Scheme {
    Scheme {
        name: name.into(),
        stages: vec![Stage::new(stage, free)],
        rounds: 1,
    }
}

/// A constructor of a named scheme.
pub type MakeScheme = fn() -> Scheme;

/// The schemes of `--scheme`.
pub static SCHEMES: Registry<MakeScheme> = Registry::new(
    "scheme",
    &[
        Entry {
            name: "stepwise",
            aliases: &[],
            make: || stepwise(1),
        },
        Entry {
            name: "joint",
            aliases: &[],
            make: joint,
        },
        Entry {
            name: "internal-only",
            aliases: &[],
            make: internal_only,
        },
        Entry {
            name: "external-only",
            aliases: &[],
            make: external_only,
        },
    ],
);

/// The scheme named `name` in [`SCHEMES`].
pub fn by_name(name: &str) -> Result<Scheme, UnknownName> {
    SCHEMES.parse(name).map(|make| make())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scheme_name_parses_to_a_scheme_of_that_name() {
        assert_eq!(
            SCHEMES.names(),
            ["stepwise", "joint", "internal-only", "external-only"]
        );
        for name in SCHEMES.names() {
            assert_eq!(by_name(name).unwrap().name, name);
        }
        let e = by_name("sideways").unwrap_err();
        assert!(e.to_string().contains("(stepwise, joint"), "{e}");
        assert_eq!(stepwise(3).name, "stepwise-x3");
        assert_eq!(stepwise(3).rounds, 3);
    }
}
