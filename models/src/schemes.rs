//! The paper's calibration schemes over the groups the calibration problem defines
//! (`docs/spec.md` §1, §4): `stepwise` is `[external], [internal]` (optionally repeated),
//! `joint` frees both at once, `internal-only` and `external-only` are single stages. The
//! estimator supplies the mechanism ([`Scheme`]); this module owns the names ([`SCHEMES`]).

use navcal_estimator::{Entry, Mask, Parameter, Registry, Scheme, Stage, UnknownName};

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

/// The most alternations `stepwise-xN` takes.
pub const MAX_ROUNDS: usize = 100;

/// The scheme named `name` in [`SCHEMES`], or `stepwise-xN`: the stepwise stages
/// alternated 1 ≤ N ≤ [`MAX_ROUNDS`] times ([`stepwise`]).
pub fn by_name(name: &str) -> Result<Scheme, UnknownName> {
    let rounds = name
        .strip_prefix("stepwise-x")
        .and_then(|n| n.parse::<usize>().ok())
        // At most 100 alternations: each is two solves over the data, and the alternation
        // converges in a few (a typo of 10¹² rounds ran silently).
        .filter(|&r| (1..=MAX_ROUNDS).contains(&r));
    if let Some(r) = rounds {
        return Ok(stepwise(r));
    }
    SCHEMES.parse(name).map(|make| make()).map_err(|mut e| {
        e.valid.push("stepwise-xN (N from 1 to 100)");
        e
    })
}

/// `base` with every stage's groups expanded to parameter names, minus `fixed`, plus
/// `freed` in the stages that free the internal model (`internal` or `all`); the name says
/// what changed. Unchanged when both lists are empty. An unknown name is an error listing
/// the problem's names; so is a stage left with nothing free.
pub fn with_fixed_and_freed(
    base: Scheme,
    params: &[Parameter],
    fixed: &[String],
    freed: &[String],
) -> Result<Scheme, String> {
    if fixed.is_empty() && freed.is_empty() {
        return Ok(base);
    }
    if let Some(bad) = fixed
        .iter()
        .chain(freed)
        .find(|n| !params.iter().any(|p| &p.name == *n))
    {
        let names: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
        return Err(format!(
            "`{bad}` is not a parameter of this model (its parameters: {})",
            names.join(", ")
        ));
    }
    let mut stages = Vec::new();
    for st in &base.stages {
        let mut selectors = st.free.clone();
        if st.free.iter().any(|g| g == INTERNAL || g == "all") {
            selectors.extend(freed.iter().cloned());
        }
        let mask = Mask::from_selectors(params, &selectors).map_err(|e| e.to_string())?;
        let free: Vec<String> = mask
            .free_indices()
            .into_iter()
            .map(|i| params[i].name.clone())
            .filter(|n| !fixed.contains(n))
            .collect();
        if free.is_empty() {
            return Err(format!("stage `{}` has no free parameter left", st.name));
        }
        stages.push(Stage {
            name: st.name.clone(),
            free,
            solver: None,
        });
    }
    let mut name = base.name.clone();
    if !fixed.is_empty() {
        name.push_str(&format!(" (fixed: {})", fixed.join(", ")));
    }
    if !freed.is_empty() {
        name.push_str(&format!(" (also free: {})", freed.join(", ")));
    }
    Ok(Scheme {
        name,
        stages,
        rounds: base.rounds,
    })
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
