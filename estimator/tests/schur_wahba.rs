//! Schur elimination of per-group local parameters equals the explicit joint solve; Wahba's
//! closed form recovers a known rotation and lands on the Gauss-Newton optimum.
#![allow(clippy::needless_range_loop)] // index loops read as the formulas they check

mod common;

use common::*;
use nalgebra::{DVector, Matrix3, Vector3};
use navcal_estimator::{
    AttitudeProfile, EstimationError, GaussNewton, Linearization, Mask, NormalEquations, Problem,
    SliceSource, Solver, StreamingLinearization,
};

const GROUPS: usize = 12;
const PRIOR: f64 = 4.0;

/// Explicit joint normals at `x` (globals and every group's offset) with the priors
/// `PRIOR · l_g²` added.
fn explicit_normals(p: &GroupedExplicit, data: &[GroupedObs], x: &[f64]) -> NormalEquations {
    let n = x.len();
    let mut ne = StreamingLinearization::new(p, SliceSource::new(data))
        .normals(x, &(0..n).collect::<Vec<_>>())
        .unwrap();
    for g in 0..GROUPS {
        ne.add_prior(2 + g, PRIOR, x[2 + g]);
    }
    ne
}

#[test]
fn schur_normals_equal_the_explicit_schur_complement() {
    let g = GroupedDecay::new(PRIOR);
    let data = GroupedDecay::data(&[2.0, 0.7], GROUPS, 40, 0.01, 21);
    let x = [1.9, 0.75];
    let reduced = StreamingLinearization::new(&g, SliceSource::with_chunk(&data, 17))
        .with_local(&g)
        .normals(&x, &[0, 1])
        .unwrap();
    let pe = GroupedExplicit::new(GROUPS);
    let mut xe = vec![0.0; 2 + GROUPS];
    xe[..2].copy_from_slice(&x);
    let full = explicit_normals(&pe, &data, &xe);
    let m = full.matrix();
    let b = DVector::from_column_slice(full.rhs());
    let ngg = m.view((0, 0), (2, 2)).into_owned();
    let ngl = m.view((0, 2), (2, GROUPS)).into_owned();
    let nll = m.view((2, 2), (GROUPS, GROUPS)).into_owned();
    let nll_inv = nll.clone().try_inverse().unwrap();
    let schur = &ngg - &ngl * &nll_inv * ngl.transpose();
    let bg = b.rows(0, 2).into_owned() - &ngl * &nll_inv * b.rows(2, GROUPS);
    let rtr = full.rtr() - (b.rows(2, GROUPS).transpose() * &nll_inv * b.rows(2, GROUPS))[(0, 0)];
    for i in 0..2 {
        for j in 0..2 {
            let rel = (reduced.get(i, j) - schur[(i, j)]).abs() / schur[(i, i)].abs();
            assert!(
                rel < 1e-12,
                "N[{i}{j}] {} vs {}",
                reduced.get(i, j),
                schur[(i, j)]
            );
        }
        assert!(
            (reduced.rhs()[i] - bg[i]).abs() < 1e-12 * bg.amax(),
            "b[{i}]"
        );
    }
    assert!(
        (reduced.rtr() - rtr).abs() < 1e-10 * rtr,
        "{} vs {rtr}",
        reduced.rtr()
    );
    // Profiled cost ≤ cost with the offsets held at zero.
    let plain = StreamingLinearization::new(&g, SliceSource::new(&data))
        .cost(&x)
        .unwrap();
    assert!(reduced.rtr() < plain);
}

