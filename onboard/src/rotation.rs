//! The frames of docs/spec.md §2 in fixed-size arrays: the mounting `M = Ry(p)·Rx(r)·Rz(y)ᵀ`
//! (ADCS → camera) and its three derivatives, and the attitude matrix of a scalar-first unit
//! quaternion (inertial → ADCS). The formulas and their order of operations are those of
//! navcal-models' `frames` (nalgebra's quaternion-to-matrix), so the core and the host agree
//! to rounding; every index is a constant, so nothing here can panic.

/// A 3×3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];
/// A 3-vector.
pub type Vec3 = [f64; 3];

#[inline(always)]
fn dot(a: &Vec3, b: &Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn transpose(m: &Mat3) -> Mat3 {
    [
        [m[0][0], m[1][0], m[2][0]],
        [m[0][1], m[1][1], m[2][1]],
        [m[0][2], m[1][2], m[2][2]],
    ]
}

/// `a · b`, each entry summed over k in ascending order (as nalgebra's product).
#[inline(always)]
pub fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let bt = transpose(b);
    a.map(|row| bt.map(|col| dot(&row, &col)))
}

/// `m · v`.
#[inline(always)]
pub fn apply(m: &Mat3, v: &Vec3) -> Vec3 {
    m.map(|row| dot(&row, v))
}

/// `[v]×`, so that `[v]× w = v × w`.
#[inline(always)]
pub fn skew(v: &Vec3) -> Mat3 {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

#[inline(always)]
fn sin_cos(a: f64) -> (f64, f64) {
    (libm::sin(a), libm::cos(a))
}

fn ry(p: f64) -> Mat3 {
    let (s, c) = sin_cos(p);
    [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]]
}

fn rx(r: f64) -> Mat3 {
    let (s, c) = sin_cos(r);
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

fn rz(y: f64) -> Mat3 {
    let (s, c) = sin_cos(y);
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

fn dry(p: f64) -> Mat3 {
    let (s, c) = sin_cos(p);
    [[-s, 0.0, -c], [0.0, 0.0, 0.0], [c, 0.0, -s]]
}

fn drx(r: f64) -> Mat3 {
    let (s, c) = sin_cos(r);
    [[0.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]]
}

fn drz(y: f64) -> Mat3 {
    let (s, c) = sin_cos(y);
    [[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]]
}

/// `M` of the angles `[pitch, roll, yaw]` (rad) and `∂M/∂pitch, ∂M/∂roll, ∂M/∂yaw`.
pub fn mounting(angles: &Vec3) -> (Mat3, [Mat3; 3]) {
    let [p, r, y] = *angles;
    let (my, mx, mz) = (ry(p), rx(r), transpose(&rz(y)));
    let m = mul(&mul(&my, &mx), &mz);
    let d = [
        mul(&mul(&dry(p), &mx), &mz),
        mul(&mul(&my, &drx(r)), &mz),
        mul(&mul(&my, &mx), &transpose(&drz(y))),
    ];
    (m, d)
}

/// `A(q)` of a scalar-first quaternion, normalised first (as the host's `Attitude::new` and
/// nalgebra's `UnitQuaternion::from_quaternion` do); `None` for a zero or non-finite `q`.
pub fn attitude(q: &[f64; 4]) -> Option<Mat3> {
    let n = libm::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let [w, i, j, k] = q.map(|v| v / n);
    // nalgebra stores (i, j, k, w) and normalises again in that order.
    let n2 = libm::sqrt(i * i + j * j + k * k + w * w);
    let (i, j, k, w) = (i / n2, j / n2, k / n2, w / n2);
    let ww = w * w;
    let ii = i * i;
    let jj = j * j;
    let kk = k * k;
    let ij = i * j * 2.0;
    let wk = w * k * 2.0;
    let wj = w * j * 2.0;
    let ik = i * k * 2.0;
    let jk = j * k * 2.0;
    let wi = w * i * 2.0;
    let r = [
        [ww + ii - jj - kk, ij - wk, wj + ik],
        [wk + ij, ww - ii + jj - kk, jk - wi],
        [ik - wj, wi + jk, ww - ii - jj + kk],
    ];
    // The host's attitude matrix is the transpose of the rotation (a frame rotation).
    Some(transpose(&r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mounting_matrix_is_a_rotation_and_its_derivatives_match_differences() {
        let a = [0.52, 0.35, 0.26];
        let (m, d) = mounting(&a);
        let mmt = mul(&m, &transpose(&m));
        for (i, row) in mmt.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-15, "{i}{j}: {v}");
            }
        }
        let h = 1e-7;
        for (k, dk) in d.iter().enumerate() {
            let mut ap = a;
            ap[k] += h;
            let (mp, _) = mounting(&ap);
            for i in 0..3 {
                for j in 0..3 {
                    let fd = (mp[i][j] - m[i][j]) / h;
                    assert!(
                        (fd - dk[i][j]).abs() < 1e-6,
                        "d{k} {i}{j}: {fd} vs {}",
                        dk[i][j]
                    );
                }
            }
        }
    }

    #[test]
    fn a_zero_quaternion_has_no_attitude() {
        assert!(attitude(&[0.0; 4]).is_none());
        assert!(attitude(&[f64::NAN, 0.0, 0.0, 1.0]).is_none());
        let a = attitude(&[2.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(a, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    }
}
