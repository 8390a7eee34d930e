//! Parameters that depend on temperature and time (docs/spec.md §15): the Jacobian of every
//! basis kind against central differences, the per-image attitude's Jacobian when the
//! mounting varies, names and groups of the coefficients, the missing-column error, and a
//! noise-free recovery for each kind (temperature focal length, time drift of the
//! principal point, orbit-periodic mounting) through the general fold and, for the
//! mounting, with the per-image attitude eliminated.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use navcal_estimator::{GaussNewton, LocalParameters, Problem, Scheme, SchemeSummary, SliceSource};
use navcal_models::dependence::{
    Basis, Conditions, Dependence, OrbitSeries, TemperaturePolynomial, TimePolynomial,
};
use navcal_models::frames::{exp_so3, Attitude, Mounting};
use navcal_models::problems::{AttitudeNuisance, CalibrationLinearization, CalibrationProblem};
use navcal_models::{Observation, StrictCamera};

const ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;
const PERIOD: f64 = 5400.0;

fn temperature(degree: u32) -> Basis {
    Basis {
        temperature: Some(TemperaturePolynomial { t0_c: 20.0, degree }),
        ..Basis::default()
    }
}

fn time(degree: u32) -> Basis {
    Basis {
        time: Some(TimePolynomial { t0_s: 0.0, degree }),
        ..Basis::default()
    }
}

fn orbit(harmonics: u32) -> Basis {
    Basis {
        orbit: Some(OrbitSeries {
            period_s: PERIOD,
            harmonics,
            t0_s: 0.0,
        }),
        ..Basis::default()
    }
}

fn dependence(terms: &[(&str, Basis)]) -> Dependence {
    Dependence {
        terms: terms
            .iter()
            .map(|(k, b)| (k.to_string(), *b))
            .collect::<BTreeMap<_, _>>(),
    }
}

fn truth_mounting() -> Mounting {
    Mounting::from_degrees(30.004, 20.005, 14.997)
}

/// The temperature of image `i`: once per orbit, ±10 K about 20 °C.
fn conditions(i: usize) -> Conditions {
    let t = 60.0 * i as f64;
    Conditions {
        t: Some(t),
        temp_c: Some(20.0 + 10.0 * (std::f64::consts::TAU * t / PERIOD + 0.7).sin()),
    }
}

/// Noise-free observations of the problem's model at `x` (each row at its image's
/// conditions), `images` images one minute apart, drawn from `seed`.
fn synthetic(
    problem: &CalibrationProblem,
    x: &[f64],
    images: usize,
    per_image: usize,
    seed: u64,
) -> Vec<Observation> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dep = problem.dependence();
    let d = *problem.camera().detector();
    let mut out = Vec::new();
    for image in 0..images {
        let at = conditions(image);
        let mut b = vec![0.0; dep.coefficients().len()];
        let mut eff = vec![0.0; problem.n_base()];
        dep.effective(x, at, &mut b, &mut eff).unwrap();
        let cam = problem.camera_at(&eff).unwrap();
        let m = Mounting::from_array(&eff[..3]).matrix();
        let q: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let att = Attitude::new(q);
        let a = att.matrix();
        for _ in 0..per_image {
            let s = rng.gen_range(0.0..(d.width - 1) as f64);
            let l = rng.gen_range(0.0..(d.height - 1) as f64);
            out.push(Observation {
                image: image as u64,
                attitude: att,
                s,
                l,
                star: a.transpose() * m.transpose() * cam.line_of_sight(s, l),
                line: out.len() as u64 + 2,
                centroid_sigma_px: None,
                t: at.t,
                temp_c: at.temp_c,
            });
        }
    }
    out
}

fn index(problem: &CalibrationProblem, name: &str) -> usize {
    problem
        .parameters()
        .iter()
        .position(|p| p.name == name)
        .unwrap_or_else(|| panic!("no parameter {name}"))
}