#[test]
fn schur_solve_equals_the_explicit_joint_solve() {
    let g = GroupedDecay::new(PRIOR);
    let data = GroupedDecay::data(&[2.0, 0.7], GROUPS, 40, 0.01, 22);
    let mut lin = StreamingLinearization::new(&g, SliceSource::new(&data)).with_local(&g);
    let schur = GaussNewton {
        max_iterations: 100,
        step_tolerance: 1e-13,
        cost_tolerance: 0.0,
    }
    .solve(&mut lin, &[1.5, 1.0], &Mask::all(2))
    .unwrap();
    assert!(schur.termination.is_converged(), "{:?}", schur.termination);

    // Explicit Gauss-Newton over globals and offsets, priors included.
    let pe = GroupedExplicit::new(GROUPS);
    let mut x = vec![0.0; 2 + GROUPS];
    x[0] = 1.5;
    x[1] = 1.0;
    let mut converged = false;
    for _ in 0..100 {
        let ne = explicit_normals(&pe, &data, &x);
        let step = ne.step(0.0, pe.parameters()).unwrap();
        x.iter_mut().zip(&step).for_each(|(a, d)| *a += d);
        if step.iter().map(|v| v.abs()).fold(0.0, f64::max) < 1e-14 {
            converged = true;
            break;
        }
    }
    assert!(converged);
    let rel = max_rel(&schur.x, &x[..2], 1e-3);
    assert!(
        rel < 1e-9,
        "schur {:?} vs explicit {:?}: {rel:.2e}",
        schur.x,
        &x[..2]
    );
    // The profiled cost at the optimum is the joint cost at the optimum.
    let joint_cost = explicit_normals(&pe, &data, &x).rtr();
    let profiled = lin.cost(&schur.x).unwrap();
    assert!(
        (profiled - joint_cost).abs() < 1e-9 * joint_cost,
        "{profiled} vs {joint_cost}"
    );
    // The reduced covariance of the globals is the globals block of the joint covariance.
    let ne = explicit_normals(&pe, &data, &x);
    let inv = ne.inverse(pe.parameters()).unwrap();
    let reduced = lin.normals(&schur.x, &[0, 1]).unwrap();
    let rinv = reduced.inverse(&g.parameters()[..2]).unwrap();
    for i in 0..2 {
        for j in 0..2 {
            assert!((rinv[(i, j)] - inv[(i, j)]).abs() < 1e-9 * inv[(i, i)].abs());
        }
    }
}

fn rotation_from_angles_truth() -> [f64; 3] {
    [0.02, -0.03, 0.5]
}

#[test]
fn wahba_recovers_a_known_rotation_exactly() {
    let truth = rotation_from_angles_truth();
    let r_true = RotationFit::rotation(&truth);
    let data = RotationFit::data(&truth, 200, 0.15, 0.0, 31);
    let mut prof = AttitudeProfile::new();
    for (s, b) in &data {
        prof.add(*b, *s, 1.0);
    }
    let sol = prof.solve().unwrap();
    let err = (sol.rotation - r_true).amax();
    assert!(err < 1e-12, "rotation error {err:.3e}");
    assert!((sol.rotation.determinant() - 1.0).abs() < 1e-12);
    assert!((sol.rotation.transpose() * sol.rotation - Matrix3::identity()).amax() < 1e-12);
    // The loss comes from the sums by difference: zero to the rounding of Σ w(|b|²+|r|²) = 400.
    assert!(sol.loss < 1e-14 * 400.0, "{}", sol.loss);
    assert_eq!(sol.pairs, 200);

    // A reflection-like profile (from a left-handed source set) still yields a proper
    // rotation: the det correction.
    let mut mirrored = AttitudeProfile::new();
    for (s, b) in &data {
        mirrored.add(*b, [s[0], s[1], -s[2]], 1.0);
    }
    let m = mirrored.solve().unwrap();
    assert!((m.rotation.determinant() - 1.0).abs() < 1e-12);

    // Merge over a split equals one profile.
    let mut a = AttitudeProfile::new();
    let mut b = AttitudeProfile::new();
    for (i, (s, t)) in data.iter().enumerate() {
        if i < 77 { &mut a } else { &mut b }.add(*t, *s, 1.0);
    }
    a.merge(&b);
    assert!(
        (a.profile_matrix() - prof.profile_matrix()).amax() < 1e-12 * prof.profile_matrix().amax()
    );

    // Degenerate input is an error.
    let mut parallel = AttitudeProfile::new();
    for _ in 0..10 {
        parallel.add([0.0, 0.0, 1.0], [0.0, 0.0, 1.0], 1.0);
    }
    assert!(matches!(
        parallel.solve(),
        Err(EstimationError::InvalidInput(_))
    ));
    let mut one = AttitudeProfile::new();
    one.add([0.0, 0.0, 1.0], [0.0, 0.0, 1.0], 1.0);
    assert!(matches!(
        one.solve(),
        Err(EstimationError::TooFewObservations { .. })
    ));
}

