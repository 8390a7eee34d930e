//! Statistical studies behind issue 7 (`navcal study`): the Monte Carlo of the paper's E2
//! setup (SPEC §7) comparing navcal's attitude-aware weighting with the paper's unit
//! weights against the Cramér-Rao bound and the unit-weight prediction of [`crate::crb`],
//! with the accuracy-versus-images curves of SPEC §6; and the robust-estimation study
//! (misidentified stars, SPEC §9 `--robust`).
//!
//! Both studies vary only `scenario.seed` (the catalog is fixed), run the same
//! [`calibrate`] the command line runs, and judge by the focal-plane map of SPEC §6, so the
//! numbers are what a user would get.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use navcal_estimator::{GaussNewton, RobustLoss, SliceSource};
use navcal_models::camera::CameraModel;
use navcal_models::frames::Mounting;
use navcal_models::Observation;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::catalog::Catalog;
use crate::crb::{accuracy_bound, AccuracyBound, BoundStats, CrbError, NoiseModel};
use crate::evaluate::{
    accuracy_image_counts, check_stars, focal_plane_map, AccuracyPoint, CheckStats, MapStats,
};
use crate::experiment::first_images;
use crate::pipeline::{calibrate, starting_camera, CalibrateConfig, ModelChoice, PipelineError};
use crate::plots::{plot_accuracy_curves, AccuracyMetric, PlotError};
use crate::scenario::Scenario;
use crate::simulate::{simulate, SimError, Simulation};

/// Errors of a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("study: {0}")]
    Config(String),
    #[error("simulation (seed {seed}) failed")]
    Simulation {
        seed: u64,
        #[source]
        source: SimError,
    },
    #[error("calibration `{what}` (seed {seed}) failed")]
    Calibration {
        what: String,
        seed: u64,
        #[source]
        source: PipelineError,
    },
    #[error("evaluation failed: {0}")]
    Evaluation(String),
    #[error("bound")]
    Bound(#[from] CrbError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("writing {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// The two estimators compared.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// The paper: unit weights.
    Unit,
    /// navcal: centroid σ and a per-image attitude rotation with a prior, eliminated.
    AttitudeAware {
        centroid_sigma_px: f64,
        attitude_sigma_arcsec: f64,
    },
}

impl Weighting {
    fn config(&self, degree: u32, robust: RobustLoss) -> CalibrateConfig {
        let (c, a) = match *self {
            Weighting::Unit => (None, None),
            Weighting::AttitudeAware {
                centroid_sigma_px,
                attitude_sigma_arcsec,
            } => (Some(centroid_sigma_px), Some(attitude_sigma_arcsec)),
        };
        CalibrateConfig {
            scheme: navcal_models::schemes::stepwise(1),
            model: ModelChoice::Polynomial { degree },
            solver: Box::new(GaussNewton::default()),
            centroid_sigma_px: c,
            attitude_sigma_arcsec: a,
            robust,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Weighting::Unit => "unit weights (paper)",
            Weighting::AttitudeAware { .. } => "attitude-aware (navcal)",
        }
    }
}

/// E2 (SPEC §7): stepwise from the ground values, evaluated by the focal-plane map and
/// the check stars.
fn run_e2(
    sim: &Simulation,
    obs: &[Observation],
    check: &[Observation],
    cfg: &CalibrateConfig,
) -> Result<(MapStats, CheckStats, crate::pipeline::CalibrationRun), PipelineError> {
    let ground = &sim.truth.ground;
    let camera0 = starting_camera(ground.model().as_ref(), cfg.model)?;
    let run = calibrate(
        &ground.mounting(),
        camera0.as_ref(),
        SliceSource::new(obs),
        cfg,
    )?;
    let map = focal_plane_map(
        run.internal.as_ref(),
        &run.mounting,
        &sim.truth.true_camera,
        &sim.truth.true_mounting(),
        ground.ifov_rad(),
        8,
    )
    .map_err(|e| PipelineError::Config(format!("focal-plane map: {e}")))?;
    let chk = check_stars(run.internal.as_ref(), &run.mounting, check)
        .map_err(|e| PipelineError::Config(format!("check stars: {e}")))?;
    Ok((map.stats, chk, run))
}

// ---------------------------------------------------------------------------------------
// Monte Carlo

/// Settings of the Monte Carlo study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct McConfig {
    /// Noise seeds: `first_seed, first_seed + 1, …`.
    pub seeds: usize,
    pub first_seed: u64,
    /// Calibration images per run.
    pub images: usize,
    pub degree: u32,
    /// navcal's weighting (the scenario's true noise by default).
    pub centroid_sigma_px: f64,
    pub attitude_sigma_arcsec: f64,
    /// Compute the accuracy-versus-images curves.
    pub curve: bool,
    /// Parameter draws behind the expected-maximum predictions.
    pub draws: usize,
}

