//! Part 2 of `experiment thermal`: a Monte Carlo of the time-varying calibration against the
//! Cramér–Rao bound of the augmented model (its coefficients' columns in the Fisher
//! information), on the focal plane and per coefficient.

use super::*;

/// Part 2: `cfg.runs` seeds of the time-varying calibration against the augmented bound.
pub(super) fn monte_carlo(
    cfg: &ThermalConfig,
    catalog: &dyn Catalog,
    grid: &[(f64, f64)],
    times: &[f64],
    free: &[usize],
    progress: &dyn Fn(&str),
) -> Result<MonteCarlo, ExperimentError> {
    let mut per_seed_ms = Vec::new();
    let mut per_seed_bound_ms = Vec::new();
    let mut errors: Vec<Vec<f64>> = Vec::new();
    let mut bound_var: Vec<Vec<f64>> = Vec::new();
    let mut formal_var: Vec<Vec<f64>> = Vec::new();
    let mut names = Vec::new();
    let mut truths = Vec::new();
    let mut free_names = Vec::new();
    let mut dropped = 0;
    for k in 0..cfg.runs {
        progress(&format!("Monte Carlo run {} of {}", k + 1, cfg.runs));
        let mut s = cfg.scenario;
        s.seed = cfg.first_seed + k as u64;
        let sim = simulate(&s, catalog)?;
        let obs = sim.calibration_observations();
        let terms = sim.truth.drift.as_ref().expect("a drifting scenario");
        let truth = Truth {
            drift: cfg.drift(),
            camera: &sim.truth.true_camera,
            mounting: sim.truth.true_mounting(),
            terms,
        };
        let (calib, run) = calibrate(&format!("seed {}", s.seed), &sim, &obs, Some(terms))?;
        let conditions: Vec<Conditions> = times.iter().map(|&t| truth.conditions(t)).collect();
        let mut ms = 0.0;
        for &at in &conditions {
            let want = truth.lines_of_sight(grid, at);
            ms += map_error(&calib, grid, at, &want)?.0.powi(2);
        }
        per_seed_ms.push(ms / conditions.len() as f64);

        let problem = run.problem();
        let n_base = problem.n_base();
        names = problem.parameters_owned()[n_base..]
            .iter()
            .map(|p| p.name.clone())
            .collect();
        truths = truth.coefficients(&names);
        let noise = NoiseModel::from_scenario(&s);
        let cov = augmented_covariance(
            &obs,
            &truth.mounting,
            truth.camera,
            &terms.terms,
            &truths,
            &noise,
            free,
        )?;
        dropped = cov.dropped_directions;
        free_names = cov.names.clone();
        let bproblem = CalibrationProblem::new(truth.camera, 1.0)
            .with_dependence(&terms.terms)
            .map_err(|e| ExperimentError::Evaluation(e.to_string()))?;
        let x = bproblem.full_start(
            CalibrationProblem::start(&truth.mounting, truth.camera),
            Some(&truths),
        );
        let bms = bound_mean_square(&bproblem, &x, &cov, grid, &conditions)?;
        per_seed_bound_ms.push(bms * ARCSEC_PER_RAD * ARCSEC_PER_RAD);
        let sd = formal_std_devs(&run);
        errors.push(
            run.coefficients
                .iter()
                .zip(&truths)
                .map(|(e, t)| e - t)
                .collect(),
        );
        bound_var.push(
            (0..names.len())
                .map(|c| {
                    cov.free
                        .iter()
                        .position(|&i| i == n_base + c)
                        .map_or(f64::NAN, |a| cov.covariance[(a, a)])
                })
                .collect(),
        );
        formal_var.push(
            (0..names.len())
                .map(|c| sd[n_base + c].map_or(f64::NAN, |v| v * v))
                .collect(),
        );
    }
    let n = cfg.runs.max(1) as f64;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mc_ms = mean(&per_seed_ms);
    let crb_ms = mean(&per_seed_bound_ms);
    let ratio = (mc_ms / crb_ms).sqrt();
    let ms_stats = SeedStats::of(&per_seed_ms);
    let ratio_std_error = 0.5 * ratio * ms_stats.std_error / mc_ms;
    let coefficients = names
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let (unit, scale) = display(name);
            let e: Vec<f64> = errors.iter().map(|v| v[c]).collect();
            let mc_rms = (e.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
            let crb = (bound_var.iter().map(|v| v[c]).sum::<f64>() / n).sqrt();
            let formal = (formal_var.iter().map(|v| v[c]).sum::<f64>() / n).sqrt();
            CoefficientMc {
                name: name.clone(),
                unit: unit.into(),
                truth: truths[c] * scale,
                mean_error: mean(&e) * scale,
                mc_rms: mc_rms * scale,
                crb_sigma: crb * scale,
                formal_sigma: formal * scale,
                ratio: mc_rms / crb,
            }
        })
        .collect();
    Ok(MonteCarlo {
        runs: cfg.runs,
        per_seed_rms: per_seed_ms.iter().map(|v| v.sqrt()).collect(),
        per_seed_bound: per_seed_bound_ms.iter().map(|v| v.sqrt()).collect(),
        mc_rms: mc_ms.sqrt(),
        crb_rms: crb_ms.sqrt(),
        ratio,
        ratio_std_error,
        free: free_names,
        dropped_directions: dropped,
        coefficients,
    })
}
