//! Part 4 of `experiment thermal`: calibrations on the first 1, 2, 4, … orbits — σ of each
//! Fourier coefficient, its correlation with the per-image attitude rotations, and the orbits
//! where each axis's amplitude is detected.

use super::*;

/// Part 4: the time-varying calibration on the first `orbits` orbits.
pub(super) fn separation(
    cfg: &ThermalConfig,
    sim: &Simulation,
    obs: &[Observation],
    truth: &Truth,
    free: &[usize],
) -> Result<Separation, ExperimentError> {
    let d = truth.drift;
    let per_orbit = d.orbit_period_s / d.image_interval_s;
    let noise = NoiseModel::from_scenario(&sim.truth.scenario);
    let known = NoiseModel {
        attitude_sigma_arcsec: 0.0,
        ..noise
    };
    let mut rows = Vec::new();
    for &orbits in &cfg.orbits {
        let images = (orbits as f64 * per_orbit).round() as usize;
        if images > sim.truth.scenario.images {
            continue;
        }
        let part = first_images(obs, images);
        let (_, run) = calibrate(&format!("{orbits} orbits"), sim, part, Some(truth.terms))?;
        let problem = run.problem();
        let n_base = problem.n_base();
        let names: Vec<String> = problem.parameters_owned()[n_base..]
            .iter()
            .map(|p| p.name.clone())
            .collect();
        let coefs = truth.coefficients(&names);
        let with = augmented_covariance(
            part,
            &truth.mounting,
            truth.camera,
            &truth.terms.terms,
            &coefs,
            &noise,
            free,
        )?;
        let without = augmented_covariance(
            part,
            &truth.mounting,
            truth.camera,
            &truth.terms.terms,
            &coefs,
            &known,
            free,
        )?;
        let sd = formal_std_devs(&run);
        let var_of = |c: &navcal_sim::crb::ParameterCovariance, i: usize| {
            c.free
                .iter()
                .position(|&j| j == i)
                .map_or(f64::NAN, |a| c.covariance[(a, a)])
        };
        let mut coefficients = Vec::new();
        let mut amp_sigma = [f64::NAN; 3];
        let mut amp_snr = [f64::NAN; 3];
        let mut amp_est = [f64::NAN; 3];
        let mut amp_crb = [f64::NAN; 3];
        let mut amp_crb_snr = [f64::NAN; 3];
        for (axis, name) in AXES.iter().enumerate() {
            let find = |suffix: &str| names.iter().position(|n| *n == format!("{name}.{suffix}"));
            let (Some(ic), Some(is)) = (find("cos1"), find("sin1")) else {
                continue;
            };
            let (mut var2, mut crb2) = (0.0, 0.0);
            for k in [ic, is] {
                let i = n_base + k;
                let sw = var_of(&with, i).sqrt();
                let sk = var_of(&without, i).sqrt();
                let formal = sd[i].unwrap_or(f64::NAN);
                var2 += (coefs[k] * formal).powi(2);
                crb2 += (coefs[k] * sw).powi(2);
                coefficients.push(OrbitCoefficient {
                    name: names[k].clone(),
                    estimate_arcsec: run.coefficients[k] * ARCSEC_PER_RAD,
                    formal_sigma_arcsec: formal * ARCSEC_PER_RAD,
                    crb_sigma_arcsec: sw * ARCSEC_PER_RAD,
                    crb_sigma_known_attitude_arcsec: sk * ARCSEC_PER_RAD,
                    attitude_correlation: (1.0 - (sk / sw).powi(2)).max(0.0).sqrt(),
                });
            }
            let a = coefs[ic].hypot(coefs[is]);
            amp_sigma[axis] = (var2.sqrt() / a) * ARCSEC_PER_RAD;
            amp_snr[axis] = a * ARCSEC_PER_RAD / amp_sigma[axis];
            amp_est[axis] = run.coefficients[ic].hypot(run.coefficients[is]) * ARCSEC_PER_RAD;
            amp_crb[axis] = (crb2.sqrt() / a) * ARCSEC_PER_RAD;
            amp_crb_snr[axis] = a * ARCSEC_PER_RAD / amp_crb[axis];
        }
        rows.push(OrbitRow {
            orbits,
            images,
            coefficients,
            amplitude_sigma_arcsec: amp_sigma,
            amplitude_snr: amp_snr,
            amplitude_estimate_arcsec: amp_est,
            amplitude_crb_sigma_arcsec: amp_crb,
            amplitude_crb_snr: amp_crb_snr,
        });
    }
    let k = cfg.detect_sigmas;
    let detect = |snr: fn(&OrbitRow) -> [f64; 3]| {
        let mut at = [None; 3];
        let mut extrapolated = [f64::NAN; 3];
        for axis in 0..3 {
            at[axis] = rows.iter().find(|r| snr(r)[axis] >= k).map(|r| r.orbits);
            if let Some(last) = rows.last() {
                // σ ∝ 1/√orbits: SNR ∝ √orbits.
                extrapolated[axis] = last.orbits as f64 * (k / snr(last)[axis]).powi(2);
            }
        }
        (at, extrapolated)
    };
    let (detected_at, detected_extrapolated) = detect(|r| r.amplitude_snr);
    let (detected_at_crb, detected_extrapolated_crb) = detect(|r| r.amplitude_crb_snr);
    Ok(Separation {
        rows,
        detect_sigmas: k,
        detected_at,
        detected_extrapolated,
        detected_at_crb,
        detected_extrapolated_crb,
    })
}
