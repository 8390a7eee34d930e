//! The Cramér-Rao bound of the focal-plane map and the unit-weight sandwich (navcal_sim::crb):
//! the line-of-sight Jacobian against central differences, the streamed Schur-eliminated
//! information and sandwich against dense generalised least squares, the limiting cases,
//! the paper-scale numbers of docs/spec.md §7, and both predictions against a Monte Carlo.

use std::sync::OnceLock;

use approx::assert_relative_eq;
use nalgebra::DMatrix;
use navcal_catalogs::SyntheticCatalog;
use navcal_estimator::{LocalParameters, Problem};
use navcal_lab::study::{monte_carlo, no_progress, McConfig};
use navcal_models::camera::{CameraModel, PointingPolynomial};
use navcal_models::frames::Mounting;
use navcal_models::problems::{AttitudeNuisance, CalibrationProblem};
use navcal_models::Observation;
use navcal_sim::crb::{
    accuracy_bound, cramer_rao_covariance, fisher_information, los_jacobian, truth_polynomial,
    unit_weight_covariance, BoundParameters, NoiseModel,
};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;

fn catalog() -> &'static SyntheticCatalog {
    static C: OnceLock<SyntheticCatalog> = OnceLock::new();
    C.get_or_init(|| Scenario::paper().catalog.build().unwrap())
}

/// Noise-free observations of the paper's geometry (the bound's linearisation point).
fn geometry(images: usize) -> (Vec<Observation>, PointingPolynomial, Mounting, Scenario) {
    let mut s = Scenario::paper();
    s.images = images;
    s.check.images = 0;
    s.noise.centroid_sigma_px = 0.0;
    s.noise.attitude_sigma_arcsec = 0.0;
    let sim = simulate(&s, catalog()).unwrap();
    let poly = truth_polynomial(&sim.truth.true_camera, 3).unwrap();
    (
        sim.calibration_observations(),
        poly,
        sim.truth.true_mounting(),
        Scenario::paper(),
    )
}

fn paper_noise() -> NoiseModel {
    NoiseModel::from_scenario(&Scenario::paper())
}

#[test]
fn line_of_sight_jacobian_matches_central_differences() {
    let (_, poly, mounting, _) = geometry(1);
    let free: Vec<usize> = (0..23).collect();
    for &(s, l) in &[(0.0, 0.0), (255.5, 255.5), (511.0, 100.0), (37.0, 480.0)] {
        let g = los_jacobian(&poly, &mounting, &free, s, l);
        let los =
            |cam: &dyn CameraModel, m: &Mounting| m.matrix().transpose() * cam.line_of_sight(s, l);
        for (k, col) in g.iter().enumerate() {
            let h = 1e-7;
            let (plus, minus) = if k < 3 {
                let mut a = mounting.as_array();
                let mut b = a;
                a[k] += h;
                b[k] -= h;
                (
                    los(&poly, &Mounting::from_array(&a)),
                    los(&poly, &Mounting::from_array(&b)),
                )
            } else {
                let v = poly.values();
                let (mut a, mut b) = (v.clone(), v);
                a[k - 3] += h;
                b[k - 3] -= h;
                let (mut pa, mut pb) = (poly.clone(), poly.clone());
                pa.set_values(&a).unwrap();
                pb.set_values(&b).unwrap();
                (los(&pa, &mounting), los(&pb, &mounting))
            };
            let fd = (plus - minus) / (2.0 * h);
            let norm = fd.norm().max(1e-12);
            for c in 0..3 {
                assert!(
                    (col[c] - fd[c]).abs() <= 1e-6 * norm + 1e-12,
                    "pixel ({s}, {l}) parameter {k} component {c}: analytic {} vs central difference {}",
                    col[c],
                    fd[c]
                );
            }
        }
    }
}

/// Dense per-observation Jacobians of a problem (rows × free) and of the attitude rotation.
fn dense(
    obs: &[Observation],
    poly: &PointingPolynomial,
    mounting: &Mounting,
    sigma_t: f64,
    sigma_att_arcsec: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let problem = CalibrationProblem::new(poly, sigma_t);
    let local = AttitudeNuisance::new(sigma_att_arcsec, sigma_t);
    let x = CalibrationProblem::start(mounting, poly);
    let np = x.len();
    let mut j = DMatrix::zeros(2 * obs.len(), np - 3);
    let mut je = DMatrix::zeros(2 * obs.len(), 3);
    let (mut r, mut jac, mut jl) = ([0.0; 2], vec![0.0; 2 * np], [0.0; 6]);
    for (i, o) in obs.iter().enumerate() {
        problem.jacobian(&x, o, &mut r, &mut jac).unwrap();
        local.local_jacobian(&x, o, &mut jl).unwrap();
        for row in 0..2 {
            for p in 3..np {
                j[(2 * i + row, p - 3)] = jac[row * np + p];
            }
            for e in 0..3 {
                je[(2 * i + row, e)] = jl[row * 3 + e];
            }
        }
    }
    (j, je)
}