impl McConfig {
    pub fn paper(scenario: &Scenario) -> Self {
        Self {
            seeds: 50,
            first_seed: 1,
            images: 1000,
            degree: 3,
            centroid_sigma_px: scenario.noise.centroid_sigma_px,
            attitude_sigma_arcsec: scenario.noise.attitude_sigma_arcsec,
            curve: true,
            draws: crate::crb::DEFAULT_DRAWS,
        }
    }
}

/// Summary over seeds of one statistic.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeedStats {
    pub n: usize,
    pub mean: f64,
    /// Quadratic mean `sqrt(mean(v²))`.
    pub quadratic_mean: f64,
    pub std_dev: f64,
    /// Standard error of the mean.
    pub std_error: f64,
    pub min: f64,
    pub max: f64,
}

impl SeedStats {
    pub fn of(v: &[f64]) -> Self {
        let n = v.len();
        let nf = n.max(1) as f64;
        let mean = v.iter().sum::<f64>() / nf;
        let qm = (v.iter().map(|x| x * x).sum::<f64>() / nf).sqrt();
        let var = if n > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)
        } else {
            0.0
        };
        Self {
            n,
            mean,
            quadratic_mean: qm,
            std_dev: var.sqrt(),
            std_error: (var / nf).sqrt(),
            min: v.iter().cloned().fold(f64::INFINITY, f64::min),
            max: v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// One point of a mean accuracy curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct McCurvePoint {
    pub images: usize,
    /// Seeds whose calibration succeeded at this count (too few stars fail).
    pub seeds_ok: usize,
    pub map_rms: SeedStats,
    pub map_max: SeedStats,
    /// Means over seeds, as a curve point for the plots.
    pub mean: AccuracyPoint,
}

/// The outcome of one estimator over all seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimatorStudy {
    pub name: String,
    pub weighting: Weighting,
    /// Per-seed map statistics with all images, in seed order.
    pub per_seed: Vec<MapStats>,
    pub map_rms: SeedStats,
    pub map_max: SeedStats,
    pub map_mean: SeedStats,
    pub curve: Vec<McCurvePoint>,
}

/// The predicted (bound / sandwich) curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictionPoint {
    pub images: usize,
    pub bound: Option<BoundStats>,
    pub unit_weight: Option<BoundStats>,
}

/// The bound and the unit-weight prediction for the first `n` images of `obs`, for each `n`
/// of `counts` (`draws` parameter draws at the full count, a quarter of them elsewhere;
/// `full` reuses a bound already computed at its count). Too few stars for the
/// coefficients leaves a gap (`None`), as in the runs' curves.
#[allow(clippy::too_many_arguments)]
pub fn prediction_curve(
    obs: &[Observation],
    truth: &dyn CameraModel,
    mounting: &Mounting,
    noise: &NoiseModel,
    degree: u32,
    counts: &[usize],
    draws: usize,
    full: Option<(usize, &AccuracyBound)>,
) -> Vec<PredictionPoint> {
    let all = counts.iter().copied().max().unwrap_or(0);
    counts
        .par_iter()
        .map(|&n| {
            let b = match full {
                Some((m, b)) if m == n => Some(b.clone()),
                _ => {
                    let d = if n == all { draws } else { draws / 4 };
                    accuracy_bound(first_images(obs, n), truth, mounting, noise, degree, d).ok()
                }
            };
            PredictionPoint {
                images: n,
                bound: b.as_ref().map(|b| b.bound.stats),
                unit_weight: b.as_ref().map(|b| b.unit_weight.stats),
            }
        })
        .collect()
}

/// Everything `study mc` computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct McReport {
    pub config: McConfig,
    pub scenario: Scenario,
    /// Mean calibration rows per seed.
    pub mean_rows: f64,
    /// Bound and unit-weight prediction with all images (noise-free geometry of the
    /// scenario: the same attitudes and stars, true centroids).
    pub prediction: AccuracyBound,
    pub prediction_curve: Vec<PredictionPoint>,
    /// Map of a noise-free calibration (model error of the cubic against the strict truth).
    pub noise_free_map: MapStats,
    pub weighted: EstimatorStudy,
    pub unit: EstimatorStudy,
    /// weighted quadratic-mean RMS / bound RMS.
    pub weighted_rms_over_bound: f64,
    /// weighted mean max / bound expected max.
    pub weighted_max_over_bound: f64,
    /// unit quadratic-mean RMS / sandwich RMS.
    pub unit_rms_over_prediction: f64,
    pub unit_max_over_prediction: f64,
    /// unit quadratic-mean RMS / weighted quadratic-mean RMS.
    pub unit_over_weighted_rms: f64,
    pub seconds: f64,
    pub threads: usize,
}

struct SeedResult {
    rows: usize,
    weighted: (MapStats, Vec<Option<AccuracyPoint>>),
    unit: (MapStats, Vec<Option<AccuracyPoint>>),
}