/// Every kind at once (and a sum on `f`), with coefficients far from zero.
fn every_kind() -> (CalibrationProblem, Vec<f64>) {
    let strict = StrictCamera::paper_truth();
    let mut f = temperature(2);
    f.orbit = orbit(1).orbit;
    let dep = dependence(&[
        ("focal_mm", f),
        ("x0", time(1)),
        ("k1", temperature(1)),
        ("mounting", orbit(2)),
    ]);
    let problem = CalibrationProblem::new(&strict, 1.0)
        .with_dependence(&dep)
        .unwrap();
    let mut x = problem.full_start(CalibrationProblem::start(&truth_mounting(), &strict), None);
    let nb = problem.n_base();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (v, p) in x[nb..].iter_mut().zip(&problem.parameters()[nb..]) {
        *v = rng.gen_range(-2.0..2.0) * p.scale;
    }
    (problem, x)
}

#[test]
fn coefficients_are_named_after_their_base_in_its_group() {
    let (problem, _) = every_kind();
    let names: Vec<(&str, &str, &str)> = problem.parameters()[problem.n_base()..]
        .iter()
        .map(|p| (p.name.as_str(), p.group.as_str(), p.unit.as_str()))
        .collect();
    assert_eq!(
        names,
        vec![
            ("pitch.cos1", "external", "rad"),
            ("pitch.sin1", "external", "rad"),
            ("pitch.cos2", "external", "rad"),
            ("pitch.sin2", "external", "rad"),
            ("roll.cos1", "external", "rad"),
            ("roll.sin1", "external", "rad"),
            ("roll.cos2", "external", "rad"),
            ("roll.sin2", "external", "rad"),
            ("yaw.cos1", "external", "rad"),
            ("yaw.sin1", "external", "rad"),
            ("yaw.cos2", "external", "rad"),
            ("yaw.sin2", "external", "rad"),
            ("x0.time1", "internal", "px/s"),
            ("f.temp1", "internal", "mm/K"),
            ("f.temp2", "internal", "mm/K^2"),
            ("f.cos1", "internal", "mm"),
            ("f.sin1", "internal", "mm"),
            ("k1.temp1", "internal", "px^-2/K"),
        ]
    );
    let units = problem.display_units();
    assert_eq!(units.len(), problem.parameters().len());
    let i = index(&problem, "pitch.cos1");
    assert_eq!(units[i].field, "pitch_deg.cos1");
    assert!((units[i].show(ARCSEC) - 1.0 / 3600.0).abs() < 1e-18);
}

#[test]
fn unknown_and_repeated_dependences_are_errors() {
    let strict = StrictCamera::paper_truth();
    let err = |d: Dependence| {
        CalibrationProblem::new(&strict, 1.0)
            .with_dependence(&d)
            .err()
            .expect("an error")
            .to_string()
    };
    let e = err(dependence(&[("focal", temperature(1))]));
    assert!(e.contains("`focal`: not a parameter"), "{e}");
    let e = err(dependence(&[("mounting", orbit(1)), ("pitch", time(1))]));
    assert!(e.contains("`pitch` already has one"), "{e}");
    let e = err(dependence(&[("f", temperature(0))]));
    assert!(e.contains("`degree` must be in 1..=8, got 0"), "{e}");
    let e = err(dependence(&[("f", Basis::default())]));
    assert!(e.contains("at least one of"), "{e}");
}

#[test]
fn a_row_without_the_column_a_dependence_needs_is_an_error() {
    let (problem, x) = every_kind();
    let mut obs = synthetic(&problem, &x, 1, 1, 3)[0];
    obs.temp_c = None;
    let mut r = [0.0; 2];
    let e = problem.residuals(&x, &obs, &mut r).unwrap_err();
    assert!(e.0.contains("no `temp_c`"), "{}", e.0);
    obs.temp_c = Some(3.0);
    obs.t = None;
    let e = problem.residuals(&x, &obs, &mut r).unwrap_err();
    assert!(e.0.contains("no `t`"), "{}", e.0);
}