/// Block-diagonal noise covariance `base² I + σ_att² J_ε J_εᵀ` within each image.
fn image_covariance(
    obs: &[Observation],
    je: &DMatrix<f64>,
    base: f64,
    sa_rad: f64,
) -> DMatrix<f64> {
    let n = 2 * obs.len();
    DMatrix::from_fn(n, n, |a, b| {
        let same = obs[a / 2].image == obs[b / 2].image;
        let mut v = if a == b { base * base } else { 0.0 };
        if same {
            v += sa_rad * sa_rad * je.row(a).dot(&je.row(b));
        }
        v
    })
}

#[test]
fn streamed_information_and_sandwich_equal_dense_generalised_least_squares() {
    let (obs, poly, mounting, _) = geometry(30);
    assert!(obs.len() > 100);
    let noise = paper_noise();
    let st = noise.centroid_sigma_px / poly.focal_px();
    let sa = (noise.attitude_sigma_arcsec / 3600.0).to_radians();

    // Whitened: Σ = I + σ_att² J_ε J_εᵀ; Fisher = Jᵀ Σ⁻¹ J.
    let (jw, jew) = dense(&obs, &poly, &mounting, st, noise.attitude_sigma_arcsec);
    let sigma_w = image_covariance(&obs, &jew, 1.0, sa);
    let fisher_dense = jw.transpose() * sigma_w.clone().cholesky().unwrap().solve(&jw);
    let (free, fisher) =
        fisher_information(&obs, &mounting, &poly, &noise, BoundParameters::Internal).unwrap();
    assert_eq!(free, (3..23).collect::<Vec<_>>());
    let scale = fisher_dense.amax();
    assert!(
        (&fisher - &fisher_dense).amax() <= 1e-9 * scale,
        "streamed Fisher information differs from the dense one by {:e} of {scale:e}",
        (&fisher - &fisher_dense).amax()
    );

    // Unit weights: (JᵀJ)⁻¹ Jᵀ Σ J (JᵀJ)⁻¹ with Σ in raw tangent units.
    let (ju, jeu) = dense(&obs, &poly, &mounting, 1.0, noise.attitude_sigma_arcsec);
    let sigma_u = image_covariance(&obs, &jeu, st, sa);
    let h = (ju.transpose() * &ju).try_inverse().unwrap();
    let sandwich_dense = &h * ju.transpose() * sigma_u * &ju * &h;
    let sandwich =
        unit_weight_covariance(&obs, &mounting, &poly, &noise, BoundParameters::Internal).unwrap();
    let scale = sandwich_dense.amax();
    assert!(
        (sandwich.covariance - &sandwich_dense).amax() <= 1e-8 * scale,
        "streamed sandwich differs from the dense one"
    );
    // The bound is below the unit-weight covariance in every direction.
    let crb =
        cramer_rao_covariance(&obs, &mounting, &poly, &noise, BoundParameters::Internal).unwrap();
    let diff = &sandwich_dense - &crb.covariance;
    let min_eig = diff.symmetric_eigenvalues().min();
    assert!(
        min_eig >= -1e-9 * scale,
        "sandwich − bound has eigenvalue {min_eig:e}"
    );
}

#[test]
fn without_attitude_noise_unit_weights_attain_the_bound() {
    let (obs, poly, mounting, _) = geometry(100);
    let noise = NoiseModel {
        centroid_sigma_px: 0.3,
        attitude_sigma_arcsec: 0.0,
    };
    let crb =
        cramer_rao_covariance(&obs, &mounting, &poly, &noise, BoundParameters::Internal).unwrap();
    let unit =
        unit_weight_covariance(&obs, &mounting, &poly, &noise, BoundParameters::Internal).unwrap();
    let scale = crb.covariance.amax();
    assert!((crb.covariance - unit.covariance).amax() <= 1e-9 * scale);
}