fn seed_run(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    seed: u64,
    cfg: &McConfig,
    counts: &[usize],
) -> Result<SeedResult, StudyError> {
    let mut s = *scenario;
    s.seed = seed;
    s.images = cfg.images;
    let sim = simulate(&s, catalog).map_err(|source| StudyError::Simulation { seed, source })?;
    let obs = sim.calibration_observations();
    let check = sim.check_observations();
    let weighted = Weighting::AttitudeAware {
        centroid_sigma_px: cfg.centroid_sigma_px,
        attitude_sigma_arcsec: cfg.attitude_sigma_arcsec,
    };
    let one = |w: Weighting| -> Result<(MapStats, Vec<Option<AccuracyPoint>>), StudyError> {
        let c = w.config(cfg.degree, RobustLoss::None);
        let (map, _, _) =
            run_e2(&sim, &obs, &check, &c).map_err(|source| StudyError::Calibration {
                what: w.name().into(),
                seed,
                source,
            })?;
        let curve = counts
            .iter()
            .map(|&n| {
                run_e2(&sim, first_images(&obs, n), &check, &c)
                    .ok()
                    .map(|(m, k, _)| AccuracyPoint::new(n, &m, &k))
            })
            .collect();
        Ok((map, curve))
    };
    Ok(SeedResult {
        rows: obs.len(),
        weighted: one(weighted)?,
        unit: one(Weighting::Unit)?,
    })
}

fn summarise(
    name: &str,
    weighting: Weighting,
    per_seed: Vec<MapStats>,
    curves: Vec<&Vec<Option<AccuracyPoint>>>,
    counts: &[usize],
) -> EstimatorStudy {
    let col = |f: fn(&MapStats) -> f64| SeedStats::of(&per_seed.iter().map(f).collect::<Vec<_>>());
    let curve = counts
        .iter()
        .enumerate()
        .filter_map(|(k, &n)| {
            let pts: Vec<AccuracyPoint> = curves.iter().filter_map(|c| c[k]).collect();
            if pts.is_empty() {
                return None;
            }
            let m =
                |f: fn(&AccuracyPoint) -> f64| pts.iter().map(f).sum::<f64>() / pts.len() as f64;
            Some(McCurvePoint {
                images: n,
                seeds_ok: pts.len(),
                map_rms: SeedStats::of(&pts.iter().map(|p| p.map_rms_arcsec).collect::<Vec<_>>()),
                map_max: SeedStats::of(&pts.iter().map(|p| p.map_max_arcsec).collect::<Vec<_>>()),
                mean: AccuracyPoint {
                    images: n,
                    map_max_arcsec: m(|p| p.map_max_arcsec),
                    map_rms_arcsec: m(|p| p.map_rms_arcsec),
                    map_mean_arcsec: m(|p| p.map_mean_arcsec),
                    check_mean_arcsec: m(|p| p.check_mean_arcsec),
                    check_rms_arcsec: m(|p| p.check_rms_arcsec),
                    check_max_arcsec: m(|p| p.check_max_arcsec),
                },
            })
        })
        .collect();
    EstimatorStudy {
        name: name.into(),
        weighting,
        map_rms: col(|m| m.rms_arcsec),
        map_max: col(|m| m.max_arcsec),
        map_mean: col(|m| m.mean_arcsec),
        per_seed,
        curve,
    }
}

/// The noise-free rendering of a scenario (same attitudes and stars, no noise).
fn noise_free(scenario: &Scenario, images: usize) -> Scenario {
    let mut s = *scenario;
    s.images = images;
    s.noise.centroid_sigma_px = 0.0;
    s.noise.attitude_sigma_arcsec = 0.0;
    s.wrong_star_fraction = 0.0;
    s
}

