//! The one driver: native and argmin-run solvers give the same iterates; a solve resumed
//! from a mid-solve checkpoint ends where an uninterrupted one does, bit for bit; every
//! registered solver name parses and every solver kind round-trips through typetag.

mod common;

use common::*;
use navcal_estimator::{
    ArgminGaussNewton, ArgminLevenbergMarquardt, GaussNewton, LevenbergMarquardt, Mask, RobustLoss,
    SliceSource, SolveSummary, Solver, SolverState, StreamingLinearization, LOSSES, SOLVERS,
};

const TRUTH: [f64; 3] = [2.0, 0.7, 0.5];

fn solve(
    s: &dyn Solver,
    x0: &[f64],
    resume: Option<SolverState>,
) -> (SolveSummary, Vec<SolverState>) {
    let p = DecayFit::new();
    let data = DecayFit::data(&TRUTH, 200, 0.02, 21);
    let mut lin = StreamingLinearization::new(&p, SliceSource::with_chunk(&data, 17))
        .with_robust(RobustLoss::Huber { k: 2.0 });
    let mut saved = Vec::new();
    let sum = s
        .solve_resumable(&mut lin, x0, &Mask::all(3), resume, &mut |st| {
            saved.push(st.clone());
            Ok(())
        })
        .unwrap();
    (sum, saved)
}

/// Everything but the solver's name.
fn assert_same(a: &SolveSummary, b: &SolveSummary, tol: f64) {
    assert_eq!(a.termination, b.termination);
    assert_eq!(a.iterations, b.iterations);
    assert_eq!(a.passes, b.passes);
    assert_eq!(a.history.len(), b.history.len());
    let rel = max_rel(&a.x, &b.x, 1e-3);
    assert!(rel <= tol, "x differs by {rel:e}");
    for (u, v) in a.history.iter().zip(&b.history) {
        assert_eq!(u.iteration, v.iteration);
        assert!((u.cost - v.cost).abs() <= tol * u.cost.abs(), "{u:?} {v:?}");
        assert!((u.step - v.step).abs() <= tol * u.step.abs(), "{u:?} {v:?}");
        assert!(
            (u.damping - v.damping).abs() <= tol * u.damping.abs(),
            "{u:?} {v:?}"
        );
    }
    assert!((a.final_cost - b.final_cost).abs() <= tol * a.final_cost.abs());
}

#[test]
fn argmin_adapters_give_the_native_iterates() {
    // A start far enough out that LM rejects trials and GN takes several steps.
    let far = [0.5, 3.0, 0.0];
    let gn = GaussNewton::default();
    let lm = LevenbergMarquardt::default();
    let (native_gn, _) = solve(&gn, &[1.5, 1.0, 0.2], None);
    let (argmin_gn, _) = solve(&ArgminGaussNewton(gn.clone()), &[1.5, 1.0, 0.2], None);
    assert!(native_gn.iterations >= 3, "{}", native_gn.iterations);
    assert_same(&native_gn, &argmin_gn, 1e-12);
    let (native_lm, _) = solve(&lm, &far, None);
    let (argmin_lm, _) = solve(&ArgminLevenbergMarquardt(lm.clone()), &far, None);
    assert!(
        native_lm.history.iter().any(|h| h.damping > 1e-3),
        "no rejected trial"
    );
    assert_same(&native_lm, &argmin_lm, 1e-12);
    assert_eq!(argmin_lm.solver, "argmin-levenberg-marquardt");
}

#[test]
fn every_solver_resumes_from_a_mid_solve_checkpoint_bit_for_bit() {
    let far = [0.5, 3.0, 0.0];
    // Every registered solver, so a new table entry is covered without editing this test.
    let solvers: Vec<Box<dyn Solver>> = SOLVERS.entries().iter().map(|e| (e.make)()).collect();
    assert!(solvers.len() >= 4, "the four built-in solvers at least");
    for s in &solvers {
        let (whole, saved) = solve(s.as_ref(), &far, None);
        assert!(
            saved.len() >= 2,
            "{}: {} checkpoints",
            s.name(),
            saved.len()
        );
        let mid = saved[saved.len() / 2].clone();
        // Through JSON, as a checkpoint file would.
        let mid: SolverState = serde_json::from_str(&serde_json::to_string(&mid).unwrap()).unwrap();
        let (resumed, _) = solve(s.as_ref(), &far, Some(mid));
        assert_same(&whole, &resumed, 0.0);
        assert_eq!(whole.x, resumed.x, "{}", s.name());
        assert_eq!(whole.history, resumed.history, "{}", s.name());
    }
}

#[test]
fn every_registered_solver_name_parses_and_round_trips_through_typetag() {
    assert_eq!(
        SOLVERS.names(),
        ["gauss-newton", "lm", "argmin-gauss-newton", "argmin-lm"]
    );
    for entry in SOLVERS.entries() {
        let made = (entry.make)();
        for name in std::iter::once(entry.name).chain(entry.aliases.iter().copied()) {
            let s = (SOLVERS.parse(name).unwrap())();
            assert_eq!(s.name(), made.name(), "{name}");
        }
        // The report name is one of the spellings.
        assert!(
            entry.name == made.name() || entry.aliases.contains(&made.name().as_str()),
            "{}",
            made.name()
        );
        let json = serde_json::to_string(&made).unwrap();
        let back: Box<dyn Solver> = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
        let text = toml::to_string(&made).unwrap();
        let back: Box<dyn Solver> = toml::from_str(&text).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json, "{text}");
        // The typetag kind is an alias.
        let kind: serde_json::Value = serde_json::from_str(&json).unwrap();
        let kind = kind["kind"].as_str().unwrap().to_string();
        assert!(entry.aliases.contains(&kind.as_str()), "{kind}");
    }
    let e = SOLVERS.parse("newton").unwrap_err().to_string();
    assert_eq!(
        e,
        "unknown solver `newton` (gauss-newton, lm, argmin-gauss-newton, argmin-lm)"
    );
}

#[test]
fn every_loss_name_parses_to_a_loss_of_that_name() {
    assert_eq!(LOSSES.names(), ["none", "huber", "cauchy", "clip"]);
    for name in LOSSES.names() {
        let l = RobustLoss::by_name(name, 3.0).unwrap();
        assert_eq!(l.name(), name);
        if name != "none" {
            assert_eq!(l.k(), 3.0);
        }
    }
    assert!(RobustLoss::by_name("tukey", 3.0)
        .unwrap_err()
        .to_string()
        .contains("(none, huber, cauchy, clip)"));
}
