//! Camera models of docs/spec.md §3: Jacobians against central finite differences, the Newton
//! inverse over the whole detector (docs/spec.md §7 grid, paper's true parameters), strict ≡
//! pinhole without rotations/distortion, the cubic fitted to the true strict model, the
//! raw ↔ scaled coefficient conventions, and serde round trips by kind (JSON and TOML).

use approx::{assert_abs_diff_eq, assert_relative_eq};
use nalgebra::Vector3;
use navcal_models::camera::polynomial::{exponents, monomials_scaled, n_terms, MAX_DEGREE};
use navcal_models::camera::{fit_polynomial, ModelError, INVERSE_TOLERANCE_PX};
use navcal_models::frames::paper_detector;
use navcal_models::{CameraModel, Pinhole, PointingPolynomial, StrictCamera};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

fn paper_pinhole() -> Pinhole {
    Pinhole::new(paper_detector(), 2095.0, -3.0, 2.0)
}

fn true_cubic() -> PointingPolynomial {
    fit_polynomial(&StrictCamera::paper_truth(), 3, 8).expect("fit")
}

/// A strict model with every parameter away from its special value, so no Jacobian column
/// is tested only at a point where it happens to vanish.
fn perturbed_strict() -> StrictCamera {
    StrictCamera {
        phi_deg: 0.02,
        omega_deg: -0.015,
        kappa_deg: 0.5,
        scale: 1.0002,
        k1: -4e-8,
        ..StrictCamera::paper_truth()
    }
}

/// Pixels where Jacobians are checked: corners, centre, edges and seeded random points.
fn probe_pixels() -> Vec<(f64, f64)> {
    let mut v = vec![
        (0.0, 0.0),
        (511.0, 0.0),
        (0.0, 511.0),
        (511.0, 511.0),
        (255.5, 255.5),
        (252.5, 257.5),
        (100.0, 400.0),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        v.push((rng.gen_range(0.0..511.0), rng.gen_range(0.0..511.0)));
    }
    v
}

/// Worst relative error of the parameter Jacobian against central differences with
/// steps of 1e-2 parameter scales, per entry pair (∂tx, ∂ty): `‖analytic − fd‖` must be
/// below 1e-6 of `max(‖analytic‖, 1e-3 · largest ‖analytic‖ of that column)`. The floor
/// only matters where a column nearly vanishes (∂t/∂f at the principal point, where the
/// difference quotient is pure rounding).
fn param_jacobian_error(model: &dyn CameraModel) -> f64 {
    let params = model.parameters();
    let n = params.len();
    let x0 = model.values();
    assert_eq!(x0.len(), n);
    let pixels = probe_pixels();
    let mut analytic = Vec::new();
    let mut numeric = Vec::new();
    let mut jac = vec![f64::NAN; 2 * n];
    for &(s, l) in &pixels {
        let t = model.tangents_with_jacobian(s, l, &mut jac);
        let t_plain = model.tangents(s, l);
        assert_relative_eq!(t.x, t_plain.x, max_relative = 1e-15, epsilon = 1e-300);
        assert_relative_eq!(t.y, t_plain.y, max_relative = 1e-15, epsilon = 1e-300);
        for k in 0..n {
            let h = params[k].scale * 1e-2;
            let mut m = model.clone_box();
            let mut xp = x0.clone();
            xp[k] += h;
            m.set_values(&xp).unwrap();
            let tp = m.tangents(s, l);
            let mut xm = x0.clone();
            xm[k] -= h;
            m.set_values(&xm).unwrap();
            let tm = m.tangents(s, l);
            numeric.push((tp - tm) / (2.0 * h));
            analytic.push(nalgebra::Vector2::new(jac[k], jac[n + k]));
        }
    }
    let mut worst = 0.0f64;
    for k in 0..n {
        let col_max = (0..pixels.len())
            .map(|p| analytic[p * n + k].norm())
            .fold(0.0, f64::max);
        assert!(
            col_max > 0.0,
            "{}: d t/d {} vanishes everywhere",
            model.kind(),
            params[k].name
        );
        for (p, &(s, l)) in pixels.iter().enumerate() {
            let (an, fd) = (analytic[p * n + k], numeric[p * n + k]);
            let rel = (an - fd).norm() / an.norm().max(1e-3 * col_max);
            assert!(
                rel < 1e-6,
                "{} d t/d {} at ({s}, {l}): analytic {an:?} fd {fd:?} rel {rel:.3e}",
                model.kind(),
                params[k].name
            );
            worst = worst.max(rel);
        }
    }
    worst
}