/// The Monte Carlo of issue 7 part 1. `scenario` gives everything but the seed and the
/// number of images; its noise is the truth the bound is computed for.
pub fn monte_carlo(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    cfg: &McConfig,
    progress: &dyn Fn(&str),
) -> Result<McReport, StudyError> {
    if cfg.seeds == 0 || cfg.images == 0 {
        return Err(StudyError::Config(
            "need at least one seed and one image".into(),
        ));
    }
    let t0 = Instant::now();
    let noise = NoiseModel::from_scenario(scenario);
    progress("bound and unit-weight prediction (noise-free geometry)");
    let nf = noise_free(scenario, cfg.images);
    let sim0 = simulate(&nf, catalog).map_err(|source| StudyError::Simulation {
        seed: nf.seed,
        source,
    })?;
    let obs0 = sim0.calibration_observations();
    let truth_cam = sim0.truth.true_camera.clone();
    let true_m = sim0.truth.true_mounting();
    let prediction = accuracy_bound(&obs0, &truth_cam, &true_m, &noise, cfg.degree, cfg.draws)?;
    let counts = if cfg.curve {
        accuracy_image_counts(cfg.images)
    } else {
        Vec::new()
    };
    let prediction_curve = prediction_curve(
        &obs0,
        &truth_cam,
        &true_m,
        &noise,
        cfg.degree,
        &counts,
        cfg.draws,
        Some((cfg.images, &prediction)),
    );
    let check0 = sim0.check_observations();
    let weighting = Weighting::AttitudeAware {
        centroid_sigma_px: cfg.centroid_sigma_px,
        attitude_sigma_arcsec: cfg.attitude_sigma_arcsec,
    };
    let (noise_free_map, _, _) = run_e2(
        &sim0,
        &obs0,
        &check0,
        &weighting.config(cfg.degree, RobustLoss::None),
    )
    .map_err(|source| StudyError::Calibration {
        what: "noise-free".into(),
        seed: nf.seed,
        source,
    })?;

    progress(&format!(
        "{} seeds x 2 estimators x {} image counts",
        cfg.seeds,
        counts.len() + 1
    ));
    let seeds: Vec<u64> = (0..cfg.seeds as u64).map(|k| cfg.first_seed + k).collect();
    let results: Vec<SeedResult> = seeds
        .par_iter()
        .map(|&seed| seed_run(scenario, catalog, seed, cfg, &counts))
        .collect::<Result<_, _>>()?;
    let mean_rows = results.iter().map(|r| r.rows as f64).sum::<f64>() / results.len() as f64;
    let weighted = summarise(
        weighting.name(),
        weighting,
        results.iter().map(|r| r.weighted.0).collect(),
        results.iter().map(|r| &r.weighted.1).collect(),
        &counts,
    );
    let unit = summarise(
        Weighting::Unit.name(),
        Weighting::Unit,
        results.iter().map(|r| r.unit.0).collect(),
        results.iter().map(|r| &r.unit.1).collect(),
        &counts,
    );
    let b = prediction.bound.stats;
    let u = prediction.unit_weight.stats;
    Ok(McReport {
        config: cfg.clone(),
        scenario: *scenario,
        mean_rows,
        weighted_rms_over_bound: weighted.map_rms.quadratic_mean / b.rms_arcsec,
        weighted_max_over_bound: weighted.map_max.mean / b.expected_max_arcsec,
        unit_rms_over_prediction: unit.map_rms.quadratic_mean / u.rms_arcsec,
        unit_max_over_prediction: unit.map_max.mean / u.expected_max_arcsec,
        unit_over_weighted_rms: unit.map_rms.quadratic_mean / weighted.map_rms.quadratic_mean,
        prediction,
        prediction_curve,
        noise_free_map,
        weighted,
        unit,
        seconds: t0.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
    })
}

pub(crate) fn point_from_bound(n: usize, b: &BoundStats) -> AccuracyPoint {
    AccuracyPoint {
        images: n,
        map_max_arcsec: b.expected_max_arcsec,
        // The Monte Carlo curves are means over seeds, so the prediction is E[RMS].
        map_rms_arcsec: b.expected_rms_arcsec,
        map_mean_arcsec: b.expected_mean_arcsec,
        check_mean_arcsec: f64::NAN,
        check_rms_arcsec: f64::NAN,
        check_max_arcsec: f64::NAN,
    }
}

/// The curves of a report as plot series: both estimators (means over seeds) and both
/// predictions.
pub fn mc_series(r: &McReport) -> Vec<(String, Vec<AccuracyPoint>)> {
    let n = r.config.seeds;
    vec![
        (
            format!("navcal attitude-aware, mean of {n} seeds"),
            r.weighted.curve.iter().map(|p| p.mean).collect(),
        ),
        (
            format!("paper unit weights, mean of {n} seeds"),
            r.unit.curve.iter().map(|p| p.mean).collect(),
        ),
        (
            "Cramér-Rao bound".into(),
            r.prediction_curve
                .iter()
                .filter_map(|p| p.bound.map(|b| point_from_bound(p.images, &b)))
                .collect(),
        ),
        (
            "unit-weight prediction (sandwich)".into(),
            r.prediction_curve
                .iter()
                .filter_map(|p| p.unit_weight.map(|b| point_from_bound(p.images, &b)))
                .collect(),
        ),
    ]
}

/// Writes `mc.json`, `mc.md`, `mc-rms.svg` and `mc-max.svg` into `dir`.
pub fn write_mc_report(r: &McReport, dir: &Path) -> Result<(), StudyError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| StudyError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let json = serde_json::to_string_pretty(r).expect("reports serialise");
    let p = dir.join("mc.json");
    std::fs::write(&p, json).map_err(io(&p))?;
    let p = dir.join("mc.md");
    std::fs::write(&p, mc_markdown(r)).map_err(io(&p))?;
    if r.config.curve {
        let series = mc_series(r);
        let b = r.prediction.bound.stats;
        plot_accuracy_curves(
            &series,
            AccuracyMetric::MapRms,
            &[("Cramér-Rao bound, E[RMS]".into(), b.expected_rms_arcsec)],
            true,
            "E2 focal-plane RMS versus images (SPEC §7)",
            &dir.join("mc-rms.svg"),
        )?;
        plot_accuracy_curves(
            &series,
            AccuracyMetric::MapMax,
            &[
                (
                    "paper's claim".into(),
                    crate::experiment::paper_claims::E2_MAX_ARCSEC,
                ),
                ("bound, expected max".into(), b.expected_max_arcsec),
            ],
            true,
            "E2 focal-plane max error versus images (SPEC §7)",
            &dir.join("mc-max.svg"),
        )?;
    }
    Ok(())
}

