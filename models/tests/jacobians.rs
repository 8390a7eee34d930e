//! Every evaluation path of the calibration problem, for every camera model and every
//! polynomial degree: the per-star Jacobian against central differences, the normal
//! equations of each linearization path against the ones built from that finite-difference
//! Jacobian, and noise-free internal and external solves through each path that must
//! recover the truth.
//!
//! Paths: the specialised folds (the internal polynomial block, the external fold), the
//! general streaming fold, the general fold with the per-image attitude eliminated
//! (`LocalParameters`), and the general fold under a robust loss. No path may hide a size
//! limit: the degree-5 polynomial (42 internal parameters) runs through all of them.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use navcal_estimator::{
    GaussNewton, Linearization, LocalParameters, Problem, RobustLoss, Scheme, SliceSource,
};
use navcal_models::camera::{fit_polynomial, CameraModel};
use navcal_models::frames::{exp_so3, paper_detector, Attitude, Mounting};
use navcal_models::problems::{
    AttitudeNuisance, CalibrationLinearization, CalibrationProblem, Whitening,
};
use navcal_models::{Observation, Pinhole, StrictCamera};

/// Noise-free observations of `camera` mounted at `mounting` (random pixels and attitudes,
/// each star exactly on its pixel's line of sight), drawn from `seed`.
fn synthetic(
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
        let q = [
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        ];
        let att = Attitude::new(q);
        let a = att.matrix();
        for _ in 0..per_image {
            let s = rng.gen_range(0.0..(d.width - 1) as f64);
            let l = rng.gen_range(0.0..(d.height - 1) as f64);
            let v = a.transpose() * m.transpose() * camera.line_of_sight(s, l);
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

fn truth_mounting() -> Mounting {
    Mounting::from_degrees(30.004, 20.005, 14.997)
}

/// The true camera of each case: the paper's pinhole and strict cameras, and the
/// polynomial of each degree fitted to the strict one (so its data are exact for it).
fn cases() -> Vec<(String, Box<dyn CameraModel>)> {
    let strict = StrictCamera::paper_truth();
    let mut out: Vec<(String, Box<dyn CameraModel>)> = vec![
        (
            "pinhole".into(),
            Box::new(Pinhole::new(paper_detector(), 2095.0, -3.0, 2.0)),
        ),
        ("strict".into(), Box::new(strict.clone())),
    ];
    for degree in 1..=5 {
        out.push((
            format!("polynomial degree {degree}"),
            Box::new(fit_polynomial(&strict, degree, 8).unwrap()),
        ));
    }
    out
}

/// A start near the truth: every internal parameter moved by a seeded fraction of its
/// scale, the angles by a few arcsec.
fn perturbed(truth: &dyn CameraModel, seed: u64) -> (Box<dyn CameraModel>, Mounting) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut cam = truth.clone_box();
    let v: Vec<f64> = truth
        .values()
        .iter()
        .zip(truth.parameters())
        .map(|(v, p)| v + rng.gen_range(-3.0..3.0) * p.scale)
        .collect();
    cam.set_values(&v).unwrap();
    (cam, Mounting::from_degrees(30.0, 20.0, 15.0))
}

/// The four linearization paths of one problem.
#[derive(Clone, Copy, Debug)]
enum Path {
    Fast,
    General,
    Attitude,
    Robust,
}

const PATHS: [Path; 4] = [Path::Fast, Path::General, Path::Attitude, Path::Robust];

fn linearization<'a>(
    problem: &'a CalibrationProblem,
    obs: &'a [Observation],
    local: &'a AttitudeNuisance,
    path: Path,
) -> CalibrationLinearization<'a, SliceSource<'a, Observation>> {
    let lin = CalibrationLinearization::new(problem, SliceSource::new(obs));
    match path {
        Path::Fast => lin,
        Path::General => lin.general_only(),
        Path::Attitude => lin.with_local(local),
        Path::Robust => lin.with_robust(RobustLoss::Cauchy { k: 3.0 }),
    }
}