/// Worst relative error of the pixel Jacobian (matrix norm) against central differences.
fn pixel_jacobian_error(model: &dyn CameraModel) -> f64 {
    let h = 1e-3;
    let mut worst = 0.0f64;
    for (s, l) in probe_pixels() {
        let j = model.pixel_jacobian(s, l);
        let ds = (model.tangents(s + h, l) - model.tangents(s - h, l)) / (2.0 * h);
        let dl = (model.tangents(s, l + h) - model.tangents(s, l - h)) / (2.0 * h);
        let fd = nalgebra::Matrix2::new(ds.x, dl.x, ds.y, dl.y);
        let rel = (j - fd).norm() / j.norm();
        assert!(
            rel < 1e-6,
            "{} pixel Jacobian at ({s}, {l}): rel {rel:.3e}",
            model.kind()
        );
        worst = worst.max(rel);
    }
    worst
}

fn random_polynomial(degree: u32, seed: u64) -> PointingPolynomial {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = n_terms(degree);
    // Linear terms of a camera (≈ hx/F) plus small higher-order ones.
    let mut ax: Vec<f64> = (0..n).map(|_| rng.gen_range(-1e-5..1e-5)).collect();
    let mut ay: Vec<f64> = (0..n).map(|_| rng.gen_range(-1e-5..1e-5)).collect();
    ax[1] = 2.5e-3;
    ay[2] = 2.5e-3;
    PointingPolynomial::from_scaled(paper_detector(), degree, ax, ay).unwrap()
}

#[test]
fn parameter_and_pixel_jacobians_match_finite_differences() {
    let mut models: Vec<Box<dyn CameraModel>> = vec![
        Box::new(paper_pinhole()),
        Box::new(StrictCamera::paper_truth()),
        Box::new(perturbed_strict()),
        Box::new(true_cubic()),
    ];
    for d in 1..=MAX_DEGREE {
        models.push(Box::new(random_polynomial(d, 100 + d as u64)));
    }
    for m in &models {
        let ep = param_jacobian_error(m.as_ref());
        let ex = pixel_jacobian_error(m.as_ref());
        println!(
            "{:>10} ({} params): max rel error d t/d params {ep:.2e}, d t/d pixel {ex:.2e}",
            m.kind(),
            m.parameters().len()
        );
    }
}

/// Max inverse∘forward error (px) over the docs/spec.md §7 grid.
fn inverse_error(model: &dyn CameraModel) -> f64 {
    let mut worst = 0.0f64;
    for (s, l) in model.detector().grid(8) {
        let u = model.line_of_sight(s, l);
        let p = model
            .project(&u)
            .unwrap_or_else(|e| panic!("{} at ({s}, {l}): {e}", model.kind()));
        worst = worst.max(((p.x - s).powi(2) + (p.y - l).powi(2)).sqrt());
    }
    worst
}

#[test]
fn inverse_of_forward_is_identity_over_the_detector() {
    let models: Vec<Box<dyn CameraModel>> = vec![
        Box::new(paper_pinhole()),
        Box::new(StrictCamera::paper_truth()),
        Box::new(perturbed_strict()),
        Box::new(true_cubic()),
        Box::new(fit_polynomial(&StrictCamera::paper_truth(), 5, 8).unwrap()),
    ];
    for m in &models {
        let e = inverse_error(m.as_ref());
        println!(
            "{:>10}: max |project(los(s,l)) - (s,l)| = {e:.2e} px",
            m.kind()
        );
        assert!(e < INVERSE_TOLERANCE_PX, "{}: {e:.3e} px", m.kind());
    }
}