fn fmt_opt(b: Option<&BoundStats>, f: fn(&BoundStats) -> f64) -> String {
    b.map(|b| format!("{:.3}", f(b)))
        .unwrap_or_else(|| "–".into())
}

/// The Monte Carlo report as markdown.
pub fn mc_markdown(r: &McReport) -> String {
    let mut s = String::new();
    let b = r.prediction.bound.stats;
    let j = r.prediction.bound_joint;
    let u = r.prediction.unit_weight.stats;
    let (w, p) = (&r.weighted, &r.unit);
    let _ = writeln!(
        s,
        "E2 Monte Carlo: {} seeds ({}..{}), {} images, {:.0} stars per run on average; noise {} px centroid, {}\" attitude per image; {:.1} s on {} threads.\n",
        r.config.seeds,
        r.config.first_seed,
        r.config.first_seed + r.config.seeds as u64 - 1,
        r.config.images,
        r.mean_rows,
        r.scenario.noise.centroid_sigma_px,
        r.scenario.noise.attitude_sigma_arcsec,
        r.seconds,
        r.threads
    );
    let _ = writeln!(s, "| focal-plane map (arcsec) | RMS: mean ± s.e. | RMS: quadratic mean | max: mean ± s.e. | mean |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for e in [w, p] {
        let _ = writeln!(
            s,
            "| {} | {:.4} ± {:.4} | {:.4} | {:.4} ± {:.4} | {:.4} |",
            e.name,
            e.map_rms.mean,
            e.map_rms.std_error,
            e.map_rms.quadratic_mean,
            e.map_max.mean,
            e.map_max.std_error,
            e.map_mean.mean
        );
    }
    let _ = writeln!(
        s,
        "| Cramér-Rao bound (mounting fixed; 20 parameters) | {:.4} (E) | {:.4} | {:.4} (E); worst pixel σ {:.4} | {:.4} (E) |",
        b.expected_rms_arcsec, b.rms_arcsec, b.expected_max_arcsec, b.max_pixel_sigma_arcsec, b.expected_mean_arcsec
    );
    let _ = writeln!(
        s,
        "| Cramér-Rao bound (mounting free; 23 parameters, {} unseen direction(s) dropped) | {:.4} (E) | {:.4} | {:.4} (E) | {:.4} (E) |",
        r.prediction.joint_dropped_directions, j.expected_rms_arcsec, j.rms_arcsec, j.expected_max_arcsec, j.expected_mean_arcsec
    );
    let _ = writeln!(
        s,
        "| unit-weight prediction (sandwich) | {:.4} (E) | {:.4} | {:.4} (E); worst pixel σ {:.4} | {:.4} (E) |",
        u.expected_rms_arcsec, u.rms_arcsec, u.expected_max_arcsec, u.max_pixel_sigma_arcsec, u.expected_mean_arcsec
    );
    let _ = writeln!(
        s,
        "| noise-free calibration (model error) | {:.1e} | | {:.1e} | {:.1e} |\n",
        r.noise_free_map.rms_arcsec, r.noise_free_map.max_arcsec, r.noise_free_map.mean_arcsec
    );
    let _ = writeln!(
        s,
        "(E) = expectation over parameter draws from the predicted covariance; the quadratic-mean column is `sqrt(mean(RMS²))`, which the prediction gives in closed form.\n"
    );
    let _ = writeln!(
        s,
        "- attitude-aware / bound: RMS {:.3}x, max {:.3}x",
        r.weighted_rms_over_bound, r.weighted_max_over_bound
    );
    let _ = writeln!(
        s,
        "- unit weights / sandwich prediction: RMS {:.3}x, max {:.3}x",
        r.unit_rms_over_prediction, r.unit_max_over_prediction
    );
    let _ = writeln!(
        s,
        "- unit weights / attitude-aware: RMS {:.2}x, max {:.2}x\n",
        r.unit_over_weighted_rms,
        p.map_max.mean / w.map_max.mean
    );
    if r.config.curve {
        let _ = writeln!(s, "Accuracy versus images (means over seeds; `seeds` = seeds whose calibration succeeded):\n");
        let _ = writeln!(s, "| images | navcal RMS | navcal max | seeds | paper RMS | paper max | seeds | bound E[RMS] | bound E[max] | sandwich E[RMS] | sandwich E[max] |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
        for pp in &r.prediction_curve {
            let n = pp.images;
            let est = |e: &EstimatorStudy| match e.curve.iter().find(|c| c.images == n) {
                Some(c) => format!(
                    "{:.3} | {:.3} | {}",
                    c.map_rms.mean, c.map_max.mean, c.seeds_ok
                ),
                None => "– | – | 0".into(),
            };
            let _ = writeln!(
                s,
                "| {n} | {} | {} | {} | {} | {} | {} |",
                est(w),
                est(p),
                fmt_opt(pp.bound.as_ref(), |b| b.expected_rms_arcsec),
                fmt_opt(pp.bound.as_ref(), |b| b.expected_max_arcsec),
                fmt_opt(pp.unit_weight.as_ref(), |b| b.expected_rms_arcsec),
                fmt_opt(pp.unit_weight.as_ref(), |b| b.expected_max_arcsec),
            );
        }
    }
    s
}

// ---------------------------------------------------------------------------------------
// Robust estimation

/// Settings of the robust study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustConfig {
    pub seed: u64,
    pub images: usize,
    pub wrong_star_fraction: f64,
    pub wrong_star_radius_deg: f64,
    pub losses: Vec<RobustLoss>,
    pub weighting: Weighting,
    pub degree: u32,
}