/// Central-difference Jacobian (2 × n) of one star's residuals, steps of each parameter's
/// scale.
fn fd_jacobian(problem: &CalibrationProblem, x: &[f64], o: &Observation) -> Vec<f64> {
    let np = x.len();
    let mut j = vec![0.0; 2 * np];
    for p in 0..np {
        let h = problem.parameters()[p].scale;
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[p] += h;
        xm[p] -= h;
        let (mut rp, mut rm) = ([0.0; 2], [0.0; 2]);
        problem.residuals(&xp, o, &mut rp).unwrap();
        problem.residuals(&xm, o, &mut rm).unwrap();
        for row in 0..2 {
            j[row * np + p] = (rp[row] - rm[row]) / (2.0 * h);
        }
    }
    j
}

#[test]
fn every_model_and_degree_has_a_jacobian_that_matches_central_differences() {
    for (name, truth) in cases() {
        let (start, m0) = perturbed(truth.as_ref(), 11);
        let obs = synthetic(truth.as_ref(), &truth_mounting(), 4, 5, 12);
        // Unit weights: whitening only scales the rows, and unwhitened residuals (~1e-4)
        // keep the differences' rounding (~1e-16 / h) far below the tolerance.
        let sigma_t = 1.0;
        let problem = CalibrationProblem::new(start.as_ref(), sigma_t);
        let local = AttitudeNuisance::new(3.0, sigma_t);
        let x = CalibrationProblem::start(&m0, start.as_ref());
        let np = x.len();
        for o in &obs {
            let mut r = [0.0; 2];
            let mut j = vec![0.0f64; 2 * np];
            problem.jacobian(&x, o, &mut r, &mut j).unwrap();
            let fd = fd_jacobian(&problem, &x, o);
            for (k, (&an, &fd)) in j.iter().zip(&fd).enumerate() {
                // 1e-6 relative to the entry, floored at 1e-9 absolute (central differences
                // of step `scale` are accurate to ~1e-8 relative here).
                let row = k / np;
                let tol = 1e-6 * an.abs().max(fd.abs()).max(1e-3);
                assert!(
                    (an - fd).abs() <= tol,
                    "{name}: parameter {} row {row}: analytic {an:e} vs fd {fd:e}",
                    k % np
                );
            }
            // The per-image attitude's Jacobian (A_true = exp([ε]×) A_rep).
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
                        "{name}: attitude {k} row {row}: analytic {an:e} vs fd {fd:e}"
                    );
                }
            }
        }
    }
}

#[test]
fn every_path_folds_the_normals_of_the_finite_difference_jacobian() {
    for (name, truth) in cases() {
        let (start, m0) = perturbed(truth.as_ref(), 21);
        let obs = synthetic(truth.as_ref(), &truth_mounting(), 6, 5, 22);
        let sigma_t = 0.3 / truth.focal_px();
        let problem = CalibrationProblem::new(start.as_ref(), sigma_t);
        let local = AttitudeNuisance::new(3.0, sigma_t);
        assert_folds_fd_normals(&name, &problem, &obs, &local, &m0, start.as_ref());
    }
}