#[test]
fn paper_geometry_gives_the_numbers_of_spec_section_7() {
    // docs/spec.md §7: bound ≈ 0.14" RMS (worst ≈ 0.24"), unit weights ≈ 0.24" RMS (worst ≈ 0.75").
    let (obs, poly, mounting, scenario) = geometry(1000);
    let truth = scenario.true_camera();
    let b = accuracy_bound(&obs, &truth, &mounting, &paper_noise(), 3, 1000).unwrap();
    let (w, u) = (b.bound.stats, b.unit_weight.stats);
    eprintln!("bound {w:?}\nunit {u:?}\njoint {:?}", b.bound_joint);
    assert_relative_eq!(w.rms_arcsec, 0.14, max_relative = 0.1);
    assert_relative_eq!(w.expected_max_arcsec, 0.24, max_relative = 0.1);
    assert_relative_eq!(u.rms_arcsec, 0.24, max_relative = 0.1);
    assert_relative_eq!(u.expected_max_arcsec, 0.75, max_relative = 0.1);
    // Mounting free: the three mounting directions are unseen (a polynomial change does the
    // same), and the map bound does not change.
    assert_eq!(b.joint_dropped_directions, 3);
    assert_relative_eq!(b.bound_joint.rms_arcsec, w.rms_arcsec, max_relative = 0.01);
    // Images with at least one star (a few of the sequence have none).
    assert_eq!(poly.values().len(), 20);
    assert!(b.images > 950 && b.images <= 1000, "{}", b.images);
}

#[test]
fn bound_and_sandwich_predict_the_monte_carlo_scatter() {
    // 30 seeds of a 200-image E2: the quadratic mean over seeds of the map RMS against the
    // predictions. Its sampling error is about 6 % (RMS² of one run has few effective
    // degrees of freedom), so 25 % is a 4σ tolerance on an efficient estimator.
    let scenario = Scenario::paper();
    let mut cfg = McConfig::paper(&scenario);
    cfg.seeds = 30;
    cfg.images = 200;
    cfg.curve = false;
    cfg.draws = 300;
    let r = monte_carlo(&scenario, catalog(), &cfg, &no_progress).unwrap();
    eprintln!(
        "weighted {:.4} vs bound {:.4}; unit {:.4} vs sandwich {:.4}",
        r.weighted.map_rms.quadratic_mean,
        r.prediction.bound.stats.rms_arcsec,
        r.unit.map_rms.quadratic_mean,
        r.prediction.unit_weight.stats.rms_arcsec
    );
    assert_eq!(r.weighted.per_seed.len(), 30);
    assert_relative_eq!(r.weighted_rms_over_bound, 1.0, max_relative = 0.25);
    assert_relative_eq!(r.unit_rms_over_prediction, 1.0, max_relative = 0.25);
    assert!(
        r.unit_over_weighted_rms > 1.4,
        "{}",
        r.unit_over_weighted_rms
    );
    // The cubic reproduces the strict truth far below the noise.
    assert!(r.noise_free_map.max_arcsec < 0.01);
}

#[test]
fn e2_attitude_aware_is_within_1p1_of_the_bound_over_50_seeds() {
    // The accuracy claim on the paper's E2 setup itself: 50 seeds of 1000 images, stepwise from
    // the ground values. The quadratic mean of the map RMS over seeds is what the bound
    // predicts in closed form; 50 seeds pin it to about ±7 %. Measured: 0.969x the bound,
    // the paper's unit weights 1.73x navcal's.
    let scenario = Scenario::paper();
    let mut cfg = McConfig::paper(&scenario);
    cfg.seeds = 50;
    cfg.images = 1000;
    cfg.curve = false;
    cfg.draws = 300;
    let r = monte_carlo(&scenario, catalog(), &cfg, &no_progress).unwrap();
    let navcal = r.weighted.map_rms.quadratic_mean;
    let paper = r.unit.map_rms.quadratic_mean;
    let bound = r.prediction.bound.stats.rms_arcsec;
    let ratio = navcal / bound;
    assert!(
        (0.85..=1.1).contains(&ratio),
        "navcal {navcal:.4}\" against the bound {bound:.4}\": {ratio:.3}x"
    );
    assert!(
        paper / navcal > 1.4,
        "unit weights {paper:.4}\" are not clearly worse than navcal's {navcal:.4}\""
    );
}
