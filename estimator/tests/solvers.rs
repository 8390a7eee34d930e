//! Solvers: GN, LM and the argmin routes agree; a rank-deficient problem fails naming the
//! parameters; the formal covariance is σ0² N⁻¹ and covers the truth; solvers and schemes
//! round-trip through JSON and TOML.
#![allow(clippy::needless_range_loop)] // index loops read as the formulas they check

#[path = "common/argmin_native.rs"]
mod argmin_native;
mod common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{Error as ArgminError, State, KV};
use argmin_native::ArgminNativeGaussNewton;
use common::*;
use navcal_estimator::{
    run_argmin, ArgminGaussNewton, ArgminLevenbergMarquardt, Diagnostics, EstimationError,
    GaussNewton, LevenbergMarquardt, Linearization, Mask, ParallelSliceLinearization, Scheme,
    SliceSource, Solver, Stage, StreamState, StreamingLinearization, Termination,
};

const TRUTH: [f64; 3] = [2.0, 0.7, 0.5];

fn solvers() -> Vec<Box<dyn Solver>> {
    vec![
        Box::new(GaussNewton {
            max_iterations: 50,
            step_tolerance: 1e-12,
            cost_tolerance: 0.0,
        }),
        Box::new(LevenbergMarquardt {
            step_tolerance: 1e-12,
            ..Default::default()
        }),
        Box::new(ArgminGaussNewton(GaussNewton {
            max_iterations: 50,
            step_tolerance: 1e-12,
            cost_tolerance: 0.0,
        })),
        Box::new(ArgminLevenbergMarquardt(LevenbergMarquardt {
            step_tolerance: 1e-12,
            ..Default::default()
        })),
    ]
}

#[test]
fn test_problems_have_correct_jacobians() {
    let p = DecayFit::new();
    check_jacobian(
        &p,
        &[1.7, 0.9, 0.3],
        &DecayFit::data(&TRUTH, 20, 0.01, 1),
        1e-7,
    );
    let r = RotationFit::new();
    check_jacobian(
        &r,
        &[0.3, -0.2, 1.1],
        &RotationFit::data(&[0.3, -0.2, 1.1], 10, 0.3, 1e-4, 2),
        1e-7,
    );
    let g = GroupedExplicit::new(3);
    let gd = GroupedDecay::data(&[2.0, 0.7], 3, 5, 0.01, 3);
    check_jacobian(&g, &[1.9, 0.6, 0.1, -0.2, 0.3], &gd, 1e-7);
}

#[test]
fn all_solvers_agree_on_a_well_conditioned_problem() {
    let p = DecayFit::new();
    let data = DecayFit::data(&TRUTH, 400, 0.02, 11);
    let x0 = [1.5, 1.0, 0.2];
    let mask = Mask::all(3);
    let mut results = Vec::new();
    for s in solvers() {
        let mut lin = StreamingLinearization::new(&p, SliceSource::with_chunk(&data, 37));
        let sum = s.solve(&mut lin, &x0, &mask).unwrap();
        assert!(
            sum.termination.is_converged(),
            "{}: {:?}",
            s.name(),
            sum.termination
        );
        assert!(sum.diagnostics.is_some());
        results.push((s.name(), sum));
    }
    let native = ArgminNativeGaussNewton {
        max_iterations: 100,
        cost_tolerance: 1e-15,
        gamma: 1.0,
    }
    .solve_slice(&p, &data, &x0, &mask)
    .unwrap();
    assert!(
        native.termination.is_converged(),
        "{:?}",
        native.termination
    );
    results.push(("argmin-native".into(), native));
    // The same problem in parallel.
    let mut par = ParallelSliceLinearization::new(&p, &data, 2).unwrap();
    let sum = GaussNewton {
        max_iterations: 50,
        step_tolerance: 1e-12,
        cost_tolerance: 0.0,
    }
    .solve(&mut par, &x0, &mask)
    .unwrap();
    results.push(("parallel-gn".into(), sum));

    let reference = results[0].1.x.clone();
    for (name, s) in &results {
        let rel = max_rel(&s.x, &reference, 1e-3);
        println!(
            "{name:>28}: x = {:?}, iterations {}, passes {}, rel diff {rel:.2e}",
            s.x, s.iterations, s.passes
        );
        assert!(rel < 1e-9, "{name} differs from gauss-newton by {rel:.3e}");
        // and from the truth by a few formal sigma
        let d = s.diagnostics.as_ref().unwrap();
        for i in 0..3 {
            assert!(
                (s.x[i] - TRUTH[i]).abs() < 4.0 * d.std_dev[i],
                "{name}: {i}"
            );
        }
    }
}

