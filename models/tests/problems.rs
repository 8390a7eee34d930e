//! Calibration problems (docs/spec.md §4): analytic Jacobians against central finite differences,
//! the attitude nuisance Jacobian, and noise-free recovery through every scheme.

use approx::assert_relative_eq;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use navcal_estimator::{
    GaussNewton, Linearization, LocalParameters, Mask, Problem, SliceSource, Solver,
    StreamingLinearization,
};
use navcal_models::camera::CameraModel;
use navcal_models::frames::{exp_so3, paper_detector, Attitude, Mounting};
use navcal_models::problems::{AttitudeNuisance, CalibrationLinearization, CalibrationProblem};
use navcal_models::{Observation, Pinhole};

fn random_attitude(rng: &mut ChaCha8Rng) -> Attitude {
    let q = [
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    ];
    Attitude::new(q)
}

/// Noise-free observations of `camera` mounted at `mounting`: random pixels, random
/// attitudes, stars placed exactly on each pixel's line of sight.
pub fn synthetic(
    camera: &dyn CameraModel,
    mounting: &Mounting,
    images: usize,
    per_image: usize,
    seed: u64,
) -> Vec<Observation> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = *camera.detector();
    let m = mounting.matrix();
    let mut out = Vec::new();
    for image in 0..images {
        let att = random_attitude(&mut rng);
        let a = att.matrix();
        for _ in 0..per_image {
            let s = rng.gen_range(0.0..(d.width - 1) as f64);
            let l = rng.gen_range(0.0..(d.height - 1) as f64);
            let u = camera.line_of_sight(s, l);
            let v = a.transpose() * m.transpose() * u;
            out.push(Observation {
                image: image as u64,
                attitude: att,
                s,
                l,
                star: v,
                line: out.len() as u64 + 2,
                centroid_sigma_px: None,
                t: None,
                temp_c: None,
            });
        }
    }
    out
}

fn paper_pinhole() -> Pinhole {
    Pinhole::new(paper_detector(), 2095.0, -3.0, 2.0)
}

fn true_mounting() -> Mounting {
    Mounting::from_degrees(30.004, 20.005, 14.997)
}

#[test]
fn jacobian_matches_central_differences() {
    let cam = paper_pinhole();
    let obs = synthetic(&cam, &true_mounting(), 3, 4, 1);
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let sigma_t = 0.3 / ground.focal_px();
    let problem = CalibrationProblem::new(&ground, sigma_t);
    let x = CalibrationProblem::start(&Mounting::from_degrees(30.0, 20.0, 15.0), &ground);
    let np = x.len();
    for o in &obs {
        let mut r = [0.0; 2];
        let mut j = vec![0.0; 2 * np];
        problem.jacobian(&x, o, &mut r, &mut j).unwrap();
        for p in 0..np {
            let h = problem.parameters()[p].scale;
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[p] += h;
            xm[p] -= h;
            let (mut rp, mut rm) = ([0.0; 2], [0.0; 2]);
            problem.residuals(&xp, o, &mut rp).unwrap();
            problem.residuals(&xm, o, &mut rm).unwrap();
            for row in 0..2 {
                let fd = (rp[row] - rm[row]) / (2.0 * h);
                let an = j[row * np + p];
                // Relative 1e-6 of the column's size (entries may be tiny for some rows).
                let tol = 1e-6 * an.abs().max(fd.abs()).max(1e-3);
                assert!(
                    (fd - an).abs() <= tol,
                    "param {p} row {row}: analytic {an:e} vs fd {fd:e}"
                );
            }
        }
    }
}

