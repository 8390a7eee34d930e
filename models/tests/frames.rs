//! Frames of docs/spec.md §2: star vectors (eq. 7), the attitude matrix (eq. 9), the mounting
//! matrix (eq. 10) and its derivatives, detector coordinates and the §7 grid.

use approx::assert_abs_diff_eq;
use nalgebra::{Matrix3, Vector3};
use navcal_models::frames::{
    exp_so3, paper_detector, ra_dec, rx, ry, rz, skew, star_vector, Attitude, Mounting,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// docs/spec.md §2's attitude matrix written out term by term (eq. 9).
fn spec_attitude_matrix(q: [f64; 4]) -> Matrix3<f64> {
    let [q0, q1, q2, q3] = q;
    Matrix3::new(
        q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3,
        2.0 * (q1 * q2 + q0 * q3),
        2.0 * (q1 * q3 - q0 * q2),
        2.0 * (q1 * q2 - q0 * q3),
        q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
        2.0 * (q2 * q3 + q0 * q1),
        2.0 * (q1 * q3 + q0 * q2),
        2.0 * (q2 * q3 - q0 * q1),
        q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
    )
}

/// docs/spec.md §2's Ry, Rx, Rz written out.
fn spec_ry(p: f64) -> Matrix3<f64> {
    Matrix3::new(p.cos(), 0.0, -p.sin(), 0.0, 1.0, 0.0, p.sin(), 0.0, p.cos())
}
fn spec_rx(r: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos())
}
fn spec_rz(y: f64) -> Matrix3<f64> {
    Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0)
}

fn random_quaternion(rng: &mut ChaCha8Rng) -> [f64; 4] {
    loop {
        let q: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if n > 0.1 && n < 1.0 {
            return q.map(|v| v / n);
        }
    }
}

fn max_abs(m: &Matrix3<f64>) -> f64 {
    m.iter().fold(0.0, |a, v| f64::max(a, v.abs()))
}

#[test]
fn attitude_matrix_of_known_rotations() {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert_abs_diff_eq!(
        Attitude::new([1.0, 0.0, 0.0, 0.0]).matrix(),
        Matrix3::identity(),
        epsilon = 1e-15
    );
    // 90° about z, x, y: the body frame turns, so inertial axes appear turned back.
    let cases = [
        (
            [h, 0.0, 0.0, h],
            Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        ),
        (
            [h, h, 0.0, 0.0],
            Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0),
        ),
        (
            [h, 0.0, h, 0.0],
            Matrix3::new(0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0),
        ),
        // 180° about x.
        (
            [0.0, 1.0, 0.0, 0.0],
            Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
        ),
    ];
    for (q, want) in cases {
        let a = Attitude::new(q).matrix();
        assert_abs_diff_eq!(a, want, epsilon = 1e-15);
        assert_abs_diff_eq!(a, spec_attitude_matrix(q), epsilon = 1e-15);
    }
    // A rotation by θ about z is the frame rotation Rz(θ)ᵀ of docs/spec.md §2's Rz.
    let th: f64 = 0.7;
    let q = [(th / 2.0).cos(), 0.0, 0.0, (th / 2.0).sin()];
    assert_abs_diff_eq!(
        Attitude::new(q).matrix(),
        spec_rz(th).transpose(),
        epsilon = 1e-15
    );
}

#[test]
fn attitude_matrix_matches_eq9_sign_invariant_orthonormal_and_round_trips() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let q = random_quaternion(&mut rng);
        let att = Attitude::new(q);
        let a = att.matrix();
        worst = worst.max(max_abs(&(a - spec_attitude_matrix(q))));
        assert_abs_diff_eq!(a, spec_attitude_matrix(q), epsilon = 1e-14);
        let neg = Attitude::new(q.map(|v| -v)).matrix();
        assert_abs_diff_eq!(a, neg, epsilon = 1e-15);
        assert_abs_diff_eq!(a.transpose() * a, Matrix3::identity(), epsilon = 1e-14);
        assert_abs_diff_eq!(a.determinant(), 1.0, epsilon = 1e-14);
        let back = Attitude::from_matrix(&a);
        assert_abs_diff_eq!(back.matrix(), a, epsilon = 1e-14);
        // Same quaternion up to sign.
        let dot: f64 = back.q.iter().zip(&att.q).map(|(x, y)| x * y).sum();
        assert_abs_diff_eq!(dot.abs(), 1.0, epsilon = 1e-14);
    }
    println!("max |A(q) - eq9| = {worst:.3e}");
    // Non-unit input is normalised.
    let a = Attitude::new([2.0, 0.0, 0.0, 0.0]);
    assert_abs_diff_eq!(a.q[0], 1.0, epsilon = 1e-15);
}