/// ∂r/∂cₖ = ∂r/∂p · bₖ, and the base columns at the row's effective parameters: every
/// entry against central differences of step `scale` (1e-6 relative, floored at 1e-3
/// absolute on these unit-weight residuals, as models/tests/jacobians.rs).
#[test]
fn the_jacobian_of_every_basis_kind_matches_central_differences() {
    let (problem, x) = every_kind();
    let obs = synthetic(&problem, &x, 30, 3, 7);
    let np = x.len();
    let local = AttitudeNuisance::for_problem(3.0, &problem);
    for o in obs.iter().step_by(4) {
        let mut r = [0.0; 2];
        let mut j = vec![0.0; 2 * np];
        problem.jacobian(&x, o, &mut r, &mut j).unwrap();
        for p in 0..np {
            let h = problem.parameters()[p].scale;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[p] += h;
            xm[p] -= h;
            let (mut rp, mut rm) = ([0.0; 2], [0.0; 2]);
            problem.residuals(&xp, o, &mut rp).unwrap();
            problem.residuals(&xm, o, &mut rm).unwrap();
            for row in 0..2 {
                let fd = (rp[row] - rm[row]) / (2.0 * h);
                let an = j[row * np + p];
                let tol = 1e-6 * an.abs().max(fd.abs()).max(1e-3);
                assert!(
                    (an - fd).abs() <= tol,
                    "{} row {row}: analytic {an:e} vs fd {fd:e}",
                    problem.parameters()[p].name
                );
            }
        }
        // The attitude nuisance sees the mounting at the row's phase.
        let mut jl = [0.0; 6];
        local.local_jacobian(&x, o, &mut jl).unwrap();
        for k in 0..3 {
            let h = 1e-7;
            let shifted = |sign: f64| {
                let mut e = Vector3::zeros();
                e[k] = sign * h;
                let mut oo = *o;
                oo.attitude = Attitude::from_matrix(&(exp_so3(&e) * o.attitude.matrix()));
                let mut r = [0.0; 2];
                problem.residuals(&x, &oo, &mut r).unwrap();
                r
            };
            let (rp, rm) = (shifted(1.0), shifted(-1.0));
            for row in 0..2 {
                let fd = (rp[row] - rm[row]) / (2.0 * h);
                let an = jl[row * 3 + k];
                assert!(
                    (an - fd).abs() <= 1e-6 * fd.abs().max(1.0),
                    "attitude {k} row {row}: analytic {an:e} vs fd {fd:e}"
                );
            }
        }
    }
}

fn solve(
    problem: &CalibrationProblem,
    obs: &[Observation],
    scheme: Scheme,
    x0: &[f64],
    local: Option<&AttitudeNuisance>,
) -> SchemeSummary {
    let gn = GaussNewton {
        max_iterations: 30,
        ..Default::default()
    };
    let mut lin = CalibrationLinearization::new(problem, SliceSource::new(obs));
    if let Some(l) = local {
        lin = lin.with_local(l);
    }
    let s = scheme.run(&mut lin, x0, &gn).unwrap();
    assert!(
        s.failure().is_none(),
        "{:?}",
        s.failure().map(|f| &f.1.termination)
    );
    // Each row has its own camera and mounting: the constant-parameter folds stay off.
    assert_eq!(lin.fast_passes() + lin.external_passes(), 0);
    s
}

/// Recovers `truth` from the start `x0` by `scheme`; each named coefficient within `tol`
/// (its unit) of the truth, and the base parameters too.
fn assert_recovers(
    problem: &CalibrationProblem,
    truth: &[f64],
    x0: &[f64],
    scheme: Scheme,
    local: Option<&AttitudeNuisance>,
    checks: &[(&str, f64)],
) {
    let obs = synthetic(problem, truth, 180, 8, 17);
    let s = solve(problem, &obs, scheme, x0, local);
    for &(name, tol) in checks {
        let i = index(problem, name);
        assert!(
            (s.x[i] - truth[i]).abs() <= tol,
            "{name}: {:e} vs truth {:e} (start {:e})",
            s.x[i],
            truth[i],
            x0[i]
        );
    }
}