/// Per-row weights (`--centroid-sigma-from-file`, docs/spec.md §4 "Weights"): rows with
/// their own σ_s ≠ σ_l drawn from 0.1–1.0 px, every third row without one (the 0.3 px
/// fallback). Every fold equals the normals of the finite-difference Jacobian of the
/// whitened residuals, and the attitude nuisance's Jacobian is whitened the same way.
#[test]
fn per_row_sigmas_whiten_every_path_as_the_finite_difference_jacobian() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    for (name, truth) in cases() {
        let (start, m0) = perturbed(truth.as_ref(), 21);
        let mut obs = synthetic(truth.as_ref(), &truth_mounting(), 6, 5, 22);
        for (k, o) in obs.iter_mut().enumerate() {
            o.centroid_sigma_px =
                (k % 3 != 0).then(|| [rng.gen_range(0.1..1.0), rng.gen_range(0.1..1.0)]);
        }
        let f = truth.focal_px();
        let whitening = Whitening::per_row(f, Some(0.3 / f));
        let problem = CalibrationProblem::whitened(start.as_ref(), whitening);
        let local = AttitudeNuisance::whitened(3.0, whitening);
        let x = CalibrationProblem::start(&m0, start.as_ref());
        // The whitened residual is the unit-weight one over the row's tangent σ.
        let unit = CalibrationProblem::new(start.as_ref(), 1.0);
        let unit_local = AttitudeNuisance::new(3.0, 1.0);
        for o in &obs {
            let (mut r, mut r1) = ([0.0; 2], [0.0; 2]);
            problem.residuals(&x, o, &mut r).unwrap();
            unit.residuals(&x, o, &mut r1).unwrap();
            let [ss, sl] = o.centroid_sigma_px.unwrap_or([0.3; 2]);
            for (k, sg) in [ss, sl].into_iter().enumerate() {
                let want = r1[k] / (sg / f);
                assert!(
                    (r[k] - want).abs() <= 1e-12 * want.abs().max(1e-9),
                    "{name} row {k}: {} vs {want}",
                    r[k]
                );
            }
            let (mut jl, mut jl1) = ([0.0; 6], [0.0; 6]);
            local.local_jacobian(&x, o, &mut jl).unwrap();
            unit_local.local_jacobian(&x, o, &mut jl1).unwrap();
            for k in 0..6 {
                let want = jl1[k] * f / [ss, sl][k / 3];
                assert!((jl[k] - want).abs() <= 1e-12 * want.abs().max(1e-9));
            }
        }
        assert_folds_fd_normals(&name, &problem, &obs, &local, &m0, start.as_ref());
    }
    // Without a fallback a row with no σ cannot be evaluated, and says why.
    let truth = StrictCamera::paper_truth();
    let obs = synthetic(&truth, &truth_mounting(), 1, 1, 3);
    let problem = CalibrationProblem::whitened(&truth, Whitening::per_row(2000.0, None));
    let x = CalibrationProblem::start(&truth_mounting(), &truth);
    let err = problem.residuals(&x, &obs[0], &mut [0.0; 2]).unwrap_err();
    assert!(err.0.contains("sigma_s, sigma_l"), "{}", err.0);
}

/// Every path's normals (external, internal, all free) equal the ones built from the
/// finite-difference Jacobian of `problem`'s whitened residuals.
fn assert_folds_fd_normals(
    name: &str,
    problem: &CalibrationProblem,
    obs: &[Observation],
    local: &AttitudeNuisance,
    m0: &Mounting,
    start: &dyn CameraModel,
) {
    {
        let x = CalibrationProblem::start(m0, start);
        let np = x.len();
        let fd: Vec<(Vec<f64>, [f64; 2])> = obs
            .iter()
            .map(|o| {
                let mut r = [0.0; 2];
                problem.residuals(&x, o, &mut r).unwrap();
                (fd_jacobian(problem, &x, o), r)
            })
            .collect();
        let external: Vec<usize> = (0..3).collect();
        let internal: Vec<usize> = (3..np).collect();
        let all: Vec<usize> = (0..np).collect();
        // The attitude path eliminates a nuisance, so its normals differ by construction;
        // its Jacobian is checked above and its solve below.
        for path in [Path::Fast, Path::General, Path::Robust] {
            for free in [&external, &internal, &all] {
                let mut lin = linearization(problem, obs, local, path);
                let ne = lin.normals(&x, free).unwrap();
                let nf = free.len();
                let mut n = vec![0.0; nf * nf];
                let mut b = vec![0.0; nf];
                let mut rtr = 0.0;
                for (j, r) in &fd {
                    for row in 0..2 {
                        for (a, &ia) in free.iter().enumerate() {
                            let ja = j[row * np + ia];
                            b[a] += ja * r[row];
                            for (c, &ic) in free.iter().enumerate() {
                                n[a * nf + c] += ja * j[row * np + ic];
                            }
                        }
                        rtr += r[row] * r[row];
                    }
                }
                // Relative 1e-5 of the largest entry of N (resp. b): the finite
                // differences carry ~1e-8 relative error per entry, the sums add it.
                let nmax = n.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let bmax = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for a in 0..nf {
                    for c in 0..nf {
                        let got = ne.get(a, c);
                        assert!(
                            (got - n[a * nf + c]).abs() <= 1e-5 * nmax,
                            "{name} {path:?} free {nf}: N[{a},{c}] {got:e} vs {:e}",
                            n[a * nf + c]
                        );
                    }
                    assert!(
                        (ne.rhs()[a] - b[a]).abs() <= 1e-5 * bmax,
                        "{name} {path:?} free {nf}: b[{a}] {:e} vs {:e}",
                        ne.rhs()[a],
                        b[a]
                    );
                }
                // The robust loss weights every star 1 on the first pass (no scale yet).
                assert!(
                    (ne.rtr() - rtr).abs() <= 1e-9 * rtr,
                    "{name} {path:?}: Σr² {} vs {rtr}",
                    ne.rtr()
                );
            }
        }
    }
}