#[test]
fn attitude_nuisance_jacobian_matches_central_differences() {
    let cam = paper_pinhole();
    let mounting = true_mounting();
    let obs = synthetic(&cam, &mounting, 2, 5, 2);
    let sigma_t = 1e-5;
    let problem = CalibrationProblem::new(&cam, sigma_t);
    let local = AttitudeNuisance::new(3.0, sigma_t);
    let x = CalibrationProblem::start(&mounting, &cam);
    for o in &obs {
        let mut jl = [0.0; 6];
        local.local_jacobian(&x, o, &mut jl).unwrap();
        for k in 0..3 {
            let h = 1e-7;
            let mut e = Vector3::zeros();
            e[k] = h;
            // A_true = exp([ε]×) A_rep.
            let shifted = |e: Vector3<f64>| {
                let mut oo = *o;
                oo.attitude = Attitude::from_matrix(&(exp_so3(&e) * o.attitude.matrix()));
                let mut r = [0.0; 2];
                problem.residuals(&x, &oo, &mut r).unwrap();
                r
            };
            let rp = shifted(e);
            let rm = shifted(-e);
            for row in 0..2 {
                let fd = (rp[row] - rm[row]) / (2.0 * h);
                let an = jl[row * 3 + k];
                assert_relative_eq!(
                    an,
                    fd,
                    epsilon = 1e-6 * fd.abs().max(1.0),
                    max_relative = 1e-6
                );
            }
        }
    }
}

#[test]
fn external_only_recovers_true_mounting_noise_free() {
    let cam = paper_pinhole();
    let truth = true_mounting();
    let obs = synthetic(&cam, &truth, 50, 5, 3);
    let problem = CalibrationProblem::new(&cam, 1.0);
    let mut lin = StreamingLinearization::new(&problem, SliceSource::new(&obs));
    let x0 = CalibrationProblem::start(&Mounting::from_degrees(30.0, 20.0, 15.0), &cam);
    let mask = Mask::range(x0.len(), 0..3);
    let s = GaussNewton::default().solve(&mut lin, &x0, &mask).unwrap();
    assert!(s.termination.is_converged(), "{:?}", s.termination);
    for k in 0..3 {
        assert!(
            (s.x[k] - truth.as_array()[k]).abs() < 1e-9,
            "angle {k}: {}",
            s.x[k]
        );
    }
}

#[test]
fn stepwise_and_joint_schemes_recover_pinhole_truth_noise_free() {
    let cam = paper_pinhole();
    let truth = true_mounting();
    let obs = synthetic(&cam, &truth, 100, 6, 4);
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let problem = CalibrationProblem::new(&ground, 1.0);
    let x_true = CalibrationProblem::start(&truth, &cam);
    // Start the internal-only scheme at the true angles: it must find the true internal.
    let mut x0 = CalibrationProblem::start(&truth, &ground);
    let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
    let s = navcal_models::schemes::internal_only()
        .run(&mut lin, &x0, &GaussNewton::default())
        .unwrap();
    for (a, b) in s.x[3..6].iter().zip(&x_true[3..6]) {
        assert_relative_eq!(*a, *b, epsilon = 1e-7);
    }
    // Joint from the ground values: pinhole x0/y0 and pitch/roll are nearly but not
    // exactly dependent with random attitudes, so it converges to the truth too.
    x0 = CalibrationProblem::start(&Mounting::from_degrees(30.0, 20.0, 15.0), &ground);
    let gn = GaussNewton {
        max_iterations: 50,
        step_tolerance: 1e-6,
        ..Default::default()
    };
    let s = navcal_models::schemes::joint()
        .run(&mut lin, &x0, &gn)
        .unwrap();
    let j = &s.stages[0].1;
    assert!(
        j.termination.is_converged(),
        "{:?} {:?}",
        j.termination,
        j.history
    );
    let d = j.diagnostics.as_ref().unwrap();
    assert!(
        d.scaled_condition_number > 1e3,
        "{}",
        d.scaled_condition_number
    );
    for (k, (a, b)) in s.x[..3].iter().zip(&x_true[..3]).enumerate() {
        assert!((a - b).abs() < 1e-8, "angle {k}");
    }
}