#[test]
fn inverse_fails_loudly() {
    let strict = StrictCamera::paper_truth();
    assert!(matches!(
        strict.project(&Vector3::new(0.0, 0.0, -1.0)),
        Err(ModelError::BehindCamera(_))
    ));
    assert!(matches!(
        strict.project(&Vector3::new(f64::NAN, 0.0, 1.0)),
        Err(ModelError::BehindCamera(_))
    ));
    // tx = 1e-3 (u² + 0.1 u) never goes below −2.5e-6: a direction asking for
    // tx = −1e-3 has no pixel, and the inverse must say so instead of returning one.
    let mut ax = vec![0.0; 6];
    ax[1] = 1e-4;
    ax[4] = 1e-3;
    let mut ay = vec![0.0; 6];
    ay[2] = 2.5e-3;
    let folded = PointingPolynomial::from_scaled(paper_detector(), 2, ax, ay).unwrap();
    let u = Vector3::new(1e-3, 0.0, 1.0);
    match folded.project(&u) {
        Err(ModelError::NoConvergence { .. }) | Err(ModelError::Invalid(_)) => {}
        other => panic!("expected an error, got {other:?}"),
    }
    // A strong barrel correction (k1 = 1e-5 px⁻²) is still invertible, onto a pixel far
    // off the detector beyond the fold; the inverse finds a pixel that maps back.
    let strong = StrictCamera {
        k1: 1e-5,
        ..StrictCamera::new(paper_detector(), 2100.0, 0.0, 0.0)
    };
    let u = Vector3::new(-300.0 / 1e5, 0.0, 1.0);
    let p = strong.project(&u).unwrap();
    let t = strong.tangents(p.x, p.y);
    assert_abs_diff_eq!(t.x, 3e-3, epsilon = 1e-17);
    assert_abs_diff_eq!(t.y, 0.0, epsilon = 1e-17);
}

#[test]
fn strict_without_rotation_or_distortion_is_the_pinhole() {
    let pin = paper_pinhole();
    let strict = StrictCamera::new(paper_detector(), 2095.0, -3.0, 2.0);
    let mut worst = 0.0f64;
    let mut js = vec![0.0; 20];
    let mut jp = vec![0.0; 6];
    for (s, l) in paper_detector().grid(8) {
        let ts = strict.tangents_with_jacobian(s, l, &mut js);
        let tp = pin.tangents_with_jacobian(s, l, &mut jp);
        let rel = (ts - tp).norm() / tp.norm();
        worst = worst.max(rel);
        assert!(rel < 1e-12, "({s}, {l}): {rel:.3e}");
        // The shared parameters x0, y0, f have the same derivatives.
        for row in 0..2 {
            for k in 0..3 {
                assert_relative_eq!(
                    js[10 * row + k],
                    jp[3 * row + k],
                    max_relative = 1e-12,
                    epsilon = 1e-20
                );
            }
        }
        assert_relative_eq!(
            strict.pixel_jacobian(s, l),
            pin.pixel_jacobian(s, l),
            max_relative = 1e-12,
            epsilon = 1e-20
        );
    }
    println!("strict(0) vs pinhole: max relative tangent difference {worst:.2e}");
    assert_relative_eq!(strict.focal_px(), pin.focal_px(), max_relative = 1e-12);
}