/// Largest angle (arcsec) between the ADCS-frame lines of sight of two calibrations over
/// the focal-plane grid: the quantity every parameterisation must agree on (a polynomial's
/// constant terms and the mounting's pitch and roll trade off exactly).
fn map_max_arcsec(a: &dyn CameraModel, ma: &Mounting, b: &dyn CameraModel, mb: &Mounting) -> f64 {
    let (ra, rb) = (ma.matrix().transpose(), mb.matrix().transpose());
    a.detector()
        .grid(8)
        .iter()
        .map(|&(s, l)| {
            let u = ra * a.line_of_sight(s, l);
            let v = rb * b.line_of_sight(s, l);
            u.cross(&v).norm().atan2(u.dot(&v)).to_degrees() * 3600.0
        })
        .fold(0.0, f64::max)
}

#[test]
fn every_path_recovers_the_truth_from_noise_free_data() {
    for (name, truth) in cases() {
        let (start, m0) = perturbed(truth.as_ref(), 31);
        let obs = synthetic(truth.as_ref(), &truth_mounting(), 120, 6, 32);
        let sigma_t = 0.3 / truth.focal_px();
        let problem = CalibrationProblem::new(start.as_ref(), sigma_t);
        let local = AttitudeNuisance::new(3.0, sigma_t);
        let x0 = CalibrationProblem::start(&m0, start.as_ref());
        let truth_x = CalibrationProblem::start(&truth_mounting(), truth.as_ref());
        let np = x0.len();
        for path in PATHS {
            // The internal step from the true angles and the external step from the true
            // internal model: the two specialised folds on the fast path, the general
            // Jacobian on the others. (The joint solve is not identifiable for these
            // models: a polynomial's constant terms and the strict camera's kappa repeat
            // the mounting.)
            let mut internal_start = truth_x.clone();
            internal_start[3..].copy_from_slice(&x0[3..]);
            let mut external_start = truth_x.clone();
            external_start[..3].copy_from_slice(&x0[..3]);
            let gn = GaussNewton {
                max_iterations: 30,
                ..Default::default()
            };
            let runs: [(&str, Scheme, &[f64]); 2] = [
                (
                    "internal",
                    navcal_models::schemes::internal_only(),
                    &internal_start,
                ),
                (
                    "external",
                    navcal_models::schemes::external_only(),
                    &external_start,
                ),
            ];
            for (label, scheme, start_x) in runs {
                let mut lin = linearization(&problem, &obs, &local, path);
                let s = scheme.run(&mut lin, start_x, &gn).unwrap();
                assert!(
                    s.failure().is_none(),
                    "{name} {path:?} {label}: {:?}",
                    s.failure().map(|f| &f.1.termination)
                );
                assert_eq!(s.x.len(), np);
                let mut cam = start.clone_box();
                cam.set_values(&s.x[3..]).unwrap();
                let err = map_max_arcsec(
                    cam.as_ref(),
                    &Mounting::from_array(&s.x[..3]),
                    truth.as_ref(),
                    &truth_mounting(),
                );
                // Exact data and an exact model: the map agrees to rounding (1e-6 arcsec
                // is 5e-12 rad, far below the 0.1 arcsec the paper resolves).
                assert!(
                    err < 1e-6,
                    "{name} {path:?} {label}: focal-plane max error {err:e} arcsec"
                );
            }
        }
    }
}