#[test]
fn lm_converges_from_a_start_where_gauss_newton_does_not() {
    let p = DecayFit::new();
    let data = DecayFit::data(&TRUTH, 200, 0.01, 12);
    let far = [0.1, 6.0, -1.0];
    let mask = Mask::all(3);
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let lm = LevenbergMarquardt::default()
        .solve(&mut lin, &far, &mask)
        .unwrap();
    assert!(lm.termination.is_converged(), "{:?}", lm.termination);
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let reference = GaussNewton::default()
        .solve(&mut lin, &[1.9, 0.7, 0.5], &mask)
        .unwrap();
    assert!(
        max_rel(&lm.x, &reference.x, 1e-3) < 1e-9,
        "{:?} vs {:?}",
        lm.x,
        reference.x
    );
    // It took rejected steps on the way (damping went up at least once).
    assert!(lm.history.windows(2).any(|w| w[1].damping > w[0].damping));
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let gn = GaussNewton::default().solve(&mut lin, &far, &mask).unwrap();
    let gn_ok = gn.termination.is_converged() && max_rel(&gn.x, &reference.x, 1e-3) < 1e-6;
    assert!(
        !gn_ok,
        "expected plain Gauss-Newton to fail from {far:?}: {:?}",
        gn.termination
    );
    // argmin LM takes the same path.
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let alm = ArgminLevenbergMarquardt::default()
        .solve(&mut lin, &far, &mask)
        .unwrap();
    assert!(alm.termination.is_converged());
    assert!(max_rel(&alm.x, &lm.x, 1e-3) < 1e-12);
    assert_eq!(alm.history.len(), lm.history.len());
}

#[test]
fn lm_recovers_from_a_singular_start() {
    // With amplitude 0 the rate has no effect: N is singular at the start. Gauss-Newton
    // cannot take a step; LM's damping moves the amplitude first, then the rate.
    let p = DecayFit::new();
    let data = DecayFit::data(&TRUTH, 200, 0.01, 16);
    let start = [0.0, 1.0, 0.0];
    let mask = Mask::all(3);
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let gn = GaussNewton::default()
        .solve(&mut lin, &start, &mask)
        .unwrap();
    match &gn.termination {
        Termination::Failed { reason } => assert!(reason.contains("rate"), "{reason}"),
        other => panic!("expected Gauss-Newton to fail, got {other:?}"),
    }
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let reference = GaussNewton::default()
        .solve(&mut lin, &[1.9, 0.7, 0.5], &mask)
        .unwrap();
    for s in [
        Box::new(LevenbergMarquardt::default()) as Box<dyn Solver>,
        Box::new(ArgminLevenbergMarquardt::default()),
    ] {
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
        let lm = s.solve(&mut lin, &start, &mask).unwrap();
        assert!(
            lm.termination.is_converged(),
            "{}: {:?}",
            s.name(),
            lm.termination
        );
        assert!(max_rel(&lm.x, &reference.x, 1e-3) < 1e-9, "{:?}", lm.x);
    }
}

