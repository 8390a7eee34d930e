//! Stellar aberration (docs/spec.md §8, observation file columns `vx_kms, vy_kms, vz_kms`).
//!
//! A spacecraft moving at velocity `V` sees a star displaced towards its apex by about
//! `|V|/c · sin θ` (θ the angle between star and apex): ~20" for Earth's 29.8 km/s, a
//! hundred times the calibration accuracy. Below 1e-3 of c the first-order formula of
//! docs/spec.md §8, `v' = normalize(v + β − (v·β) v)` with `β = V / c`, is exact to second order
//! in β (≈ 1e-8 rad at 30 km/s … well below a milliarcsecond at deep-space speeds).

use nalgebra::Vector3;

/// Speed of light, km/s (exact by definition of the metre).
pub const SPEED_OF_LIGHT_KMS: f64 = 299_792.458;

/// Apparent direction of a star of catalog unit vector `v` seen from a spacecraft moving
/// at `velocity_kms` (inertial components, km/s).
///
/// The expression order matches the simulator's, so a file written from simulated rows
/// reads back to bit-identical directions.
#[inline]
pub fn aberrate(v: &Vector3<f64>, velocity_kms: &Vector3<f64>) -> Vector3<f64> {
    let beta = velocity_kms / SPEED_OF_LIGHT_KMS;
    (v + beta - v.dot(&beta) * v).normalize()
}

/// Angle (radians) between the catalog and the apparent direction: the size of the
/// correction `aberrate` applies.
pub fn aberration_angle(v: &Vector3<f64>, velocity_kms: &Vector3<f64>) -> f64 {
    let a = aberrate(v, velocity_kms);
    // atan2 of |v × a| and v·a stays accurate for the tiny angles involved.
    v.cross(&a).norm().atan2(v.dot(&a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;

    #[test]
    fn earth_orbital_speed_at_right_angle_gives_the_aberration_constant() {
        // 29.8 km/s at 90° from the apex: β = 9.9402e-5 rad = 20.503".
        let v = Vector3::new(1.0, 0.0, 0.0);
        let vel = Vector3::new(0.0, 29.8, 0.0);
        let angle = aberration_angle(&v, &vel) / ARCSEC;
        assert_relative_eq!(
            angle,
            (29.8 / SPEED_OF_LIGHT_KMS).atan() / ARCSEC,
            epsilon = 1e-9
        );
        assert!((angle - 20.503).abs() < 0.001, "{angle}");
        // Displaced towards the apex.
        assert!(aberrate(&v, &vel).y > 0.0);
    }

    #[test]
    fn shift_follows_sine_of_apex_angle_and_vanishes_at_apex() {
        let vel = Vector3::new(0.0, 0.0, 29.8);
        let beta = 29.8 / SPEED_OF_LIGHT_KMS;
        for theta_deg in [0.0_f64, 30.0, 60.0, 120.0, 180.0] {
            let t = theta_deg.to_radians();
            let v = Vector3::new(t.sin(), 0.0, t.cos());
            let angle = aberration_angle(&v, &vel);
            // The formula adds the part of β perpendicular to v: tan(shift) = β sinθ.
            let expected = (beta * t.sin()).atan();
            assert!(
                (angle - expected).abs() < 1e-15,
                "θ={theta_deg}: {angle} vs {expected}"
            );
        }
        assert_relative_eq!(
            aberration_angle(&Vector3::new(0.5_f64.sqrt(), 0.0, 0.5_f64.sqrt()), &vel) / ARCSEC,
            20.503 * 0.5_f64.sqrt(),
            epsilon = 2e-3
        );
    }
}
