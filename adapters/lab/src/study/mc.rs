//! `navcal study mc`: the Monte Carlo of the paper's E2 setup (docs/spec.md §7) over seeds, navcal's
//! attitude-aware weighting against the paper's unit weights, each against the Cramér-Rao
//! bound and the unit-weight prediction, with its report and plots.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use navcal_catalogs::Catalog;
use navcal_estimator::RobustLoss;
use navcal_sim::crb::{accuracy_bound, AccuracyBound, BoundStats, NoiseModel};
use navcal_sim::evaluate::{accuracy_image_counts, AccuracyPoint, MapStats};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{run_e2, StudyError, Weighting};
use crate::judge::first_images;
use crate::plots::{plot_accuracy_curves, AccuracyMetric};
use crate::prediction::{point_from_bound, prediction_curve, PredictionPoint};
use crate::stats::SeedStats;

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
            draws: navcal_sim::crb::DEFAULT_DRAWS,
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

/// The Monte Carlo study. `scenario` gives everything but the seed and the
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
    let json = navcal_io::nonfinite::to_string_pretty(r).expect("reports serialise");
    let p = dir.join("mc.json");
    navcal_io::atomic::write_atomic(&p, json).map_err(io(&p))?;
    let p = dir.join("mc.md");
    navcal_io::atomic::write_atomic(&p, mc_markdown(r)).map_err(io(&p))?;
    if r.config.curve {
        let series = mc_series(r);
        let b = r.prediction.bound.stats;
        plot_accuracy_curves(
            &series,
            AccuracyMetric::MapRms,
            &[("Cramér-Rao bound, E[RMS]".into(), b.expected_rms_arcsec)],
            true,
            "E2 focal-plane RMS versus images (docs/spec.md §7)",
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
            "E2 focal-plane max error versus images (docs/spec.md §7)",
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