#[test]
fn schur_attitude_elimination_keeps_noise_free_truth() {
    // With exact data the per-image rotations are zero; eliminating them must not move the
    // solution, and the cost at the truth is zero.
    let cam = paper_pinhole();
    let truth = true_mounting();
    let obs = synthetic(&cam, &truth, 40, 5, 5);
    let sigma_t = 0.3 / cam.focal_px();
    let problem = CalibrationProblem::new(&cam, sigma_t);
    let local = AttitudeNuisance::new(3.0, sigma_t);
    let mut lin =
        CalibrationLinearization::new(&problem, SliceSource::new(&obs)).with_local(&local);
    let x0 = CalibrationProblem::start(&Mounting::from_degrees(30.001, 20.0, 15.0), &cam);
    let s = navcal_models::schemes::external_only()
        .run(&mut lin, &x0, &GaussNewton::default())
        .unwrap();
    for k in 0..3 {
        assert!((s.x[k] - truth.as_array()[k]).abs() < 1e-9);
    }
    let x_true = CalibrationProblem::start(&truth, &cam);
    assert!(lin.cost(&x_true).unwrap() < 1e-18);
}

/// Largest angle (arcsec) between the ADCS-frame lines of sight of two calibrations over
/// the focal-plane grid of docs/spec.md §7.
fn map_max_arcsec(a: &dyn CameraModel, ma: &Mounting, b: &dyn CameraModel, mb: &Mounting) -> f64 {
    let (ra, rb) = (ma.matrix().transpose(), mb.matrix().transpose());
    a.detector()
        .grid(8)
        .iter()
        .map(|&(s, l)| {
            let u = ra * a.line_of_sight(s, l);
            let v = rb * b.line_of_sight(s, l);
            // atan2 of |u×v| and u·v: acos loses everything below ~1e-8 rad.
            u.cross(&v).norm().atan2(u.dot(&v)).to_degrees() * 3600.0
        })
        .fold(0.0, f64::max)
}

#[test]
fn polynomial_fast_path_equals_general_path_in_one_pass() {
    use navcal_models::camera::fit_polynomial;
    let truth_cam = navcal_models::StrictCamera::paper_truth();
    let truth = true_mounting();
    let obs = synthetic(&truth_cam, &truth, 200, 5, 6);
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let start = fit_polynomial(&ground, 3, 8).unwrap();
    let problem = CalibrationProblem::new(&start, 1.0);
    let x0 = CalibrationProblem::start(&truth, &start);
    let mut fast = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
    let sf = navcal_models::schemes::internal_only()
        .run(&mut fast, &x0, &GaussNewton::default())
        .unwrap();
    assert_eq!(
        fast.fast_passes(),
        1,
        "the linear internal step needs one pass"
    );
    let mut general =
        CalibrationLinearization::new(&problem, SliceSource::new(&obs)).general_only();
    let sg = navcal_models::schemes::internal_only()
        .run(&mut general, &x0, &GaussNewton::default())
        .unwrap();
    assert_eq!(general.fast_passes(), 0);
    let amax = sf.x[3..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for k in 3..x0.len() {
        let (a, b) = (sf.x[k], sg.x[k]);
        // Relative to the largest coefficient: each multiplies a monomial of size <= 1.
        assert!(
            (a - b).abs() <= 1e-12 * amax,
            "coefficient {k}: {a:e} vs {b:e}"
        );
    }
    let df = sf.stages[0].1.diagnostics.as_ref().unwrap();
    let dg = sg.stages[0].1.diagnostics.as_ref().unwrap();
    assert_relative_eq!(
        df.scaled_condition_number,
        dg.scaled_condition_number,
        max_relative = 1e-8
    );
}

#[test]
fn stepwise_polynomial_reproduces_strict_truth_noise_free() {
    use navcal_models::camera::fit_polynomial;
    let truth_cam = navcal_models::StrictCamera::paper_truth();
    let truth = true_mounting();
    let obs = synthetic(&truth_cam, &truth, 300, 6, 7);
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let start = fit_polynomial(&ground, 3, 8).unwrap();
    let problem = CalibrationProblem::new(&start, 1.0);
    let m0 = Mounting::from_degrees(30.0, 20.0, 15.0);
    let x0 = CalibrationProblem::start(&m0, &start);
    let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
    // Alternating rounds let the external step see an ever better internal model.
    let s = navcal_models::schemes::stepwise(3)
        .run(&mut lin, &x0, &GaussNewton::default())
        .unwrap();
    assert!(s.failure().is_none());
    let mut cam = start.clone();
    cam.set_values(&s.x[3..]).unwrap();
    let err = map_max_arcsec(&cam, &Mounting::from_array(&s.x), &truth_cam, &truth);
    assert!(err < 1e-6, "focal-plane max error {err:e} arcsec");
}

#[test]
fn polynomial_fast_path_cost_matches_a_residual_pass() {
    use navcal_models::camera::fit_polynomial;
    let truth_cam = navcal_models::StrictCamera::paper_truth();
    let truth = true_mounting();
    let mut obs = synthetic(&truth_cam, &truth, 100, 5, 8);
    // Centroid noise so the final residual is not zero.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for o in &mut obs {
        o.s = (o.s + rng.gen_range(-0.5..0.5)).clamp(0.0, 511.0);
    }
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let start = fit_polynomial(&ground, 3, 8).unwrap();
    let problem = CalibrationProblem::new(&start, 1e-5);
    let x0 = CalibrationProblem::start(&truth, &start);
    let mut fast = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
    let s = navcal_models::schemes::internal_only()
        .run(&mut fast, &x0, &GaussNewton::default())
        .unwrap();
    let fast_cost = fast.cost(&s.x).unwrap();
    let mut general =
        CalibrationLinearization::new(&problem, SliceSource::new(&obs)).general_only();
    let general_cost = general.cost(&s.x).unwrap();
    assert!(general_cost > 0.0);
    assert_relative_eq!(fast_cost, general_cost, max_relative = 1e-9);
}