impl RobustConfig {
    /// Issue 7: 3 % wrong stars within 1°, Huber, Cauchy and clip at `k`, unit weights.
    pub fn issue7(k: f64) -> Self {
        Self {
            seed: 2016,
            images: 1000,
            wrong_star_fraction: 0.03,
            wrong_star_radius_deg: 1.0,
            losses: vec![
                RobustLoss::Huber { k },
                RobustLoss::Cauchy { k },
                RobustLoss::Clip { k },
            ],
            weighting: Weighting::Unit,
            degree: 3,
        }
    }
}

/// Whether a final robust weight `w` means the row's residual is beyond K robust standard
/// deviations (SPEC §9's definition of a rejected or down-weighted row), inverting each
/// loss's weight function at `z = k`: Huber `w < 1`, Cauchy `w < 1/2`, clip `w = 0`.
/// (Cauchy gives every row some `w < 1`, so "listed with w < 1" is not a flag for it.)
pub fn beyond_k(loss: &RobustLoss, w: f64) -> bool {
    match loss {
        RobustLoss::None => false,
        RobustLoss::Huber { .. } => w < 1.0,
        RobustLoss::Cauchy { .. } => w < 0.5,
        RobustLoss::Clip { .. } => w == 0.0,
    }
}

/// The data a robust-study calibration runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustData {
    /// No wrong stars (same seed: the same noise).
    Clean,
    /// With the wrong stars.
    Bad,
    /// The bad data with the wrong rows deleted: what a perfect outlier rejection gives.
    Oracle,
}

impl RobustData {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Clean => "clean",
            Self::Bad => "bad",
            Self::Oracle => "bad minus wrong rows",
        }
    }
}

/// One calibration of the robust study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustCase {
    /// `none`, `huber`, `cauchy`, `clip`.
    pub loss: String,
    pub k: f64,
    pub data: RobustData,
    pub map: MapStats,
    /// Map max / the clean plain least-squares run's map max.
    pub max_over_clean: f64,
    /// Map max / the oracle run's (bad data minus the wrong rows, plain least squares).
    pub max_over_oracle: f64,
    /// Rows the result lists (final weight < 1).
    pub listed: usize,
    /// Wrong rows flagged (residual beyond K, [`beyond_k`]) and their fraction.
    pub wrong_flagged: usize,
    pub wrong_flagged_fraction: f64,
    /// Good rows flagged and their fraction of the good rows.
    pub good_flagged: usize,
    pub good_flagged_fraction: f64,
    pub mounting_deg: [f64; 3],
    pub seconds: f64,
}

/// Everything `study robust` computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustReport {
    pub config: RobustConfig,
    pub rows: usize,
    pub wrong_rows: usize,
    pub cases: Vec<RobustCase>,
    pub seconds: f64,
}

impl RobustReport {
    /// The case of a loss kind (`none`, `huber`, ...) on some data.
    pub fn case(&self, loss: &str, data: RobustData) -> Option<&RobustCase> {
        self.cases.iter().find(|c| c.loss == loss && c.data == data)
    }
}

fn loss_name(l: &RobustLoss) -> (&'static str, f64) {
    let k = match l {
        RobustLoss::None => 0.0,
        other => other.k(),
    };
    (l.name(), k)
}