/// 5 µm/K of focal length (the drifting scenario): the internal step from the true
/// mounting recovers f.temp1 to 1e-9 mm/K and f to 1e-8 mm (noise-free: rounding only).
#[test]
fn a_temperature_dependent_focal_length_is_recovered() {
    let strict = StrictCamera::paper_truth();
    let problem = CalibrationProblem::new(&strict, 1.0)
        .with_dependence(&dependence(&[("focal_mm", temperature(1))]))
        .unwrap();
    let mut truth = problem.full_start(CalibrationProblem::start(&truth_mounting(), &strict), None);
    truth[index(&problem, "f.temp1")] = 5e-3;
    let mut x0 = truth.clone();
    x0[index(&problem, "f")] += 0.05;
    x0[index(&problem, "f.temp1")] = 0.0;
    let scheme = navcal_models::schemes::internal_only();
    assert_recovers(
        &problem,
        &truth,
        &x0,
        scheme,
        None,
        &[("f.temp1", 1e-9), ("f", 1e-8)],
    );
}

/// A principal point drifting 0.2 px per orbit, linear in time: recovered to 1e-10 px/s.
#[test]
fn a_time_drift_of_the_principal_point_is_recovered() {
    let strict = StrictCamera::paper_truth();
    let problem = CalibrationProblem::new(&strict, 1.0)
        .with_dependence(&dependence(&[("x0", time(1)), ("y0", time(2))]))
        .unwrap();
    let mut truth = problem.full_start(CalibrationProblem::start(&truth_mounting(), &strict), None);
    truth[index(&problem, "x0.time1")] = 0.2 / PERIOD;
    truth[index(&problem, "y0.time2")] = -1e-8;
    let x0 = problem.full_start(truth[..problem.n_base()].to_vec(), None);
    assert_recovers(
        &problem,
        &truth,
        &x0,
        navcal_models::schemes::internal_only(),
        None,
        &[
            ("x0.time1", 1e-10),
            ("y0.time1", 1e-10),
            ("y0.time2", 1e-14),
        ],
    );
}

/// ±20″ once per orbit and 5″ twice per orbit on every mounting angle: the external step
/// recovers every harmonic to 1e-6″, through the general fold and with the per-image
/// attitude eliminated (noise-free data: the nuisance's prior pulls nothing away).
#[test]
fn an_orbit_periodic_mounting_is_recovered() {
    let strict = StrictCamera::paper_truth();
    let problem = CalibrationProblem::new(&strict, 1.0)
        .with_dependence(&dependence(&[("mounting", orbit(2))]))
        .unwrap();
    let mut truth = problem.full_start(CalibrationProblem::start(&truth_mounting(), &strict), None);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut checks = Vec::new();
    let names: Vec<String> = problem.parameters()[problem.n_base()..]
        .iter()
        .map(|p| p.name.clone())
        .collect();
    for name in &names {
        let amp = if name.ends_with('1') { 20.0 } else { 5.0 };
        truth[index(&problem, name)] = rng.gen_range(-1.0..1.0) * amp * ARCSEC;
        checks.push((name.as_str(), 1e-6 * ARCSEC));
    }
    let mut x0 = problem.full_start(truth[..problem.n_base()].to_vec(), None);
    x0[0] += 10.0 * ARCSEC;
    let local = AttitudeNuisance::for_problem(3.0, &problem);
    for l in [None, Some(&local)] {
        assert_recovers(
            &problem,
            &truth,
            &x0,
            navcal_models::schemes::external_only(),
            l,
            &checks,
        );
    }
}
