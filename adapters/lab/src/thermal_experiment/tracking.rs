//! Part 3 of `experiment thermal`: the exponential-forgetting tracker for several λ — gain,
//! delay and noise of the once-per-orbit pitch term beside the exponential filter's theory.

use super::*;

/// The exponential filter's response to `e^{iωk}` (ω per batch): `(1−λ)/(1 − λe^{−iω})`,
/// as (gain, phase lag rad).
fn filter_response(lambda: f64, omega: f64) -> (f64, f64) {
    let (re, im) = (1.0 - lambda * omega.cos(), lambda * omega.sin());
    let gain = (1.0 - lambda) / re.hypot(im);
    // H = (1−λ)/(re + i·im): its phase is −atan2(im, re), a lag of atan2(im, re).
    (gain, im.atan2(re))
}

/// Least-squares `c + a cos θ + b sin θ` through `(θ, y)`; returns (c, a, b, RMS residual).
fn fit_sinusoid(points: &[(f64, f64)]) -> (f64, f64, f64, f64) {
    let mut n = Matrix3::zeros();
    let mut r = Vector3::zeros();
    for &(th, y) in points {
        let row = Vector3::new(1.0, th.cos(), th.sin());
        n += row * row.transpose();
        r += row * y;
    }
    let p = n.lu().solve(&r).unwrap_or_else(Vector3::zeros);
    let rss: f64 = points
        .iter()
        .map(|&(th, y)| (y - p[0] - p[1] * th.cos() - p[2] * th.sin()).powi(2))
        .sum();
    (p[0], p[1], p[2], (rss / points.len().max(1) as f64).sqrt())
}

/// Part 3: the tracker on the first seed's rows, started from the constant calibration,
/// tracking the three mounting angles with the internal model held; pitch measured.
pub(super) fn tracking(
    cfg: &ThermalConfig,
    sim: &Simulation,
    obs: &[Observation],
    truth: &Truth,
    constant: &CalibrationRun,
) -> Result<Tracking, ExperimentError> {
    let d = truth.drift;
    let noise = &sim.truth.scenario.noise;
    let w = TAU / d.orbit_period_s;
    let batch_s = cfg.track_batch_images as f64 * d.image_interval_s;
    let amplitude = d.mounting_amplitude_arcsec[0];
    let phase = d.mounting_phase_deg[0].to_radians();
    let reference = truth.mounting.pitch * ARCSEC_PER_RAD;
    let true_pitch = |t: f64| {
        d.mounting(&truth.mounting, truth.conditions(t)).pitch * ARCSEC_PER_RAD - reference
    };
    let mut rows = Vec::new();
    let mut series = Vec::new();
    let mut batch_sigmas = Vec::new();
    let mut truth_series = Vec::new();
    for &lambda in &cfg.lambdas {
        let tc = TrackConfig {
            lambda,
            batch_images: cfg.track_batch_images,
            free: vec!["external".into()],
            centroid_sigma_px: Some(noise.centroid_sigma_px),
            attitude_sigma_arcsec: Some(noise.attitude_sigma_arcsec),
            ..TrackConfig::default()
        };
        let mut points = Vec::new();
        track(
            &constant.mounting,
            constant.internal.as_ref(),
            obs,
            &tc,
            &mut |p| {
                points.push((p.t, p.values[0] * 3600.0 - reference, p.sigmas[0] * 3600.0));
                Ok(())
            },
        )
        .map_err(|source| ExperimentError::Calibration {
            id: format!("track λ = {lambda}"),
            source,
        })?;
        let memory = 1.0 / (1.0 - lambda);
        // Start-up: one orbit, or five memories, whichever is longer.
        let skip = (5.0 * memory * batch_s).max(d.orbit_period_s);
        let steady: Vec<&(f64, f64, f64)> = points.iter().filter(|p| p.0 >= skip).collect();
        let fit: Vec<(f64, f64)> = steady.iter().map(|p| (w * p.0, p.1)).collect();
        let (_, a, b, noise_rms) = fit_sinusoid(&fit);
        // Phasors: a cos θ + b sin θ = Re((a − ib) e^{iθ}); the truth A cos(θ + φ) = Re(A e^{iφ} e^{iθ}).
        let (g_re, g_im) = {
            let (zr, zi) = (a, -b);
            let (tr, ti) = (amplitude * phase.cos(), amplitude * phase.sin());
            let den = tr * tr + ti * ti;
            ((zr * tr + zi * ti) / den, (zi * tr - zr * ti) / den)
        };
        let lag = (-g_im).atan2(g_re);
        let (gain_theory, lag_theory) = filter_response(lambda, w * batch_s);
        let formal = steady.iter().map(|p| p.2).sum::<f64>() / steady.len().max(1) as f64;
        batch_sigmas.push(formal / (1.0 - lambda).sqrt());
        let err2 = steady
            .iter()
            .map(|p| (p.1 - true_pitch(p.0)).powi(2))
            .sum::<f64>()
            / steady.len().max(1) as f64;
        rows.push(TrackRow {
            lambda,
            memory_batches: memory,
            gain: g_re.hypot(g_im),
            gain_theory,
            delay_min: lag / w / 60.0,
            delay_theory_min: lag_theory / w / 60.0,
            delay_approx_min: lambda / (1.0 - lambda) * batch_s / 60.0,
            noise_arcsec: noise_rms,
            noise_theory_arcsec: f64::NAN,
            error_rms_arcsec: err2.sqrt(),
            formal_sigma_arcsec: formal,
            points: steady.len(),
        });
        if cfg.figure_lambdas.contains(&lambda) {
            series.push((lambda, points.iter().map(|p| (p.0, p.1)).collect()));
        }
        if truth_series.is_empty() {
            truth_series = points.iter().map(|p| (p.0, true_pitch(p.0))).collect();
        }
    }
    let sigma1 = crate::stats::median(batch_sigmas);
    for r in &mut rows {
        r.noise_theory_arcsec = sigma1 * ((1.0 - r.lambda) / (1.0 + r.lambda)).sqrt();
    }
    Ok(Tracking {
        batch_images: cfg.track_batch_images,
        batch_sigma_arcsec: sigma1,
        rows,
        series,
        truth: truth_series,
    })
}