/// The robust study of issue 7 part 2: plain least squares on clean data, on data with
/// misidentified stars and on that data with the wrong rows deleted (the oracle); then each
/// robust loss on the bad data and on the clean data (what it costs when nothing is wrong).
pub fn robust_study(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    cfg: &RobustConfig,
    progress: &dyn Fn(&str),
) -> Result<RobustReport, StudyError> {
    let t0 = Instant::now();
    let mut clean_s = *scenario;
    clean_s.seed = cfg.seed;
    clean_s.images = cfg.images;
    clean_s.wrong_star_fraction = 0.0;
    let mut bad_s = clean_s;
    bad_s.wrong_star_fraction = cfg.wrong_star_fraction;
    bad_s.wrong_star_radius_deg = cfg.wrong_star_radius_deg;
    progress("simulating clean and misidentified data");
    let sim = |s: &Scenario| {
        simulate(s, catalog).map_err(|source| StudyError::Simulation {
            seed: s.seed,
            source,
        })
    };
    let clean = sim(&clean_s)?;
    let bad = sim(&bad_s)?;
    let clean_obs = clean.calibration_observations();
    let bad_obs = bad.calibration_observations();
    let check = clean.check_observations();
    let wrong: std::collections::HashSet<u64> =
        bad.truth.misidentified_lines().into_iter().collect();
    let oracle_obs: Vec<Observation> = bad_obs
        .iter()
        .filter(|o| !wrong.contains(&o.line))
        .copied()
        .collect();
    let rows = bad_obs.len();

    let mut jobs: Vec<(RobustLoss, RobustData)> = vec![
        (RobustLoss::None, RobustData::Clean),
        (RobustLoss::None, RobustData::Bad),
        (RobustLoss::None, RobustData::Oracle),
    ];
    for l in &cfg.losses {
        jobs.push((*l, RobustData::Bad));
        jobs.push((*l, RobustData::Clean));
    }
    progress(&format!("{} calibrations", jobs.len()));
    type Outcome = (
        RobustLoss,
        RobustData,
        MapStats,
        Vec<(u64, f64)>,
        [f64; 3],
        f64,
    );
    let results: Vec<Outcome> = jobs
        .par_iter()
        .map(|&(loss, data)| {
            let t = Instant::now();
            let (s, obs) = match data {
                RobustData::Clean => (&clean, &clean_obs),
                RobustData::Bad => (&bad, &bad_obs),
                RobustData::Oracle => (&bad, &oracle_obs),
            };
            let c = cfg.weighting.config(cfg.degree, loss);
            let (map, _, run) =
                run_e2(s, obs, &check, &c).map_err(|source| StudyError::Calibration {
                    what: format!("{} on {} data", loss_name(&loss).0, data.name()),
                    seed: cfg.seed,
                    source,
                })?;
            // What the result file lists: the last stage's flags (the pipeline's rule).
            let flagged = run
                .summary
                .stages
                .last()
                .map(|(_, st)| st.flagged.clone())
                .unwrap_or_default();
            Ok((
                loss,
                data,
                map,
                flagged,
                run.mounting.degrees(),
                t.elapsed().as_secs_f64(),
            ))
        })
        .collect::<Result<_, StudyError>>()?;
    let max_of = |d: RobustData| {
        results
            .iter()
            .find(|r| r.0 == RobustLoss::None && r.1 == d)
            .map(|r| r.2.max_arcsec)
            .expect("the plain runs are jobs")
    };
    let (clean_max, oracle_max) = (max_of(RobustData::Clean), max_of(RobustData::Oracle));
    let cases = results
        .into_iter()
        .map(|(loss, data, map, flagged, mounting_deg, seconds)| {
            let (name, k) = loss_name(&loss);
            let has_wrong = data == RobustData::Bad;
            let n_wrong = if has_wrong { wrong.len() } else { 0 };
            let n_good = match data {
                RobustData::Clean => clean_obs.len(),
                RobustData::Bad => rows - n_wrong,
                RobustData::Oracle => oracle_obs.len(),
            };
            let count = |want_wrong: bool| {
                flagged
                    .iter()
                    .filter(|(line, w)| {
                        beyond_k(&loss, *w) && (has_wrong && wrong.contains(line)) == want_wrong
                    })
                    .count()
            };
            let frac = |c: usize, n: usize| if n == 0 { 0.0 } else { c as f64 / n as f64 };
            let (wf, gf) = (count(true), count(false));
            RobustCase {
                loss: name.into(),
                k,
                data,
                map,
                max_over_clean: map.max_arcsec / clean_max,
                max_over_oracle: map.max_arcsec / oracle_max,
                listed: flagged.len(),
                wrong_flagged: wf,
                wrong_flagged_fraction: frac(wf, n_wrong),
                good_flagged: gf,
                good_flagged_fraction: frac(gf, n_good),
                mounting_deg,
                seconds,
            }
        })
        .collect();
    Ok(RobustReport {
        config: cfg.clone(),
        rows,
        wrong_rows: wrong.len(),
        cases,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The robust report as markdown.
pub fn robust_markdown(r: &RobustReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Robust study: seed {}, {} images, {} rows of which {} ({:.2} %) name a wrong star within {}°; weighting: {}; flagged = residual beyond K robust σ (Huber w < 1, Cauchy w < 1/2, clip w = 0); {:.1} s.\n",
        r.config.seed,
        r.config.images,
        r.rows,
        r.wrong_rows,
        100.0 * r.wrong_rows as f64 / r.rows.max(1) as f64,
        r.config.wrong_star_radius_deg,
        r.config.weighting.name(),
        r.seconds
    );
    let _ = writeln!(s, "| loss | k | data | map max \" | max / clean | max / oracle | map RMS \" | rows listed in the result | wrong flagged | good flagged | s |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for c in &r.cases {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} ({:.2} %) | {} ({:.3} %) | {:.2} |",
            c.loss,
            c.k,
            c.data.name(),
            c.map.max_arcsec,
            c.max_over_clean,
            c.max_over_oracle,
            c.map.rms_arcsec,
            c.listed,
            c.wrong_flagged,
            100.0 * c.wrong_flagged_fraction,
            c.good_flagged,
            100.0 * c.good_flagged_fraction,
            c.seconds
        );
    }
    s
}

/// Writes `robust.json` and `robust.md` into `dir`.
pub fn write_robust_report(r: &RobustReport, dir: &Path) -> Result<(), StudyError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| StudyError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let p = dir.join("robust.json");
    std::fs::write(
        &p,
        serde_json::to_string_pretty(r).expect("reports serialise"),
    )
    .map_err(io(&p))?;
    let p = dir.join("robust.md");
    std::fs::write(&p, robust_markdown(r)).map_err(io(&p))?;
    Ok(())
}