#[test]
fn wahba_mounting_starts_gauss_newton_and_lands_near_its_optimum() {
    use navcal_estimator::AttitudeProfile;
    // Noisy centroids: the closed-form rotation (one pass, no starting angles) against the
    // Gauss-Newton optimum of eq. 14 on the same data.
    let cam = paper_pinhole();
    let truth = true_mounting();
    let mut obs = synthetic(&cam, &truth, 200, 5, 11);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for o in &mut obs {
        o.s = (o.s + rng.gen_range(-0.5..0.5)).clamp(0.0, 511.0);
        o.l = (o.l + rng.gen_range(-0.5..0.5)).clamp(0.0, 511.0);
    }
    let mut profile = AttitudeProfile::new();
    for o in &obs {
        let u = cam.line_of_sight(o.s, o.l);
        let w = o.star_adcs();
        profile.add([u.x, u.y, u.z], [w.x, w.y, w.z], 1.0);
    }
    let sol = profile.solve().unwrap();
    let wahba = Mounting::from_matrix(&sol.rotation).unwrap();
    let problem = CalibrationProblem::new(&cam, 1.0);
    let mut lin = StreamingLinearization::new(&problem, SliceSource::new(&obs));
    let x0 = CalibrationProblem::start(&wahba, &cam);
    let s = GaussNewton::default()
        .solve(&mut lin, &x0, &Mask::range(x0.len(), 0..3))
        .unwrap();
    assert!(s.termination.is_converged());
    // Started at the Wahba estimate GN needs only a couple of iterations.
    assert!(s.iterations <= 3, "{} iterations", s.iterations);
    let gn = Mounting::from_array(&s.x);
    let gap = (wahba.matrix().transpose() * gn.matrix()).trace();
    let angle = ((gap - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees() * 3600.0;
    // The two minimise different losses (chordal on unit vectors vs tangent residuals),
    // which differ by the tangent weighting (1 + t²) ~ 1e-5 relative in this field: the
    // rotation between them is far below the noise-driven scatter (~0.02").
    assert!(
        angle < 0.01,
        "Wahba lands {angle} arcsec from the GN optimum"
    );
    eprintln!("Wahba vs Gauss-Newton optimum: {angle:.2e} arcsec");
}

/// The external fold (angles free, model fixed) against the general path: same normals,
/// right-hand side and cost at a perturbed start, and the same external-only solve, for a
/// polynomial and for the strict model; LM's cost passes go through it too.
#[test]
fn external_fast_path_equals_general_path() {
    use navcal_estimator::LevenbergMarquardt;
    use navcal_models::camera::fit_polynomial;
    let truth_cam = navcal_models::StrictCamera::paper_truth();
    let truth = true_mounting();
    // Noisy centroids so the residuals at the optimum are not zero.
    let mut obs = synthetic(&truth_cam, &truth, 120, 5, 9);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for o in &mut obs {
        o.s += 0.3 * (rng.gen::<f64>() - 0.5);
        o.l += 0.3 * (rng.gen::<f64>() - 0.5);
    }
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let poly = fit_polynomial(&ground, 3, 8).unwrap();
    let cams: [&dyn CameraModel; 2] = [&poly, &truth_cam];
    for cam in cams {
        let problem = CalibrationProblem::new(cam, 0.7e-5);
        let mut x0 = CalibrationProblem::start(&truth, cam);
        x0[0] += 2e-4;
        x0[1] -= 1e-4;
        x0[2] += 3e-4;
        let free = [0usize, 1, 2];
        let mut fast = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
        let mut general =
            CalibrationLinearization::new(&problem, SliceSource::new(&obs)).general_only();
        let nf = fast.normals(&x0, &free).unwrap();
        let ng = general.normals(&x0, &free).unwrap();
        assert_eq!(fast.external_passes(), 1);
        assert_eq!(general.external_passes(), 0);
        assert_eq!(
            (nf.observations(), nf.rows()),
            (ng.observations(), ng.rows())
        );
        assert_relative_eq!(nf.rtr(), ng.rtr(), max_relative = 1e-12);
        let scale = (0..3).map(|i| ng.get(i, i)).fold(0.0, f64::max);
        for i in 0..3 {
            for j in 0..3 {
                assert!((nf.get(i, j) - ng.get(i, j)).abs() <= 1e-12 * scale);
            }
            let bs = ng.rhs().iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!((nf.rhs()[i] - ng.rhs()[i]).abs() <= 1e-12 * bs);
        }
        assert_relative_eq!(
            fast.cost(&x0).unwrap(),
            general.cost(&x0).unwrap(),
            max_relative = 1e-12
        );
        for solver in [
            Box::new(GaussNewton::default()) as Box<dyn Solver>,
            Box::new(LevenbergMarquardt::default()),
        ] {
            let mut fast = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
            let mut general =
                CalibrationLinearization::new(&problem, SliceSource::new(&obs)).general_only();
            let sf = navcal_models::schemes::external_only()
                .run(&mut fast, &x0, solver.as_ref())
                .unwrap();
            let sg = navcal_models::schemes::external_only()
                .run(&mut general, &x0, solver.as_ref())
                .unwrap();
            assert!(fast.external_passes() >= 2);
            for k in 0..3 {
                // Rounding fixes the weakly seen rotation about the boresight only to
                // ~1e-11 rad (tests/tests/independent.rs); both paths land within 1e-10.
                assert!(
                    (sf.x[k] - sg.x[k]).abs() < 1e-10,
                    "{} angle {k}: {:e} vs {:e}",
                    cam.kind(),
                    sf.x[k],
                    sg.x[k]
                );
            }
        }
    }
}

/// A solver compares `cost(x)` with the `rᵀr` of its normals: for every stage they must come
/// from the same fold, bit for bit, or rounding (1e-14 relative) steers LM on
/// ill-conditioned stages.
#[test]
fn cost_and_normals_agree_bit_for_bit_in_every_stage() {
    use navcal_models::camera::fit_polynomial;
    let truth_cam = navcal_models::StrictCamera::paper_truth();
    let truth = true_mounting();
    let mut obs = synthetic(&truth_cam, &truth, 60, 5, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for o in &mut obs {
        o.s += 0.3 * (rng.gen::<f64>() - 0.5);
    }
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let poly = fit_polynomial(&ground, 3, 8).unwrap();
    let problem = CalibrationProblem::new(&poly, 1.0);
    let mut x = CalibrationProblem::start(&truth, &poly);
    x[0] += 1e-4;
    let np = x.len();
    let stages: [Vec<usize>; 2] = [(0..3).collect(), (0..np).collect()];
    for free in &stages {
        let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
        let n = lin.normals(&x, free).unwrap();
        assert_eq!(
            lin.cost(&x).unwrap().to_bits(),
            n.rtr().to_bits(),
            "{} free",
            free.len()
        );
    }
}