/// vee(∂R/∂θ_k Rᵀ): how each angle moves the target-frame rotation vector.
fn angle_to_phi(x: &[f64]) -> Matrix3<f64> {
    let r = RotationFit::rotation(x);
    let d = RotationFit::derivatives(x);
    let mut g = Matrix3::zeros();
    for (k, dk) in d.iter().enumerate() {
        let w = dk * r.transpose();
        g.set_column(k, &Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]));
    }
    g
}

#[test]
fn noisy_wahba_lands_on_the_gauss_newton_optimum() {
    let truth = rotation_from_angles_truth();
    let sigma = 2e-5; // rad, a few arcseconds
    let data = RotationFit::data(&truth, 300, 0.12, sigma, 32);
    let mut prof = AttitudeProfile::new();
    for (s, b) in &data {
        prof.add(*b, *s, 1.0 / (sigma * sigma));
    }
    let sol = prof.solve().unwrap();
    let r_true = RotationFit::rotation(&truth);

    // Gauss-Newton on the same chordal loss from a start 0.05 rad away.
    let p = RotationFit::new();
    let mut lin = StreamingLinearization::new(&p, SliceSource::new(&data));
    let gn = GaussNewton {
        max_iterations: 50,
        step_tolerance: 1e-9,
        cost_tolerance: 0.0,
    }
    .solve(&mut lin, &[0.07, -0.08, 0.45], &Mask::all(3))
    .unwrap();
    assert!(gn.termination.is_converged());
    let r_gn = RotationFit::rotation(&gn.x);
    // Small rotation angles from the skew part (acos of the trace cannot resolve < 1e-8).
    let small_angle = |a: &Matrix3<f64>, b: &Matrix3<f64>| {
        let d = a.transpose() * b;
        Vector3::new(
            d[(2, 1)] - d[(1, 2)],
            d[(0, 2)] - d[(2, 0)],
            d[(1, 0)] - d[(0, 1)],
        )
        .norm()
            / 2.0
    };
    let angle = small_angle(&r_gn, &sol.rotation);
    let to_truth = small_angle(&r_true, &sol.rotation);
    println!("Wahba vs GN optimum: {angle:.3e} rad; Wahba vs truth: {to_truth:.3e} rad");
    assert!(
        angle < 1e-12,
        "Wahba is {angle:.3e} rad from the Gauss-Newton optimum"
    );
    // Loss from the profile equals the GN cost (unit weights) scaled by the weight.
    let gn_cost = lin.cost(&gn.x).unwrap() / (sigma * sigma);
    assert!(
        (sol.loss - gn_cost).abs() < 1e-6 * gn_cost,
        "{} vs {gn_cost}",
        sol.loss
    );
    assert!((prof.loss_at(&r_gn) - gn_cost).abs() < 1e-6 * gn_cost);

    // The formal covariance of φ equals the Gauss-Newton covariance mapped from the angles.
    let n = lin.normals(&gn.x, &[0, 1, 2]).unwrap();
    let cov_angles = n.inverse(p.parameters()).unwrap() * (sigma * sigma);
    let g = angle_to_phi(&gn.x);
    let cov_phi = g * Matrix3::from_fn(|i, j| cov_angles[(i, j)]) * g.transpose();
    let rel = (cov_phi - sol.covariance).amax() / sol.covariance.amax();
    assert!(rel < 1e-8, "covariance differs by {rel:.2e}");
    // And the truth lies within 3 sigma of each axis of φ.
    let e = r_true * sol.rotation.transpose();
    let phi = Vector3::new(
        e[(2, 1)] - e[(1, 2)],
        e[(0, 2)] - e[(2, 0)],
        e[(1, 0)] - e[(0, 1)],
    ) * 0.5;
    let sd = sol.std_dev();
    for i in 0..3 {
        assert!(
            phi[i].abs() < 3.0 * sd[i],
            "axis {i}: {:.3e} vs σ {:.3e}",
            phi[i],
            sd[i]
        );
    }
    // Noise on unit vectors lives in two tangent directions: σ0² ≈ 1 with weights 1/σ².
    assert!(
        (sol.variance_factor - 1.0).abs() < 0.2,
        "{}",
        sol.variance_factor
    );
}