/// One loss over many seeds (its runs on the bad data).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustSummary {
    pub loss: String,
    pub k: f64,
    pub seeds: usize,
    pub max_over_clean: SeedStats,
    /// Seeds whose map max is within 10 % of the clean run's (ratio ≤ 1.1).
    pub within_10_percent_of_clean: usize,
    pub max_over_oracle: SeedStats,
    /// Lowest fraction of wrong rows flagged over the seeds.
    pub worst_wrong_flagged_fraction: f64,
    /// Highest fraction of good rows flagged over the seeds.
    pub worst_good_flagged_fraction: f64,
}

/// The robust study over `seeds` consecutive seeds from `cfg.seed`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustSeedsReport {
    pub per_seed: Vec<RobustReport>,
    pub summary: Vec<RobustSummary>,
    pub seconds: f64,
}

/// [`robust_study`] for seeds `cfg.seed .. cfg.seed + seeds`, summarised per loss.
pub fn robust_seeds(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    cfg: &RobustConfig,
    seeds: usize,
    progress: &dyn Fn(&str),
) -> Result<RobustSeedsReport, StudyError> {
    if seeds == 0 {
        return Err(StudyError::Config("need at least one seed".into()));
    }
    let t0 = Instant::now();
    let mut per_seed = Vec::with_capacity(seeds);
    for k in 0..seeds as u64 {
        let mut c = cfg.clone();
        c.seed = cfg.seed + k;
        progress(&format!("seed {}", c.seed));
        per_seed.push(robust_study(scenario, catalog, &c, &|_| {})?);
    }
    let mut losses = vec![RobustLoss::None];
    losses.extend(cfg.losses.iter().copied());
    let summary = losses
        .iter()
        .map(|l| {
            let (name, k) = loss_name(l);
            let cases: Vec<&RobustCase> = per_seed
                .iter()
                .filter_map(|r| r.case(name, RobustData::Bad))
                .collect();
            let col = |f: fn(&RobustCase) -> f64| cases.iter().map(|c| f(c)).collect::<Vec<_>>();
            RobustSummary {
                loss: name.into(),
                k,
                seeds: cases.len(),
                max_over_clean: SeedStats::of(&col(|c| c.max_over_clean)),
                within_10_percent_of_clean: cases
                    .iter()
                    .filter(|c| c.max_over_clean <= 1.1)
                    .count(),
                max_over_oracle: SeedStats::of(&col(|c| c.max_over_oracle)),
                worst_wrong_flagged_fraction: col(|c| c.wrong_flagged_fraction)
                    .into_iter()
                    .fold(f64::INFINITY, f64::min),
                worst_good_flagged_fraction: col(|c| c.good_flagged_fraction)
                    .into_iter()
                    .fold(0.0, f64::max),
            }
        })
        .collect();
    Ok(RobustSeedsReport {
        per_seed,
        summary,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The many-seed summary as markdown.
pub fn robust_seeds_markdown(r: &RobustSeedsReport) -> String {
    let mut s = String::new();
    let first = &r.per_seed[0];
    let _ = writeln!(
        s,
        "Robust study over {} seeds ({}..{}), {} images each, {}; {:.1} s. Runs on the data with wrong stars:\n",
        r.per_seed.len(),
        first.config.seed,
        first.config.seed + r.per_seed.len() as u64 - 1,
        first.config.images,
        first.config.weighting.name(),
        r.seconds
    );
    let _ = writeln!(s, "| loss | k | max / clean: mean | range | seeds ≤ 1.1 | max / oracle: mean | range | wrong flagged (worst seed) | good flagged (worst seed) |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for c in &r.summary {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.3} – {:.3} | {} / {} | {:.3} | {:.3} – {:.3} | {:.2} % | {:.3} % |",
            c.loss,
            c.k,
            c.max_over_clean.mean,
            c.max_over_clean.min,
            c.max_over_clean.max,
            c.within_10_percent_of_clean,
            c.seeds,
            c.max_over_oracle.mean,
            c.max_over_oracle.min,
            c.max_over_oracle.max,
            100.0 * c.worst_wrong_flagged_fraction,
            100.0 * c.worst_good_flagged_fraction
        );
    }
    s
}

/// Silence for callers that do not report progress.
pub fn no_progress(_: &str) {}
