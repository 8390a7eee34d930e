//! Independent check of the paper's method: the numbers navcal's streaming
//! implementation produces must be exactly those of the least-squares problem docs/spec.md §4
//! defines. Here the same problem is re-derived from docs/spec.md's formulas alone — its own
//! attitude matrix (eq. 9), mounting (eq. 10), tangents, monomials (eq. 11) in raw centred
//! pixels — and solved densely (all rows in memory, QR for the linear internal step,
//! Gauss-Newton with a finite-difference Jacobian for the external step). The two must
//! agree to 1e-6" on the focal-plane lines of sight.

#![allow(clippy::needless_range_loop)] // index loops read like the matrix algebra they implement

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use navcal_estimator::{GaussNewton, SliceSource};
use navcal_lab::judge::first_images;
use navcal_models::camera::CameraModel;
use navcal_models::Observation;
use navcal_pipeline::{calibrate, starting_camera, CalibrateConfig, ModelChoice};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;

/// docs/spec.md §2 eq. 9 written out.
fn attitude(q: [f64; 4]) -> Matrix3<f64> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [a, b, c, d] = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
    Matrix3::new(
        a * a + b * b - c * c - d * d,
        2.0 * (b * c + a * d),
        2.0 * (b * d - a * c),
        2.0 * (b * c - a * d),
        a * a - b * b + c * c - d * d,
        2.0 * (c * d + a * b),
        2.0 * (b * d + a * c),
        2.0 * (c * d - a * b),
        a * a - b * b - c * c + d * d,
    )
}

/// docs/spec.md §2 eq. 10 written out.
fn mounting(p: f64, r: f64, y: f64) -> Matrix3<f64> {
    let ry = Matrix3::new(p.cos(), 0.0, -p.sin(), 0.0, 1.0, 0.0, p.sin(), 0.0, p.cos());
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos());
    let rz = Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0);
    ry * rx * rz.transpose()
}

/// Eq. 11 monomials in raw centred pixels.
fn monomials(s: f64, l: f64) -> [f64; 10] {
    let x = s - 255.5;
    let y = l - 255.5;
    [
        1.0,
        x,
        y,
        x * y,
        x * x,
        y * y,
        x * x * y,
        x * y * y,
        x * x * x,
        y * y * y,
    ]
}

fn star_tangents(m: &Matrix3<f64>, o: &Observation) -> (f64, f64) {
    let u = m * attitude(o.attitude.q) * o.star;
    (-u.x / u.z, -u.y / u.z)
}

/// Dense internal step: least squares of the 20 raw coefficients by QR.
fn dense_internal(obs: &[Observation], m: &Matrix3<f64>) -> (DVector<f64>, DVector<f64>) {
    let n = obs.len();
    let mut a = DMatrix::zeros(n, 10);
    let mut tx = DVector::zeros(n);
    let mut ty = DVector::zeros(n);
    for (i, o) in obs.iter().enumerate() {
        let mo = monomials(o.s, o.l);
        // Column scaling only for the solve's conditioning; undone below.
        for k in 0..10 {
            a[(i, k)] = mo[k];
        }
        let (px, py) = star_tangents(m, o);
        tx[i] = px;
        ty[i] = py;
    }
    let scale: Vec<f64> = (0..10).map(|k| a.column(k).norm()).collect();
    for k in 0..10 {
        let s = scale[k];
        a.column_mut(k).scale_mut(1.0 / s);
    }
    let qr = a.qr();
    let solve = |b: &DVector<f64>| {
        let qtb = qr.q().transpose() * b;
        let mut c = qr.r().solve_upper_triangular(&qtb).expect("full rank");
        for k in 0..10 {
            c[k] /= scale[k];
        }
        c
    };
    (solve(&tx), solve(&ty))
}

fn poly_los(ax: &DVector<f64>, ay: &DVector<f64>, s: f64, l: f64) -> Vector3<f64> {
    let mo = monomials(s, l);
    let tx: f64 = (0..10).map(|k| ax[k] * mo[k]).sum();
    let ty: f64 = (0..10).map(|k| ay[k] * mo[k]).sum();
    Vector3::new(-tx, -ty, 1.0).normalize()
}

/// Dense external step: Gauss-Newton on eq. 14 with a central-difference Jacobian.
fn dense_external(
    obs: &[Observation],
    ax: &DVector<f64>,
    ay: &DVector<f64>,
    mut th: [f64; 3],
) -> [f64; 3] {
    let meas: Vec<(f64, f64)> = obs
        .iter()
        .map(|o| {
            let u = poly_los(ax, ay, o.s, o.l);
            (-u.x / u.z, -u.y / u.z)
        })
        .collect();
    let resid = |th: &[f64; 3]| {
        let m = mounting(th[0], th[1], th[2]);
        let mut r = DVector::zeros(2 * obs.len());
        for (i, o) in obs.iter().enumerate() {
            let (px, py) = star_tangents(&m, o);
            r[2 * i] = px - meas[i].0;
            r[2 * i + 1] = py - meas[i].1;
        }
        r
    };
    for _ in 0..30 {
        let r = resid(&th);
        let mut j = DMatrix::zeros(r.len(), 3);
        for k in 0..3 {
            let h = 1e-6;
            let (mut tp, mut tm) = (th, th);
            tp[k] += h;
            tm[k] -= h;
            let d = (resid(&tp) - resid(&tm)) / (2.0 * h);
            j.set_column(k, &d);
        }
        let step = (j.transpose() * &j)
            .cholesky()
            .expect("external normals are positive definite")
            .solve(&(-(j.transpose() * &r)));
        for k in 0..3 {
            th[k] += step[k];
        }
        if step.amax() < 1e-14 {
            break;
        }
    }
    th
}