#[test]
fn rank_deficient_problem_fails_naming_the_parameters() {
    let p = DegenerateLine::new();
    let data: Vec<(f64, f64)> = (0..50)
        .map(|i| (i as f64 * 0.1, 0.3 * i as f64 * 0.1 + 1.0))
        .collect();
    let mask = Mask::all(3);
    let x0 = [0.0, 0.0, 0.0];
    for s in solvers() {
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
        let sum = s.solve(&mut lin, &x0, &mask).unwrap();
        match &sum.termination {
            Termination::Failed { reason } => {
                assert!(
                    reason.contains("slope_a") && reason.contains("slope_b"),
                    "{}: {reason}",
                    s.name()
                );
                assert!(!reason.contains("intercept~"), "{reason}");
            }
            other => panic!(
                "{}: expected failure, got {other:?} at {:?}",
                s.name(),
                sum.x
            ),
        }
        let d = sum.diagnostics.unwrap();
        assert!(d.scaled_condition_number > 1e14);
        assert!((d.correlation_of("slope_a", "slope_b").unwrap().abs() - 1.0).abs() < 1e-6);
    }
    let native = ArgminNativeGaussNewton::default()
        .solve_slice(&p, &data, &x0, &mask)
        .unwrap();
    assert!(native.termination.is_failed(), "{:?}", native.termination);

    let n = StreamingLinearization::new(&p, SliceSource::new(&data))
        .normals(&x0, &[0, 1, 2])
        .unwrap();
    match n.step(0.0, p_params(&p)) {
        Err(EstimationError::Singular(s)) => {
            let top = &s.diagnostics.top_correlations[0];
            assert_eq!((top.a.as_str(), top.b.as_str()), ("slope_a", "slope_b"));
            assert!((top.correlation + 1.0).abs() < 1e-6, "{}", top.correlation);
            let null = s.diagnostics.null_space.clone().unwrap();
            assert!(
                null.contains("slope_a") && null.contains("slope_b"),
                "{null}"
            );
            let text = s.to_string();
            assert!(text.contains("slope_a~slope_b"), "{text}");
        }
        other => panic!("expected Singular, got {other:?}"),
    }
    // Fixing one of the pair makes it solvable.
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let sum = GaussNewton::default()
        .solve(&mut lin, &x0, &Mask::from_flags(vec![true, false, true]))
        .unwrap();
    assert!(sum.termination.is_converged());
    assert!((sum.x[0] - 0.3).abs() < 1e-12 && (sum.x[2] - 1.0).abs() < 1e-12);
}

fn p_params(p: &DegenerateLine) -> &[navcal_estimator::Parameter] {
    use navcal_estimator::Problem;
    p.parameters()
}