#[test]
fn strict_parameters_and_constructors() {
    let t = StrictCamera::paper_truth();
    let names: Vec<String> = t.parameters().into_iter().map(|p| p.name).collect();
    assert_eq!(
        names,
        ["x0", "y0", "f", "phi", "omega", "kappa", "scale", "k1", "p1", "p2"]
    );
    // λ has its own group (degenerate with f, see strict.rs); the rest are `internal`.
    assert!(t.parameters().iter().all(|p| p.group
        == if p.name == "scale" {
            "internal-scale"
        } else {
            "internal"
        }));
    let v = t.values();
    let want = [
        -3.0,
        2.0,
        2095.0,
        9e-4f64.to_radians(),
        (-6e-4f64).to_radians(),
        1e-3f64.to_radians(),
        1.0,
        6e-8,
        5e-7,
        6e-7,
    ];
    for (a, b) in v.iter().zip(want) {
        assert_relative_eq!(*a, b, max_relative = 1e-15);
    }
    let mut m = StrictCamera::paper_initial();
    assert_eq!(
        m.values(),
        vec![0.0, 0.0, 2100.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    );
    m.set_values(&v).unwrap();
    for (a, b) in m.values().iter().zip(&v) {
        assert_relative_eq!(*a, *b, max_relative = 1e-15);
    }
    assert_relative_eq!(m.phi_deg, 9e-4, max_relative = 1e-15);
    assert!(matches!(
        m.set_values(&v[..9]),
        Err(ModelError::ParameterCount {
            want: 10,
            got: 9,
            ..
        })
    ));
    let mut bad = v.clone();
    bad[2] = -1.0;
    assert!(matches!(m.set_values(&bad), Err(ModelError::Invalid(_))));
    assert_relative_eq!(m.focal_mm, 2095.0); // unchanged by the rejected update
}

#[test]
fn cubic_fitted_to_true_strict_model_reproduces_it() {
    let strict = StrictCamera::paper_truth();
    let cubic = true_cubic();
    // Evaluate off the fitting grid as well as on it.
    let mut pts = paper_detector().grid(3);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    pts.extend((0..2000).map(|_| (rng.gen_range(0.0..511.0), rng.gen_range(0.0..511.0))));
    let mut worst = 0.0f64;
    for &(s, l) in &pts {
        let a = strict.line_of_sight(s, l);
        let b = cubic.line_of_sight(s, l);
        worst = worst.max(a.cross(&b).norm().atan2(a.dot(&b)));
    }
    println!(
        "cubic vs true strict: max angle {:.3e} arcsec",
        worst / ARCSEC
    );
    assert!(worst < 1e-3 * ARCSEC, "{} arcsec", worst / ARCSEC);

    let f_px = 2095.0 / 0.021;
    let (ax, ay) = cubic.raw_coefficients();
    let rel_x = (ax[1] * f_px - 1.0).abs();
    let rel_y = (ay[2] * f_px - 1.0).abs();
    println!(
        "raw a1 = {:.6e} (1/F = {:.6e}, rel {rel_x:.2e}); b2 rel {rel_y:.2e}",
        ax[1],
        1.0 / f_px
    );
    assert!(rel_x < 1e-3 && rel_y < 1e-3);
    // The radial term loads x·y² in tx (a7) more than x²·y (a6), as docs/spec.md §7 notes.
    assert!(ax[7].abs() > 10.0 * ax[6].abs());

    // Lower degrees cannot absorb the ~3 px of distortion at the corners; higher ones fit
    // at least as well as the cubic.
    let err = |d: u32| {
        let p = fit_polynomial(&strict, d, 8).unwrap();
        pts.iter()
            .map(|&(s, l)| {
                let (a, b) = (strict.line_of_sight(s, l), p.line_of_sight(s, l));
                a.cross(&b).norm().atan2(a.dot(&b))
            })
            .fold(0.0, f64::max)
            / ARCSEC
    };
    let e: Vec<f64> = (1..=5).map(err).collect();
    let shown: Vec<String> = e.iter().map(|v| format!("{v:.3e}")).collect();
    println!("fit error by degree 1..5 (arcsec): {}", shown.join(", "));
    assert!(e[0] > 1.0 && e[1] > 0.1);
    assert!(e[3] < 1e-3 && e[4] < 1e-3);
}

#[test]
fn polynomial_terms_and_degrees() {
    assert_eq!(
        (1..=5).map(n_terms).collect::<Vec<_>>(),
        vec![3, 6, 10, 15, 21]
    );
    assert_eq!(exponents(1), vec![(0, 0), (1, 0), (0, 1)]);
    assert_eq!(
        exponents(3),
        vec![
            (0, 0),
            (1, 0),
            (0, 1),
            (1, 1),
            (2, 0),
            (0, 2),
            (2, 1),
            (1, 2),
            (3, 0),
            (0, 3)
        ]
    );
    assert_eq!(exponents(4)[10..], [(3, 1), (2, 2), (1, 3), (4, 0), (0, 4)]);
    assert!(exponents(0).is_empty() && exponents(6).is_empty());
    // Each degree's term list: ascending total degree, each monomial once.
    for d in 1..=MAX_DEGREE {
        let e = exponents(d);
        assert_eq!(e.len(), n_terms(d));
        assert!(e.windows(2).all(|w| w[0].0 + w[0].1 <= w[1].0 + w[1].1));
        let mut sorted = e.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), e.len());
        assert!(e.iter().all(|&(i, j)| i + j <= d));
    }
    // Monomials (the degree-3 fast path included) equal u^i v^j in term order.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for d in 1..=MAX_DEGREE {
        let p = PointingPolynomial::new(paper_detector(), d).unwrap();
        assert_eq!(p.values(), vec![0.0; 2 * n_terms(d)]);
        assert_eq!(p.parameters().len(), 2 * n_terms(d));
        assert_eq!(p.parameters()[n_terms(d)].name, "ay0");
        for _ in 0..50 {
            let (s, l) = (rng.gen_range(0.0..511.0), rng.gen_range(0.0..511.0));
            let mut m = [0.0; 21];
            p.monomials(s, l, &mut m);
            let (u, v) = ((s - 255.5) / 255.5, (l - 255.5) / 255.5);
            for (k, &(i, j)) in exponents(d).iter().enumerate() {
                assert_relative_eq!(
                    m[k],
                    u.powi(i as i32) * v.powi(j as i32),
                    max_relative = 1e-14,
                    epsilon = 1e-300
                );
            }
            let mut m2 = [0.0; 21];
            monomials_scaled(d, u, v, &mut m2);
            assert_eq!(m[..n_terms(d)], m2[..n_terms(d)]);
        }
    }
    for bad in [0, 6] {
        assert!(matches!(
            PointingPolynomial::new(paper_detector(), bad),
            Err(ModelError::Degree { got: Some(b), .. }) if b == bad
        ));
        assert!(PointingPolynomial::from_raw(paper_detector(), bad, &[], &[]).is_err());
        assert!(fit_polynomial(&paper_pinhole(), bad, 8).is_err());
    }
    let mut p = PointingPolynomial::new(paper_detector(), 3).unwrap();
    assert!(matches!(
        p.set_values(&[0.0; 19]),
        Err(ModelError::ParameterCount {
            want: 20,
            got: 19,
            ..
        })
    ));
    assert!(PointingPolynomial::from_raw(paper_detector(), 3, &[0.0; 9], &[0.0; 10]).is_err());
    // A one-row grid does not determine y terms.
    let thin = Pinhole::new(
        navcal_models::Detector {
            width: 512,
            height: 2,
            pixel_pitch_mm: 0.021,
        },
        2100.0,
        0.0,
        0.0,
    );
    assert!(fit_polynomial(&thin, 3, 8).is_err());
}

