//! Part 4 of `experiment thermal`: calibrations on the first 1, 2, 4, … orbits — σ of each
//! Fourier coefficient, its correlation with the per-image attitude rotations, and the orbits
//! where each axis's amplitude is detected.

use navcal_sim::crb::ParameterCovariance;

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
    let mut rows = Vec::new();
    for &orbits in &cfg.orbits {
        let images = (orbits as f64 * per_orbit).round() as usize;
        if images > sim.truth.scenario.images {
            continue;
        }
        let fit = OrbitFit::of(sim, first_images(obs, images), truth, free, orbits)?;
        rows.push(fit.row(orbits, images));
    }
    let k = cfg.detect_sigmas;
    let (detected_at, detected_extrapolated) = detect(&rows, k, |r| r.amplitude_snr);
    let (detected_at_crb, detected_extrapolated_crb) = detect(&rows, k, |r| r.amplitude_crb_snr);
    Ok(Separation {
        rows,
        detect_sigmas: k,
        detected_at,
        detected_extrapolated,
        detected_at_crb,
        detected_extrapolated_crb,
    })
}

/// Per axis: the first number of orbits whose amplitude SNR (`snr`) reaches `k`, and the
/// number of orbits extrapolated from the longest run.
fn detect(
    rows: &[OrbitRow],
    k: f64,
    snr: fn(&OrbitRow) -> [f64; 3],
) -> ([Option<usize>; 3], [f64; 3]) {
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
}

/// The variance of full parameter `i` in a bound over some free parameters (NaN when it is
/// not one of them).
fn var_of(c: &ParameterCovariance, i: usize) -> f64 {
    c.free
        .iter()
        .position(|&j| j == i)
        .map_or(f64::NAN, |a| c.covariance[(a, a)])
}

/// The time-varying calibration on some first orbits: its coefficients and their formal σ,
/// beside the Cramér–Rao bound with the attitude rotations eliminated and known.
struct OrbitFit {
    /// Index of the first coefficient among the parameters.
    n_base: usize,
    names: Vec<String>,
    truths: Vec<f64>,
    estimates: Vec<f64>,
    formal: Vec<Option<f64>>,
    with_attitude: ParameterCovariance,
    attitude_known: ParameterCovariance,
}

impl OrbitFit {
    fn of(
        sim: &Simulation,
        part: &[Observation],
        truth: &Truth,
        free: &[usize],
        orbits: usize,
    ) -> Result<Self, ExperimentError> {
        let noise = NoiseModel::from_scenario(&sim.truth.scenario);
        let known = NoiseModel {
            attitude_sigma_arcsec: 0.0,
            ..noise
        };
        let (_, run) = calibrate(&format!("{orbits} orbits"), sim, part, Some(truth.terms))?;
        let problem = run.problem();
        let n_base = problem.n_base();
        let names: Vec<String> = problem.parameters_owned()[n_base..]
            .iter()
            .map(|p| p.name.clone())
            .collect();
        let truths = truth.coefficients(&names);
        let bound = |noise: &NoiseModel| {
            augmented_covariance(
                part,
                &truth.mounting,
                truth.camera,
                &truth.terms.terms,
                &truths,
                noise,
                free,
            )
        };
        let with_attitude = bound(&noise)?;
        let attitude_known = bound(&known)?;
        let formal = formal_std_devs(&run);
        Ok(Self {
            n_base,
            names,
            truths,
            estimates: run.coefficients,
            formal,
            with_attitude,
            attitude_known,
        })
    }

    /// The row of the separation table: each axis's once-per-orbit coefficients and the σ
    /// of its amplitude at the truth (propagated from the cosine and sine terms).
    fn row(&self, orbits: usize, images: usize) -> OrbitRow {
        let (coefs, est) = (&self.truths, &self.estimates);
        let mut coefficients = Vec::new();
        let mut amp_sigma = [f64::NAN; 3];
        let mut amp_snr = [f64::NAN; 3];
        let mut amp_est = [f64::NAN; 3];
        let mut amp_crb = [f64::NAN; 3];
        let mut amp_crb_snr = [f64::NAN; 3];
        for (axis, name) in AXES.iter().enumerate() {
            let find = |suffix: &str| {
                self.names
                    .iter()
                    .position(|n| *n == format!("{name}.{suffix}"))
            };
            let (Some(ic), Some(is)) = (find("cos1"), find("sin1")) else {
                continue;
            };
            let (mut var2, mut crb2) = (0.0, 0.0);
            for k in [ic, is] {
                let i = self.n_base + k;
                let sw = var_of(&self.with_attitude, i).sqrt();
                let sk = var_of(&self.attitude_known, i).sqrt();
                let formal = self.formal[i].unwrap_or(f64::NAN);
                var2 += (coefs[k] * formal).powi(2);
                crb2 += (coefs[k] * sw).powi(2);
                coefficients.push(self.coefficient(k, formal, sw, sk));
            }
            let a = coefs[ic].hypot(coefs[is]);
            amp_sigma[axis] = (var2.sqrt() / a) * ARCSEC_PER_RAD;
            amp_snr[axis] = a * ARCSEC_PER_RAD / amp_sigma[axis];
            amp_est[axis] = est[ic].hypot(est[is]) * ARCSEC_PER_RAD;
            amp_crb[axis] = (crb2.sqrt() / a) * ARCSEC_PER_RAD;
            amp_crb_snr[axis] = a * ARCSEC_PER_RAD / amp_crb[axis];
        }
        OrbitRow {
            orbits,
            images,
            coefficients,
            amplitude_sigma_arcsec: amp_sigma,
            amplitude_snr: amp_snr,
            amplitude_estimate_arcsec: amp_est,
            amplitude_crb_sigma_arcsec: amp_crb,
            amplitude_crb_snr: amp_crb_snr,
        }
    }

    /// Coefficient `k`'s row, from its formal σ and its bound's σ with the attitude rotations
    /// eliminated (`sw`) and known (`sk`), rad.
    fn coefficient(&self, k: usize, formal: f64, sw: f64, sk: f64) -> OrbitCoefficient {
        OrbitCoefficient {
            name: self.names[k].clone(),
            estimate_arcsec: self.estimates[k] * ARCSEC_PER_RAD,
            formal_sigma_arcsec: formal * ARCSEC_PER_RAD,
            crb_sigma_arcsec: sw * ARCSEC_PER_RAD,
            crb_sigma_known_attitude_arcsec: sk * ARCSEC_PER_RAD,
            attitude_correlation: (1.0 - (sk / sw).powi(2)).max(0.0).sqrt(),
        }
    }
}
