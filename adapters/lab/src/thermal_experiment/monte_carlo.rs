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
    let sampling = Sampling { grid, times, free };
    let mut seeds = Vec::new();
    for k in 0..cfg.runs {
        progress(&format!("Monte Carlo run {} of {}", k + 1, cfg.runs));
        seeds.push(seed_outcome(
            cfg,
            catalog,
            &sampling,
            cfg.first_seed + k as u64,
        )?);
    }
    let per_seed_ms: Vec<f64> = seeds.iter().map(|o| o.ms).collect();
    let per_seed_bound_ms: Vec<f64> = seeds.iter().map(|o| o.bound_ms).collect();
    let mc_ms = mean(&per_seed_ms);
    let crb_ms = mean(&per_seed_bound_ms);
    let ratio = (mc_ms / crb_ms).sqrt();
    let ms_stats = SeedStats::of(&per_seed_ms);
    let ratio_std_error = 0.5 * ratio * ms_stats.std_error / mc_ms;
    // The names, truths and the bound's free parameters are the same in every seed: the last
    // one's are reported.
    let last = seeds.last();
    Ok(MonteCarlo {
        runs: cfg.runs,
        per_seed_rms: per_seed_ms.iter().map(|v| v.sqrt()).collect(),
        per_seed_bound: per_seed_bound_ms.iter().map(|v| v.sqrt()).collect(),
        mc_rms: mc_ms.sqrt(),
        crb_rms: crb_ms.sqrt(),
        ratio,
        ratio_std_error,
        free: last.map(|o| o.free_names.clone()).unwrap_or_default(),
        dropped_directions: last.map_or(0, |o| o.dropped),
        coefficients: coefficient_rows(cfg.runs, &seeds),
    })
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Where the focal-plane error is measured (pixels and times) and the parameters the bound
/// frees.
struct Sampling<'a> {
    grid: &'a [(f64, f64)],
    times: &'a [f64],
    free: &'a [usize],
}

/// One seed of the Monte Carlo.
struct SeedOutcome {
    /// Mean square focal-plane error over the grid and the times, arcsec².
    ms: f64,
    /// The bound's mean square over the same pixels and times, arcsec².
    bound_ms: f64,
    /// Per coefficient: estimate − truth, the bound's variance and the formal variance.
    errors: Vec<f64>,
    bound_var: Vec<f64>,
    formal_var: Vec<f64>,
    names: Vec<String>,
    truths: Vec<f64>,
    free_names: Vec<String>,
    dropped: usize,
}

/// The time-varying calibration of seed `seed` against its truth and the augmented bound.
fn seed_outcome(
    cfg: &ThermalConfig,
    catalog: &dyn Catalog,
    at: &Sampling,
    seed: u64,
) -> Result<SeedOutcome, ExperimentError> {
    let grid = at.grid;
    let mut s = cfg.scenario;
    s.seed = seed;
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
    let conditions: Vec<Conditions> = at.times.iter().map(|&t| truth.conditions(t)).collect();
    let mut ms = 0.0;
    for &c in &conditions {
        let want = truth.lines_of_sight(grid, c);
        ms += map_error(&calib, grid, c, &want)?.0.powi(2);
    }

    let problem = run.problem();
    let n_base = problem.n_base();
    let names: Vec<String> = problem.parameters_owned()[n_base..]
        .iter()
        .map(|p| p.name.clone())
        .collect();
    let truths = truth.coefficients(&names);
    let noise = NoiseModel::from_scenario(&s);
    let cov = augmented_covariance(
        &obs,
        &truth.mounting,
        truth.camera,
        &terms.terms,
        &truths,
        &noise,
        at.free,
    )?;
    let bproblem = CalibrationProblem::new(truth.camera, 1.0)
        .with_dependence(&terms.terms)
        .map_err(|e| ExperimentError::Evaluation(e.to_string()))?;
    let x = bproblem.full_start(
        CalibrationProblem::start(&truth.mounting, truth.camera),
        Some(&truths),
    );
    let bms = bound_mean_square(&bproblem, &x, &cov, grid, &conditions)?;
    let sd = formal_std_devs(&run);
    Ok(SeedOutcome {
        ms: ms / conditions.len() as f64,
        bound_ms: bms * ARCSEC_PER_RAD * ARCSEC_PER_RAD,
        errors: run
            .coefficients
            .iter()
            .zip(&truths)
            .map(|(e, t)| e - t)
            .collect(),
        bound_var: (0..names.len())
            .map(|c| {
                cov.free
                    .iter()
                    .position(|&i| i == n_base + c)
                    .map_or(f64::NAN, |a| cov.covariance[(a, a)])
            })
            .collect(),
        formal_var: (0..names.len())
            .map(|c| sd[n_base + c].map_or(f64::NAN, |v| v * v))
            .collect(),
        dropped: cov.dropped_directions,
        free_names: cov.names.clone(),
        names,
        truths,
    })
}

/// Per coefficient (the last seed's names and truths): the Monte Carlo RMS error against
/// the bound's and the formal σ, RMS over the `runs` seeds, in display units.
fn coefficient_rows(runs: usize, seeds: &[SeedOutcome]) -> Vec<CoefficientMc> {
    let n = runs.max(1) as f64;
    let Some(last) = seeds.last() else {
        return Vec::new();
    };
    last.names
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let (unit, scale) = display(name);
            let e: Vec<f64> = seeds.iter().map(|o| o.errors[c]).collect();
            let mc_rms = (e.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
            let crb = (seeds.iter().map(|o| o.bound_var[c]).sum::<f64>() / n).sqrt();
            let formal = (seeds.iter().map(|o| o.formal_var[c]).sum::<f64>() / n).sqrt();
            CoefficientMc {
                name: name.clone(),
                unit: unit.into(),
                truth: last.truths[c] * scale,
                mean_error: mean(&e) * scale,
                mc_rms: mc_rms * scale,
                crb_sigma: crb * scale,
                formal_sigma: formal * scale,
                ratio: mc_rms / crb,
            }
        })
        .collect()
}