#[test]
fn raw_and_scaled_coefficients_agree() {
    let det = paper_detector();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    for d in 1..=MAX_DEGREE {
        let p = random_polynomial(d, 200 + d as u64);
        let (ax, ay) = p.raw_coefficients();
        let back = PointingPolynomial::from_raw(det, d, &ax, &ay).unwrap();
        for (a, b) in back.values().iter().zip(p.values()) {
            assert_relative_eq!(*a, b, max_relative = 1e-15, epsilon = 1e-300);
        }
        // Evaluating the raw coefficients on centred pixel coordinates (the paper's
        // convention) gives the model's tangents.
        for _ in 0..100 {
            let (s, l) = (rng.gen_range(0.0..511.0), rng.gen_range(0.0..511.0));
            let (x, y) = det.centred(s, l);
            let eval = |c: &[f64]| -> f64 {
                exponents(d)
                    .iter()
                    .zip(c)
                    .map(|(&(i, j), a)| a * x.powi(i as i32) * y.powi(j as i32))
                    .sum()
            };
            let t = p.tangents(s, l);
            assert_abs_diff_eq!(eval(&ax), t.x, epsilon = 1e-17);
            assert_abs_diff_eq!(eval(&ay), t.y, epsilon = 1e-17);
        }
    }
    // The fitted pinhole is exactly linear: raw a0 = −x0/F, a1 = 1/F, others ≈ 0.
    let pin = paper_pinhole();
    let lin = fit_polynomial(&pin, 3, 8).unwrap();
    let (ax, ay) = lin.raw_coefficients();
    let f = pin.focal_px();
    assert_relative_eq!(ax[0], 3.0 / f, max_relative = 1e-10);
    assert_relative_eq!(ay[0], -2.0 / f, max_relative = 1e-10);
    assert_relative_eq!(ax[1], 1.0 / f, max_relative = 1e-10);
    assert_relative_eq!(ay[2], 1.0 / f, max_relative = 1e-10);
    for k in [2, 3, 4, 5, 6, 7, 8, 9] {
        assert_abs_diff_eq!(
            ax[k] * 255.5f64.powi(exponents(3)[k].0 as i32 + exponents(3)[k].1 as i32),
            0.0,
            epsilon = 1e-15
        );
    }
}

fn models_for_serde() -> Vec<Box<dyn CameraModel>> {
    vec![
        Box::new(paper_pinhole()),
        Box::new(StrictCamera::paper_truth()),
        Box::new(true_cubic()),
        Box::new(random_polynomial(5, 77)),
    ]
}

/// Distance in units in the last place.
fn ulps(a: f64, b: f64) -> u64 {
    let key = |v: f64| {
        let i = v.to_bits() as i64;
        if i < 0 {
            i64::MIN - i
        } else {
            i
        }
    };
    key(a).abs_diff(key(b))
}