fn map_diff_arcsec(
    cam: &dyn CameraModel,
    m_est: &Matrix3<f64>,
    ax: &DVector<f64>,
    ay: &DVector<f64>,
    m_dense: &Matrix3<f64>,
) -> f64 {
    cam.detector()
        .grid(8)
        .iter()
        .map(|&(s, l)| {
            let u = m_est.transpose() * cam.line_of_sight(s, l);
            let v = m_dense.transpose() * poly_los(ax, ay, s, l);
            u.cross(&v).norm().atan2(u.dot(&v)).to_degrees() * 3600.0
        })
        .fold(0.0, f64::max)
}

fn paper_data(images: usize) -> (Vec<Observation>, navcal_sim::simulate::Truth) {
    let mut sc = Scenario::paper();
    sc.images = images;
    sc.catalog.count = 600_000;
    sc.check.images = 5;
    let cat = sc.catalog.build().unwrap();
    let sim = simulate(&sc, &cat).unwrap();
    (sim.calibration_observations(), sim.truth)
}

#[test]
fn internal_only_equals_an_independent_dense_solve() {
    let (obs, truth) = paper_data(400);
    let obs = first_images(&obs, 400);
    let cam0 = starting_camera(truth.ground.model().as_ref(), ModelChoice::polynomial(3)).unwrap();
    let true_m = truth.true_mounting();
    let mut cfg = CalibrateConfig::paper();
    cfg.scheme = navcal_models::schemes::internal_only();
    let run = calibrate(&true_m, cam0.as_ref(), SliceSource::new(obs), &cfg).unwrap();
    let m = mounting(true_m.pitch, true_m.roll, true_m.yaw);
    let (ax, ay) = dense_internal(obs, &m);
    let d = map_diff_arcsec(run.internal.as_ref(), &run.mounting.matrix(), &ax, &ay, &m);
    assert!(
        d < 1e-6,
        "streaming vs dense internal step differ by {d:e} arcsec"
    );
    // The raw coefficients agree too (paper convention).
    let (rx, _) = run
        .internal
        .as_any()
        .downcast_ref::<navcal_models::camera::PointingPolynomial>()
        .unwrap()
        .raw_coefficients();
    approx::assert_relative_eq!(rx[1], ax[1], max_relative = 1e-9);
}

#[test]
fn stepwise_equals_an_independent_dense_solve() {
    let (obs, truth) = paper_data(300);
    let cam0 = starting_camera(truth.ground.model().as_ref(), ModelChoice::polynomial(3)).unwrap();
    let m0 = truth.ground.mounting();
    // The paper's ε (1e-9 on the scaled step) leaves the external angles ~1e-6" short of
    // the optimum, since Gauss-Newton converges only linearly on a problem with residuals;
    // the comparison is about the optimum, so both sides iterate to rounding.
    let mut cfg = CalibrateConfig::paper();
    cfg.solver = Box::new(GaussNewton {
        max_iterations: 100,
        step_tolerance: 1e-14,
        cost_tolerance: 1e-15,
    });
    let run = calibrate(&m0, cam0.as_ref(), SliceSource::new(&obs), &cfg).unwrap();
    // Dense: the fitted ground polynomial (navcal's start, re-expressed in raw form), then
    // the external step, then the internal step at those angles.
    let (ax0, ay0) = {
        let p = cam0
            .as_any()
            .downcast_ref::<navcal_models::camera::PointingPolynomial>()
            .unwrap();
        let (a, b) = p.raw_coefficients();
        (DVector::from_vec(a), DVector::from_vec(b))
    };
    let th = dense_external(&obs, &ax0, &ay0, [m0.pitch, m0.roll, m0.yaw]);
    // The rotation about the boresight is weakly observed on a 0.3° field: the smallest
    // eigenvalue of the external normals is ~3e-6 of the largest here, so a gradient known
    // to rounding (~1e-14) fixes the optimum along that direction only to ~1e-11 rad
    // (~2e-6"). Both solvers sit at the optimum to that floor; the line of sight per pixel,
    // which is what the calibration delivers, is compared to 1e-6" below.
    for k in 0..3 {
        let d = (th[k] - run.mounting.as_array()[k]).abs().to_degrees() * 3600.0;
        assert!(d < 2e-5, "external angle {k} differs by {d:e} arcsec");
    }
    let m = mounting(th[0], th[1], th[2]);
    let (ax, ay) = dense_internal(&obs, &m);
    let d = map_diff_arcsec(run.internal.as_ref(), &run.mounting.matrix(), &ax, &ay, &m);
    assert!(
        d < 1e-6,
        "streaming vs dense stepwise differ by {d:e} arcsec"
    );
}