#[test]
fn covariance_is_variance_factor_times_inverse() {
    let p = DecayFit::new();
    let data = DecayFit::data(&TRUTH, 300, 0.05, 13);
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let n = lin.normals(&TRUTH, &[0, 1, 2]).unwrap();
    use navcal_estimator::Problem;
    let d = Diagnostics::from_normals(&n, p.parameters(), None);
    let inv = n.inverse(p.parameters()).unwrap();
    let s02 = n.rtr() / (n.rows() as f64 - 3.0);
    assert!((d.variance_factor - s02).abs() < 1e-14 * s02);
    let expected: Vec<f64> = (0..9).map(|k| s02 * inv[(k / 3, k % 3)]).collect();
    let scale = expected.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(max_rel(&d.covariance, &expected, scale) < 1e-9);
    // Inverse really is N⁻¹.
    let prod = n.matrix() * &inv;
    for i in 0..3 {
        for j in 0..3 {
            assert!((prod[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() < 1e-9);
        }
    }
    assert!(d.scaled_condition_number < 1e4 && d.scaled_condition_number >= 1.0);
}

#[test]
fn noisy_estimates_fall_within_formal_sigma() {
    let p = DecayFit::new();
    let sigma = 0.03;
    let mut within1 = 0;
    let trials = 60;
    for seed in 0..trials {
        let data = DecayFit::data(&TRUTH, 150, sigma, 100 + seed);
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
        let s = GaussNewton::default()
            .solve(&mut lin, &[1.8, 0.8, 0.4], &Mask::all(3))
            .unwrap();
        assert!(s.termination.is_converged());
        let d = s.diagnostics.unwrap();
        assert!(
            (d.variance_factor.sqrt() / sigma - 1.0).abs() < 0.25,
            "σ0 {}",
            d.variance_factor.sqrt()
        );
        for i in 0..3 {
            let z = (s.x[i] - TRUTH[i]) / d.std_dev[i];
            assert!(z.abs() < 3.0, "seed {seed} parameter {i}: {z:.2} sigma");
            if z.abs() < 1.0 {
                within1 += 1;
            }
        }
    }
    // About 68 % of the errors are within one formal sigma if the covariance is right.
    let frac = within1 as f64 / (3 * trials) as f64;
    assert!((0.55..0.80).contains(&frac), "fraction within 1σ: {frac}");
}

#[test]
fn every_solver_kind_round_trips_json_and_toml() {
    let configs: Vec<Box<dyn Solver>> = vec![
        Box::new(GaussNewton {
            max_iterations: 7,
            step_tolerance: 1e-7,
            cost_tolerance: 0.0,
        }),
        Box::new(LevenbergMarquardt {
            max_iterations: 9,
            step_tolerance: 1e-8,
            initial_damping: 0.5,
            max_damping: 1e10,
        }),
        Box::new(ArgminGaussNewton(GaussNewton {
            max_iterations: 11,
            step_tolerance: 1e-6,
            cost_tolerance: 1e-10,
        })),
        Box::new(ArgminLevenbergMarquardt(LevenbergMarquardt {
            max_iterations: 13,
            step_tolerance: 1e-5,
            initial_damping: 2.0,
            max_damping: 1e12,
        })),
    ];
    let kinds = [
        "gauss_newton",
        "levenberg_marquardt",
        "argmin_gauss_newton",
        "argmin_lm",
    ];
    for (s, kind) in configs.iter().zip(kinds) {
        let json = serde_json::to_string(s).unwrap();
        assert!(json.contains(&format!("\"kind\":\"{kind}\"")), "{json}");
        let back: Box<dyn Solver> = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
        assert_eq!(back.name(), s.name());
        let toml_text = toml::to_string(s).unwrap();
        assert!(
            toml_text.contains(&format!("kind = \"{kind}\"")),
            "{toml_text}"
        );
        let back: Box<dyn Solver> = toml::from_str(&toml_text).unwrap();
        assert_eq!(
            serde_json::to_string(&back).unwrap(),
            json,
            "TOML round trip of {kind}"
        );
        // Defaults fill missing fields; unknown fields are an error.
        let short: Box<dyn Solver> = toml::from_str(&format!("kind = \"{kind}\"")).unwrap();
        assert_eq!(short.name(), s.name());
        assert!(toml::from_str::<Box<dyn Solver>>(&format!(
            "kind = \"{kind}\"\nmax_iteration = 3"
        ))
        .is_err());
    }
    assert!(serde_json::from_str::<Box<dyn Solver>>(r#"{"kind":"no_such_solver"}"#).is_err());
}

#[test]
fn scheme_round_trips_and_runs() {
    let mut scheme = Scheme {
        name: "two-step".into(),
        stages: vec![Stage::new("a", &["model"]), Stage::new("b", &["offset"])],
        rounds: 2,
    };
    scheme.stages[1].solver = Some(Box::new(LevenbergMarquardt::default()));
    scheme.stages.push(Stage {
        name: "all".into(),
        free: vec!["all".into()],
        solver: Some(Box::new(ArgminGaussNewton::default())),
    });
    let json = serde_json::to_string(&scheme).unwrap();
    let back: Scheme = serde_json::from_str(&json).unwrap();
    assert_eq!(serde_json::to_string(&back).unwrap(), json);
    let toml_text = toml::to_string(&scheme).unwrap();
    let back: Scheme = toml::from_str(&toml_text).unwrap();
    assert_eq!(serde_json::to_string(&back).unwrap(), json);

    // A scheme over the decay problem's groups: model, then background, then all.
    let p = DecayFit::new();
    let data = DecayFit::data(&TRUTH, 300, 0.0, 14);
    let scheme: Scheme = toml::from_str(
        r#"
        name = "decay"
        rounds = 3
        [[stages]]
        name = "model"
        free = ["model"]
        [[stages]]
        name = "background"
        free = ["offset"]
        solver = { kind = "argmin_lm" }
        [[stages]]
        name = "all"
        free = ["all"]
        solver = { kind = "argmin_gauss_newton", step_tolerance = 1e-12 }
        "#,
    )
    .unwrap();
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let out = scheme
        .run(&mut lin, &[1.8, 0.8, 0.4], &GaussNewton::default())
        .unwrap();
    assert_eq!(out.stages.len(), 9);
    assert!(out.failure().is_none());
    assert!(max_rel(&out.x, &TRUTH, 1.0) < 1e-10, "{:?}", out.x);
}

/// A user observer attached to the argmin executor sees every iteration.
struct Counter(Arc<AtomicUsize>);

impl Observe<StreamState> for Counter {
    fn observe_iter(&mut self, state: &StreamState, kv: &KV) -> Result<(), ArgminError> {
        assert!(kv.get("damping").is_some());
        assert!(state.get_param().is_some());
        self.0.fetch_add(1, Ordering::SeqCst);
        Ok(())
    }
}

#[test]
fn argmin_observers_and_iteration_cap_work() {
    let p = DecayFit::new();
    let data = DecayFit::data(&TRUTH, 100, 0.01, 15);
    let count = Arc::new(AtomicUsize::new(0));
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let lin_dyn: &mut dyn Linearization = &mut lin;
    let sum = run_argmin(
        LevenbergMarquardt::default().machine("lm".into()),
        lin_dyn,
        &[0.5, 3.0, 0.0],
        &Mask::all(3),
        None,
        &mut |_| Ok(()),
        |e| e.add_observer(Counter(count.clone()), ObserverMode::Always),
    )
    .unwrap();
    assert!(sum.termination.is_converged());
    assert_eq!(count.load(Ordering::SeqCst), sum.iterations);
    assert_eq!(sum.history.len(), sum.iterations);

    // argmin's iteration cap becomes Termination::IterationCap.
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let capped = ArgminGaussNewton(GaussNewton {
        max_iterations: 2,
        step_tolerance: 1e-15,
        ..Default::default()
    })
    .solve(&mut lin, &[1.0, 1.5, 0.0], &Mask::all(3))
    .unwrap();
    assert_eq!(
        capped.termination,
        Termination::IterationCap { iterations: 2 }
    );
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let capped = LevenbergMarquardt {
        max_iterations: 2,
        ..Default::default()
    }
    .solve(&mut lin, &[1.0, 1.5, 0.0], &Mask::all(3))
    .unwrap();
    assert_eq!(
        capped.termination,
        Termination::IterationCap { iterations: 2 }
    );

    // A capped solve's cost, RMS and σ describe the vector it returns, not the point
    // before its last step (a user of `--allow-unconverged` read the start's RMS).
    for capped_solver in [
        Box::new(GaussNewton {
            max_iterations: 1,
            step_tolerance: 1e-15,
            ..Default::default()
        }) as Box<dyn Solver>,
        Box::new(LevenbergMarquardt {
            max_iterations: 1,
            ..Default::default()
        }),
    ] {
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
        let capped = capped_solver
            .solve(&mut lin, &[1.0, 1.5, 0.0], &Mask::all(3))
            .unwrap();
        assert_eq!(
            capped.termination,
            Termination::IterationCap { iterations: 1 }
        );
        let at_x = lin.cost(&capped.x).unwrap();
        assert!(
            (capped.final_cost - at_x).abs() <= 1e-12 * at_x,
            "{}: summary cost {} vs cost at x {at_x}",
            capped_solver.name(),
            capped.final_cost
        );
    }

    // Bad input is an error from every route.
    for s in solvers() {
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
        assert!(matches!(
            s.solve(&mut lin, &[1.0, f64::NAN, 0.0], &Mask::all(3)),
            Err(EstimationError::InvalidInput(_))
        ));
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data[..2]));
        assert!(matches!(
            s.solve(&mut lin, &[1.0, 1.0, 0.0], &Mask::all(3)),
            Err(EstimationError::TooFewObservations { rows: 2, params: 3 })
        ));
    }
}