/// Largest ulp difference between two models' values; kind, detector equal.
fn model_ulps(a: &dyn CameraModel, b: &dyn CameraModel) -> u64 {
    assert_eq!(a.kind(), b.kind());
    assert_eq!(a.detector(), b.detector());
    let (va, vb) = (a.values(), b.values());
    assert_eq!(va.len(), vb.len());
    va.iter().zip(&vb).map(|(x, y)| ulps(*x, *y)).max().unwrap()
}

fn assert_same_model(a: &dyn CameraModel, b: &dyn CameraModel) {
    assert_eq!(
        model_ulps(a, b),
        0,
        "{}: {:?} vs {:?}",
        a.kind(),
        a.values(),
        b.values()
    );
    for (s, l) in probe_pixels() {
        assert_eq!(a.tangents(s, l), b.tangents(s, l));
    }
}

#[test]
fn serde_round_trip_json_and_toml_by_kind() {
    let mut json_worst_ulps = 0;
    for m in models_for_serde() {
        let json = serde_json::to_string(&m).unwrap();
        assert!(
            json.contains(&format!("\"model\":\"{}\"", m.kind())),
            "{json}"
        );
        let back: Box<dyn CameraModel> = serde_json::from_str(&json).unwrap();
        // serde_json without its `float_roundtrip` feature may parse a float 1 ulp off;
        // with the feature the trip is exact. Either way no more than 1 ulp.
        let u = model_ulps(m.as_ref(), back.as_ref());
        json_worst_ulps = json_worst_ulps.max(u);
        assert!(u <= 1, "{}: JSON trip moved a value by {u} ulp", m.kind());

        let toml_text = toml::to_string(&m).unwrap();
        assert!(
            toml_text.contains(&format!("model = \"{}\"", m.kind())),
            "{toml_text}"
        );
        let back: Box<dyn CameraModel> = toml::from_str(&toml_text).unwrap();
        assert_same_model(m.as_ref(), back.as_ref());
        assert_eq!(toml::to_string(&back).unwrap(), toml_text);
    }
    println!("JSON round trip: worst {json_worst_ulps} ulp; TOML: exact");
    // A hand-written strict camera in file units, as docs/spec.md §9's tables.
    let text = r#"
model = "strict"
focal_mm = 2095.0
x0_px = -3.0
y0_px = 2.0
phi_deg = 9e-4
omega_deg = -6e-4
kappa_deg = 1e-3
scale = 1.0
k1 = 6e-8
p1 = 5e-7
p2 = 6e-7

[detector]
width = 512
height = 512
pixel_pitch_mm = 0.021
"#;
    let m: Box<dyn CameraModel> = toml::from_str(text).unwrap();
    assert_same_model(m.as_ref(), &StrictCamera::paper_truth());
}

#[test]
fn serde_rejects_bad_models() {
    let good = serde_json::to_value(Box::new(true_cubic()) as Box<dyn CameraModel>).unwrap();
    let parse = |v: &serde_json::Value| serde_json::from_value::<Box<dyn CameraModel>>(v.clone());
    assert!(parse(&good).is_ok());

    let mut v = good.clone();
    v["degree"] = 6.into();
    let e = parse(&v).unwrap_err().to_string();
    assert!(e.contains("degree 6"), "{e}");

    let mut v = good.clone();
    v["ax"].as_array_mut().unwrap().pop();
    let e = parse(&v).unwrap_err().to_string();
    assert!(e.contains("10 ax coefficients, got 9"), "{e}");

    let mut v = good.clone();
    v["model"] = "cubic".into();
    assert!(parse(&v).is_err());

    let strict =
        serde_json::to_value(Box::new(StrictCamera::paper_truth()) as Box<dyn CameraModel>)
            .unwrap();
    let mut v = strict.clone();
    v.as_object_mut()
        .unwrap()
        .insert("focal_m".into(), 2095.0.into());
    let e = parse(&v).unwrap_err().to_string();
    assert!(e.contains("focal_m"), "{e}");

    let mut v = strict.clone();
    v.as_object_mut().unwrap().remove("k1");
    let e = parse(&v).unwrap_err().to_string();
    assert!(e.contains("k1"), "{e}");

    let mut v = strict;
    v["scale"] = 0.0.into();
    let e = parse(&v).unwrap_err().to_string();
    assert!(e.contains("scale"), "{e}");
}