#[test]
fn star_vector_known_values_and_ra_dec_round_trip() {
    let d = f64::to_radians;
    assert_abs_diff_eq!(
        star_vector(0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        epsilon = 1e-15
    );
    assert_abs_diff_eq!(
        star_vector(d(90.0), 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        epsilon = 1e-15
    );
    assert_abs_diff_eq!(
        star_vector(d(180.0), 0.0),
        Vector3::new(-1.0, 0.0, 0.0),
        epsilon = 1e-15
    );
    assert_abs_diff_eq!(
        star_vector(d(123.0), d(90.0)),
        Vector3::new(0.0, 0.0, 1.0),
        epsilon = 1e-15
    );
    assert_abs_diff_eq!(
        star_vector(d(10.0), d(-90.0)),
        Vector3::new(0.0, 0.0, -1.0),
        epsilon = 1e-15
    );
    let c30 = 3f64.sqrt() / 2.0;
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert_abs_diff_eq!(
        star_vector(d(45.0), d(30.0)),
        Vector3::new(h * c30, h * c30, 0.5),
        epsilon = 1e-15
    );
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..200 {
        let ra = rng.gen_range(0.0..std::f64::consts::TAU);
        let dec = rng.gen_range(-1.5..1.5);
        let v = star_vector(ra, dec);
        assert_abs_diff_eq!(v.norm(), 1.0, epsilon = 1e-15);
        let (ra2, dec2) = ra_dec(&v);
        assert_abs_diff_eq!(ra2, ra, epsilon = 1e-12);
        assert_abs_diff_eq!(dec2, dec, epsilon = 1e-12);
    }
}

#[test]
fn elementary_rotations_match_spec() {
    for a in [-2.0, -0.3, 0.0, 0.61, 1.9] {
        assert_abs_diff_eq!(ry(a), spec_ry(a), epsilon = 1e-15);
        assert_abs_diff_eq!(rx(a), spec_rx(a), epsilon = 1e-15);
        assert_abs_diff_eq!(rz(a), spec_rz(a), epsilon = 1e-15);
    }
    let v = Vector3::new(0.3, -1.2, 2.0);
    let w = Vector3::new(-0.7, 0.4, 0.9);
    assert_abs_diff_eq!(skew(&v) * w, v.cross(&w), epsilon = 1e-15);
    // exp([e]×) of a small rotation is I + [e]× to first order, and exact about an axis.
    assert_abs_diff_eq!(
        exp_so3(&Vector3::new(0.0, 0.0, 0.7)),
        spec_rz(0.7),
        epsilon = 1e-15
    );
    let e = Vector3::new(1e-7, -2e-7, 3e-7);
    assert_abs_diff_eq!(exp_so3(&e), Matrix3::identity() + skew(&e), epsilon = 1e-13);
}

#[test]
fn mounting_matrix_is_eq10_and_round_trips() {
    let paper = Mounting::from_degrees(30.004, 20.005, 14.997);
    let want = spec_ry(paper.pitch) * spec_rx(paper.roll) * spec_rz(paper.yaw).transpose();
    assert_abs_diff_eq!(paper.matrix(), want, epsilon = 1e-15);
    let d = paper.degrees();
    assert_abs_diff_eq!(d[0], 30.004, epsilon = 1e-12);
    assert_abs_diff_eq!(d[1], 20.005, epsilon = 1e-12);
    assert_abs_diff_eq!(d[2], 14.997, epsilon = 1e-12);

    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for _ in 0..1000 {
        let m = Mounting::new(
            rng.gen_range(-3.1..3.1),
            rng.gen_range(-1.5..1.5),
            rng.gen_range(-3.1..3.1),
        );
        let mm = m.matrix();
        assert_abs_diff_eq!(mm.transpose() * mm, Matrix3::identity(), epsilon = 1e-14);
        assert_abs_diff_eq!(mm.determinant(), 1.0, epsilon = 1e-14);
        let back = Mounting::from_matrix(&mm).expect("away from gimbal lock");
        assert_abs_diff_eq!(back.pitch, m.pitch, epsilon = 1e-12);
        assert_abs_diff_eq!(back.roll, m.roll, epsilon = 1e-12);
        assert_abs_diff_eq!(back.yaw, m.yaw, epsilon = 1e-12);
    }
    let lock = Mounting::new(0.3, std::f64::consts::FRAC_PI_2, 0.2).matrix();
    assert!(Mounting::from_matrix(&lock).is_none());
}

#[test]
fn mounting_derivatives_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let h = 1e-6;
    let mut worst = 0.0f64;
    let mut angles = vec![Mounting::from_degrees(30.004, 20.005, 14.997).as_array()];
    for _ in 0..50 {
        angles.push([
            rng.gen_range(-3.0..3.0),
            rng.gen_range(-1.4..1.4),
            rng.gen_range(-3.0..3.0),
        ]);
    }
    for a in angles {
        let m = Mounting::from_array(&a);
        let analytic = m.derivatives();
        for (k, dm) in analytic.iter().enumerate() {
            let mut ap = a;
            let mut am = a;
            ap[k] += h;
            am[k] -= h;
            let fd = (Mounting::from_array(&ap).matrix() - Mounting::from_array(&am).matrix())
                / (2.0 * h);
            let rel = (dm - fd).norm() / dm.norm();
            worst = worst.max(rel);
            assert!(rel < 1e-6, "angle {k} at {a:?}: relative error {rel:.3e}");
        }
    }
    println!("max relative error of dM vs central FD: {worst:.3e}");
}

#[test]
fn detector_coordinates_and_grid() {
    let d = paper_detector();
    assert_eq!(d.half_size(), (255.5, 255.5));
    assert_eq!(d.centred(0.0, 511.0), (-255.5, 255.5));
    assert_eq!(d.uncentred(-255.5, 255.5), (0.0, 511.0));
    assert_abs_diff_eq!(d.focal_px(2100.0), 1e5, epsilon = 1e-9);
    assert!(d.contains(0.0, 511.0) && !d.contains(-1e-9, 3.0) && !d.contains(3.0, 511.0001));
    let g = d.grid(8);
    assert_eq!(g.len(), 65 * 65);
    let xs: Vec<f64> = g.iter().take(65).map(|p| p.0).collect();
    assert_eq!(xs[..3], [0.0, 8.0, 16.0]);
    assert_eq!(xs[63..], [504.0, 511.0]);
    assert_eq!(*g.last().unwrap(), (511.0, 511.0));
}
