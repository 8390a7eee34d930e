//! `navcal experiment thermal` (docs/time-varying.md, docs/spec.md §15; issue 15's results):
//! on a drifting scenario (the `[drift]` of `adapters/lab/configs/thermal.toml`), in one run,
//!
//! 1. the focal-plane error against time of the constant calibration and of the
//!    time-varying one (the camera file's dependence = the drift's terms), each evaluated at
//!    the sample's `t`/`temp_c` through the calibration JSON's own dependence
//!    ([`Calibration::at`], the path of `navcal los --t --temp-c`) against the simulator's
//!    drifting truth ([`DriftSection::camera`], [`DriftSection::mounting`]);
//! 2. a Monte Carlo of the time-varying calibration against the Cramér–Rao bound of the
//!    augmented model (the coefficients' columns in the Fisher information,
//!    [`augmented_covariance`]), propagated to the same pixels and times
//!    ([`augmented_los_jacobian`]), and per coefficient;
//! 3. the exponential-forgetting tracker ([`navcal_pipeline::track::track`]) for several λ:
//!    the gain and delay of the once-per-orbit pitch term and the noise about it, beside the
//!    theory of the exponential filter `x_k = λ x_{k−1} + (1−λ) y_k`;
//! 4. calibrations on the first 1, 2, 4, … orbits: σ of each Fourier coefficient, its
//!    multiple correlation with the eliminated per-image attitude rotations, and the orbits
//!    where each axis's amplitude is detected.
//!
//! It writes `report.md`, `results.json`, one CSV per table and the SVG figures.

use std::f64::consts::TAU;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Matrix3, Vector3};
use navcal_catalogs::Catalog;
use navcal_estimator::SliceSource;
use navcal_io::calib_file::{Calibration, InputInfo};
use navcal_models::dependence::Conditions;
use navcal_models::frames::Mounting;
use navcal_models::problems::CalibrationProblem;
use navcal_models::{CameraModel, Observation, StrictCamera};
use navcal_pipeline::request::{self, CalibrationRequest};
use navcal_pipeline::track::{track, TrackConfig};
use navcal_pipeline::{formal_std_devs, CalibrationRun};
use navcal_sim::crb::{augmented_covariance, augmented_los_jacobian, NoiseModel};
use navcal_sim::drift::{DriftSection, DriftTruth};
use navcal_sim::evaluate::{angle_between, ARCSEC_PER_RAD};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::{simulate, Simulation};
use plotters::prelude::SeriesLabelPosition;
use serde::{Deserialize, Serialize};

use crate::experiment::ExperimentError;
use crate::judge::first_images;
use crate::plots::{plot_bars, plot_lines, Line, PlotError};
use crate::stats::SeedStats;

/// What `--quick` replaces.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuickSection {
    pub runs: usize,
    pub images: usize,
    pub lambdas: Vec<f64>,
    pub figure_lambdas: Vec<f64>,
    pub orbits: Vec<usize>,
}

/// The `experiment thermal` config (`adapters/lab/configs/thermal.toml`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThermalConfig {
    /// Monte Carlo runs (seeds `first_seed`, `first_seed + 1`, …).
    pub runs: usize,
    pub first_seed: u64,
    /// Pixels per detector axis of the focal-plane grid.
    pub grid: usize,
    pub samples_per_orbit: usize,
    pub lambdas: Vec<f64>,
    pub track_batch_images: usize,
    pub figure_lambdas: Vec<f64>,
    pub orbits: Vec<usize>,
    pub detect_sigmas: f64,
    pub quick: QuickSection,
    /// The drifting scenario (its `[drift]` is required).
    pub scenario: Scenario,
}

impl ThermalConfig {
    /// The shipped config.
    pub const DEFAULT_TOML: &'static str = include_str!("../configs/thermal.toml");

    pub fn parse(text: &str, origin: &str) -> Result<Self, ExperimentError> {
        let bad = |message: String| ExperimentError::Config {
            path: origin.into(),
            message,
        };
        let cfg: Self = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        if cfg.scenario.drift.is_none() {
            return Err(bad(
                "the scenario has no [scenario.drift]: nothing drifts".into()
            ));
        }
        if cfg.grid < 2 || cfg.samples_per_orbit == 0 || cfg.track_batch_images == 0 {
            return Err(bad(
                "grid must be >= 2, samples_per_orbit and track_batch_images >= 1".into(),
            ));
        }
        if let Some(l) = cfg
            .lambdas
            .iter()
            .chain(&cfg.quick.lambdas)
            .find(|l| !(**l > 0.0 && **l < 1.0))
        {
            return Err(bad(format!("forgetting factor {l} is not in (0, 1)")));
        }
        if !(cfg.detect_sigmas.is_finite() && cfg.detect_sigmas > 0.0) {
            return Err(bad(format!(
                "detect_sigmas must be > 0, got {}",
                cfg.detect_sigmas
            )));
        }
        Ok(cfg)
    }

    /// The config with its `[quick]` values in place.
    pub fn quick(mut self) -> Self {
        let q = self.quick.clone();
        self.runs = q.runs;
        self.scenario.images = q.images;
        self.lambdas = q.lambdas;
        self.figure_lambdas = q.figure_lambdas;
        self.orbits = q.orbits;
        self
    }

    fn drift(&self) -> DriftSection {
        self.scenario.drift.expect("parse checked [drift]")
    }
}

/// One sample time of the focal-plane error, arcsec over the pixel grid.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct TimeSample {
    pub t_s: f64,
    pub temp_c: f64,
    pub constant_rms: f64,
    pub constant_max: f64,
    pub varying_rms: f64,
    pub varying_max: f64,
}

/// One coefficient of the first seed's time-varying calibration against its truth.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Recovered {
    pub name: String,
    /// Display unit (arcsec, µm/K, px/K).
    pub unit: String,
    pub truth: f64,
    pub estimate: f64,
    pub formal_sigma: f64,
    pub z: f64,
}

/// Part 1: constant against time-varying calibration.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Comparison {
    pub samples: Vec<TimeSample>,
    /// Quadratic mean over samples (and pixels) of the error, arcsec.
    pub constant_rms: f64,
    pub constant_worst: f64,
    pub varying_rms: f64,
    pub varying_worst: f64,
    pub recovered: Vec<Recovered>,
    /// Each stage's a posteriori variance factor σ0² (its formal σ are scaled by √σ0²).
    pub variance_factors: Vec<(String, f64)>,
}

/// One coefficient over the Monte Carlo.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CoefficientMc {
    pub name: String,
    pub unit: String,
    pub truth: f64,
    pub mean_error: f64,
    /// RMS of (estimate − truth).
    pub mc_rms: f64,
    /// Root mean over seeds of the bound's variance.
    pub crb_sigma: f64,
    /// Root mean over seeds of the calibration's formal variance.
    pub formal_sigma: f64,
    pub ratio: f64,
}

/// Part 2: the Monte Carlo against the augmented model's Cramér–Rao bound.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MonteCarlo {
    pub runs: usize,
    /// Per seed: focal-plane RMS over pixels and times of the calibration, and of the bound.
    pub per_seed_rms: Vec<f64>,
    pub per_seed_bound: Vec<f64>,
    /// `sqrt(mean over seeds of the mean-square error)`.
    pub mc_rms: f64,
    /// `sqrt(mean over seeds of the bound's mean-square error)`.
    pub crb_rms: f64,
    pub ratio: f64,
    /// One standard error of the ratio (from the spread of the per-seed mean squares).
    pub ratio_std_error: f64,
    /// Parameters the bound treats as unknown (those the calibration's stages freed).
    pub free: Vec<String>,
    pub dropped_directions: usize,
    pub coefficients: Vec<CoefficientMc>,
}

/// One forgetting factor of the tracker.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrackRow {
    pub lambda: f64,
    /// `1/(1 − λ)` batches.
    pub memory_batches: f64,
    /// Fitted amplitude of the once-per-orbit pitch term over the truth's.
    pub gain: f64,
    pub gain_theory: f64,
    /// Delay of that term, minutes (its phase lag over the orbit's angular rate).
    pub delay_min: f64,
    pub delay_theory_min: f64,
    /// The low-frequency approximation `λ/(1 − λ)` batches, minutes.
    pub delay_approx_min: f64,
    /// RMS about the fitted sinusoid (the steady-state noise), arcsec.
    pub noise_arcsec: f64,
    /// `σ₁ √((1 − λ)/(1 + λ))`.
    pub noise_theory_arcsec: f64,
    /// RMS of (tracked − truth) after start-up (lag and noise together), arcsec.
    pub error_rms_arcsec: f64,
    /// Mean formal σ after start-up, arcsec.
    pub formal_sigma_arcsec: f64,
    pub points: usize,
}

/// Part 3: the tracker.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Tracking {
    pub batch_images: usize,
    /// σ₁: pitch σ of one batch, from the tracker's steady-state information
    /// (`σ_formal² = (1 − λ) σ₁²`), median over λ.
    pub batch_sigma_arcsec: f64,
    pub rows: Vec<TrackRow>,
    /// (λ, [(t s, tracked pitch − reference ″)]) for the figure; the truth beside.
    pub series: Vec<(f64, Vec<(f64, f64)>)>,
    pub truth: Vec<(f64, f64)>,
}

/// One Fourier coefficient in one orbit count.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OrbitCoefficient {
    pub name: String,
    pub estimate_arcsec: f64,
    pub formal_sigma_arcsec: f64,
    /// Cramér–Rao σ with the per-image attitude rotations eliminated, and with the attitude
    /// known.
    pub crb_sigma_arcsec: f64,
    pub crb_sigma_known_attitude_arcsec: f64,
    /// Multiple correlation with the attitude rotations: `sqrt(1 − σ_known²/σ²)`.
    pub attitude_correlation: f64,
}

/// One orbit count.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OrbitRow {
    pub orbits: usize,
    pub images: usize,
    pub coefficients: Vec<OrbitCoefficient>,
    /// Per axis (pitch, roll, yaw): formal σ of the amplitude `sqrt(c² + s²)` at the truth,
    /// its true value over it, and the estimated amplitude.
    pub amplitude_sigma_arcsec: [f64; 3],
    pub amplitude_snr: [f64; 3],
    pub amplitude_estimate_arcsec: [f64; 3],
    /// The same from the Cramér–Rao σ (what the Monte Carlo says the estimator attains).
    pub amplitude_crb_sigma_arcsec: [f64; 3],
    pub amplitude_crb_snr: [f64; 3],
}

/// Part 4.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Separation {
    pub rows: Vec<OrbitRow>,
    pub detect_sigmas: f64,
    /// Per axis: the fewest orbits of those run where the amplitude is over
    /// `detect_sigmas` formal σ, and the count where it would be with σ ∝ 1/√orbits from the
    /// longest run.
    pub detected_at: [Option<usize>; 3],
    pub detected_extrapolated: [f64; 3],
    /// The same by the Cramér–Rao σ.
    pub detected_at_crb: [Option<usize>; 3],
    pub detected_extrapolated_crb: [f64; 3],
}

/// Everything `experiment thermal` computed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ThermalReport {
    pub scenario: Scenario,
    pub quick: bool,
    pub rows: usize,
    pub images: usize,
    pub orbits: f64,
    pub grid: usize,
    pub comparison: Comparison,
    pub monte_carlo: MonteCarlo,
    pub tracking: Tracking,
    pub separation: Separation,
    pub seconds: f64,
}

const AXES: [&str; 3] = ["pitch", "roll", "yaw"];

/// The truth of one simulation: the reference camera and mounting and how they drift.
struct Truth<'a> {
    drift: DriftSection,
    camera: &'a StrictCamera,
    mounting: Mounting,
    terms: &'a DriftTruth,
}

impl Truth<'_> {
    fn conditions(&self, t: f64) -> Conditions {
        Conditions {
            t: Some(t),
            temp_c: Some(self.drift.temperature(t)),
        }
    }

    /// ADCS lines of sight of `grid` at `at`.
    fn lines_of_sight(&self, grid: &[(f64, f64)], at: Conditions) -> Vec<Vector3<f64>> {
        let cam = self.drift.camera(self.camera, at);
        let mt = self.drift.mounting(&self.mounting, at).matrix().transpose();
        grid.iter()
            .map(|&(s, l)| mt * cam.line_of_sight(s, l))
            .collect()
    }

    /// The true coefficients in the order of `names` (0 for a term the drift lacks).
    fn coefficients(&self, names: &[String]) -> Vec<f64> {
        names
            .iter()
            .map(|n| {
                self.terms
                    .coefficients
                    .iter()
                    .find(|(m, _)| m == n)
                    .map_or(0.0, |(_, v)| *v)
            })
            .collect()
    }
}

/// The `grid × grid` pixels over the detector's pixel centres.
fn pixel_grid(camera: &dyn CameraModel, n: usize) -> Vec<(f64, f64)> {
    let d = camera.detector();
    let at = |k: usize, size: u32| k as f64 * (size as f64 - 1.0) / (n as f64 - 1.0);
    (0..n)
        .flat_map(|j| (0..n).map(move |i| (i, j)))
        .map(|(i, j)| (at(i, d.width), at(j, d.height)))
        .collect()
}

/// (RMS, max) over `grid` of the angle between a calibration's lines of sight at `at` and
/// `truth`, arcsec.
fn map_error(
    calib: &Calibration,
    grid: &[(f64, f64)],
    at: Conditions,
    truth: &[Vector3<f64>],
) -> Result<(f64, f64), ExperimentError> {
    let (m, cam) = calib.at(at).map_err(ExperimentError::Evaluation)?;
    let mt = m.matrix().transpose();
    let (mut s2, mut mx) = (0.0f64, 0.0f64);
    for (&(s, l), want) in grid.iter().zip(truth) {
        let e = angle_between(&(mt * cam.line_of_sight(s, l)), want) * ARCSEC_PER_RAD;
        s2 += e * e;
        mx = mx.max(e);
    }
    Ok(((s2 / grid.len() as f64).sqrt(), mx))
}

/// Calibrates `obs` as `navcal calibrate --model strict` with navcal's weighting (the
/// scenario's noise, the per-image attitude term), from the ground camera, with the
/// dependence `terms` (None: constants).
fn calibrate(
    id: &str,
    sim: &Simulation,
    obs: &[Observation],
    terms: Option<&DriftTruth>,
) -> Result<(Calibration, CalibrationRun), ExperimentError> {
    let mut camera = sim.truth.ground.camera_file();
    if let Some(t) = terms {
        camera.dependence = t.terms.clone();
    }
    let noise = &sim.truth.scenario.noise;
    let req = CalibrationRequest {
        model: "strict".into(),
        scheme: "stepwise".into(),
        centroid_sigma_px: Some(noise.centroid_sigma_px),
        attitude_sigma_arcsec: Some(noise.attitude_sigma_arcsec),
        threads: 1,
        ..CalibrationRequest::default()
    };
    let images = obs.last().map_or(0, |o| o.image + 1);
    let input = InputInfo {
        obs_file: format!("<{id}>"),
        rows: obs.len() as u64,
        images,
        ..InputInfo::default()
    };
    request::run(&req, &camera, None, SliceSource::new(obs), input).map_err(|source| {
        ExperimentError::Calibration {
            id: id.into(),
            source,
        }
    })
}

/// The indices of the run's vector that some stage freed, and the coefficients' names.
fn freed(run: &CalibrationRun) -> (Vec<usize>, Vec<String>) {
    let problem = run.problem();
    let params = problem.parameters_owned();
    let mut free: Vec<usize> = run
        .summary
        .stages
        .iter()
        .filter_map(|(_, s)| s.diagnostics.as_ref())
        .flat_map(|d| d.parameters.iter())
        .filter_map(|n| params.iter().position(|p| &p.name == n))
        .collect();
    free.sort_unstable();
    free.dedup();
    let names = params[problem.n_base()..]
        .iter()
        .map(|p| p.name.clone())
        .collect();
    (free, names)
}

/// How a coefficient is shown: arcsec for the mounting's, µm/K for the focal length's,
/// the internal unit otherwise.
fn display(name: &str) -> (&'static str, f64) {
    if AXES.iter().any(|a| name.starts_with(&format!("{a}."))) {
        ("arcsec", ARCSEC_PER_RAD)
    } else if name.starts_with("f.") {
        ("µm/K", 1e3)
    } else {
        ("", 1.0)
    }
}

/// The bound's mean-square focal-plane error over `grid` and `times` (rad²).
fn bound_mean_square(
    problem: &CalibrationProblem,
    x: &[f64],
    cov: &navcal_sim::crb::ParameterCovariance,
    grid: &[(f64, f64)],
    times: &[Conditions],
) -> Result<f64, ExperimentError> {
    let p = cov.free.len();
    let mut sum = 0.0;
    for &at in times {
        for &(s, l) in grid {
            let g = augmented_los_jacobian(problem, x, &cov.free, at, s, l)?;
            for a in 0..p {
                for b in 0..p {
                    let dot = g[a][0] * g[b][0] + g[a][1] * g[b][1] + g[a][2] * g[b][2];
                    sum += dot * cov.covariance[(a, b)];
                }
            }
        }
    }
    Ok(sum / (grid.len() * times.len()) as f64)
}

/// Runs the four parts; `progress` hears what is being done.
pub fn run_thermal(
    cfg: &ThermalConfig,
    quick: bool,
    catalog: &dyn Catalog,
    progress: &dyn Fn(&str),
) -> Result<ThermalReport, ExperimentError> {
    let t0 = Instant::now();
    let drift = cfg.drift();
    let mut scenario = cfg.scenario;
    scenario.seed = cfg.first_seed;
    progress("simulating the drifting scenario");
    let sim = simulate(&scenario, catalog)?;
    let obs = sim.calibration_observations();
    let terms =
        sim.truth.drift.as_ref().ok_or_else(|| {
            ExperimentError::Evaluation("the simulation has no drift truth".into())
        })?;
    let truth = Truth {
        drift,
        camera: &sim.truth.true_camera,
        mounting: sim.truth.true_mounting(),
        terms,
    };
    let grid = pixel_grid(&sim.truth.true_camera, cfg.grid);
    let span = scenario.images as f64 * drift.image_interval_s;
    let dt = drift.orbit_period_s / cfg.samples_per_orbit as f64;
    let times: Vec<f64> = (0..)
        .map(|k| k as f64 * dt)
        .take_while(|t| *t < span)
        .collect();
    let conditions: Vec<Conditions> = times.iter().map(|&t| truth.conditions(t)).collect();
    let truth_los: Vec<Vec<Vector3<f64>>> = conditions
        .iter()
        .map(|&at| truth.lines_of_sight(&grid, at))
        .collect();

    progress("constant and time-varying calibration");
    let (constant, constant_run) = calibrate("constant", &sim, &obs, None)?;
    let (varying, varying_run) = calibrate("time-varying", &sim, &obs, Some(terms))?;
    let mut samples = Vec::new();
    for ((&t, &at), want) in times.iter().zip(&conditions).zip(&truth_los) {
        let (cr, cm) = map_error(&constant, &grid, at, want)?;
        let (vr, vm) = map_error(&varying, &grid, at, want)?;
        samples.push(TimeSample {
            t_s: t,
            temp_c: at.temp_c.unwrap_or(f64::NAN),
            constant_rms: cr,
            constant_max: cm,
            varying_rms: vr,
            varying_max: vm,
        });
    }
    let qm = |f: fn(&TimeSample) -> f64| SeedStats::of(&samples.iter().map(f).collect::<Vec<_>>());
    let (free, coef_names) = freed(&varying_run);
    let n_base = varying_run.problem().n_base();
    let true_coefs = truth.coefficients(&coef_names);
    let sigma = formal_std_devs(&varying_run);
    let recovered = coef_names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let (unit, scale) = display(name);
            let est = varying_run.coefficients[k];
            let sd = sigma[n_base + k].unwrap_or(f64::NAN);
            Recovered {
                name: name.clone(),
                unit: unit.into(),
                truth: true_coefs[k] * scale,
                estimate: est * scale,
                formal_sigma: sd * scale,
                z: (est - true_coefs[k]) / sd,
            }
        })
        .collect();
    let comparison = Comparison {
        constant_rms: qm(|s| s.constant_rms).quadratic_mean,
        constant_worst: qm(|s| s.constant_max).max,
        varying_rms: qm(|s| s.varying_rms).quadratic_mean,
        varying_worst: qm(|s| s.varying_max).max,
        samples,
        recovered,
        variance_factors: varying_run
            .summary
            .stages
            .iter()
            .map(|(n, st)| {
                (
                    n.clone(),
                    st.diagnostics
                        .as_ref()
                        .map_or(f64::NAN, |d| d.variance_factor),
                )
            })
            .collect(),
    };

    let monte_carlo = monte_carlo(cfg, catalog, &grid, &times, &free, progress)?;

    progress("tracking with exponential forgetting");
    let tracking = tracking(cfg, &sim, &obs, &truth, &constant_run)?;

    progress("calibrations on the first orbits");
    let separation = separation(cfg, &sim, &obs, &truth, &free)?;

    let images = obs.last().map_or(0, |o| o.image as usize + 1);
    Ok(ThermalReport {
        scenario,
        quick,
        rows: obs.len(),
        images,
        orbits: span / drift.orbit_period_s,
        grid: cfg.grid,
        comparison,
        monte_carlo,
        tracking,
        separation,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Part 2: `cfg.runs` seeds of the time-varying calibration against the augmented bound.
fn monte_carlo(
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
fn tracking(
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

/// Part 4: the time-varying calibration on the first `orbits` orbits.
fn separation(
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

fn write(path: &Path, text: &str) -> Result<(), ExperimentError> {
    navcal_io::atomic::write_atomic(path, text)
        .map_err(|e| ExperimentError::Evaluation(format!("writing {}: {e}", path.display())))
}

fn plot_err(e: PlotError) -> ExperimentError {
    ExperimentError::Evaluation(e.to_string())
}

/// The report's Markdown tables (the text docs/time-varying.md pastes).
pub fn thermal_markdown(r: &ThermalReport) -> String {
    let mut md = String::new();
    let d = r.scenario.drift.unwrap_or_default();
    let c = &r.comparison;
    let _ = writeln!(
        md,
        "## Constant against time-varying calibration\n\n\
         Focal-plane error (angle between calibrated and true line of sight, ADCS frame, over a \
         {g} × {g} pixel grid), arcsec, over the first orbit (seed {seed}; the statistics over \
         all {n} samples of the {o:.1} orbits):\n",
        g = r.grid,
        seed = r.scenario.seed,
        n = c.samples.len(),
        o = r.orbits,
    );
    let _ = writeln!(
        md,
        "| t (min) | T (°C) | constant RMS | constant max | time-varying RMS | time-varying max |\n|---:|---:|---:|---:|---:|---:|"
    );
    for s in c.samples.iter().take_while(|s| s.t_s < d.orbit_period_s) {
        let _ = writeln!(
            md,
            "| {:.1} | {:.1} | {:.2} | {:.2} | {:.3} | {:.3} |",
            s.t_s / 60.0,
            s.temp_c,
            s.constant_rms,
            s.constant_max,
            s.varying_rms,
            s.varying_max
        );
    }
    let _ = writeln!(
        md,
        "| all samples (RMS; worst max) | | **{:.2}** | {:.2} | **{:.3}** | {:.3} |\n",
        c.constant_rms, c.constant_worst, c.varying_rms, c.varying_worst
    );
    let _ = writeln!(
        md,
        "Recovered coefficients (seed {}, formal σ of the calibration):\n\n| coefficient | unit | truth | estimate | σ | z |\n|---|---|---:|---:|---:|---:|",
        r.scenario.seed
    );
    for k in &c.recovered {
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:+.2} |",
            k.name, k.unit, k.truth, k.estimate, k.formal_sigma, k.z
        );
    }
    let vf: Vec<String> = c
        .variance_factors
        .iter()
        .map(|(n, v)| format!("{n} {v:.2}"))
        .collect();
    let _ = writeln!(
        md,
        "\nA posteriori variance factor σ0² per stage (the formal σ are scaled by √σ0²): {}.",
        vf.join(", ")
    );
    let m = &r.monte_carlo;
    let _ = writeln!(
        md,
        "\n## Monte Carlo against the Cramér–Rao bound of the augmented model\n\n\
         {} seeds; focal-plane RMS over the grid and the sample times; the bound over the {} \
         parameters the stages freed ({} unseen direction(s) dropped), coefficients included, \
         propagated to the same pixels and times.\n\n\
         | | arcsec |\n|---|---:|\n| Monte Carlo RMS | {:.4} |\n| Cramér–Rao bound | {:.4} |\n| ratio | **{:.3} ± {:.3}** |\n",
        m.runs,
        m.free.len(),
        m.dropped_directions,
        m.mc_rms,
        m.crb_rms,
        m.ratio,
        m.ratio_std_error
    );
    let _ = writeln!(
        md,
        "| coefficient | unit | truth | mean error | MC RMS | CRB σ | formal σ | MC / CRB |\n|---|---|---:|---:|---:|---:|---:|---:|"
    );
    for k in &m.coefficients {
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {:+.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            k.name, k.unit, k.truth, k.mean_error, k.mc_rms, k.crb_sigma, k.formal_sigma, k.ratio
        );
    }
    let t = &r.tracking;
    let _ = writeln!(
        md,
        "\n## Tracking: exponential forgetting\n\n\
         Pitch, roll and yaw tracked ({} image(s) a batch, internal model held at the constant \
         calibration, per-image attitude term), the pitch's once-per-orbit term ({:.0}″) measured \
         after start-up (one orbit or five memories) by a fitted sinusoid: its gain and delay, \
         the RMS about it (noise), beside the exponential filter's theory; σ₁ = {:.2}″ (one \
         batch's pitch σ, from the tracker's steady-state information).\n\n\
         | λ | memory (batches) | gain | theory | delay (min) | theory | λ/(1−λ) (min) | noise ″ | theory ″ | error RMS ″ | formal σ ″ |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        t.batch_images,
        d.mounting_amplitude_arcsec[0],
        t.batch_sigma_arcsec
    );
    for k in &t.rows {
        let _ = writeln!(
            md,
            "| {} | {:.0} | {:.3} | {:.3} | {:.1} | {:.1} | {:.1} | {:.3} | {:.3} | {:.2} | {:.3} |",
            k.lambda,
            k.memory_batches,
            k.gain,
            k.gain_theory,
            k.delay_min,
            k.delay_theory_min,
            k.delay_approx_min,
            k.noise_arcsec,
            k.noise_theory_arcsec,
            k.error_rms_arcsec,
            k.formal_sigma_arcsec
        );
    }
    let s = &r.separation;
    let _ = writeln!(
        md,
        "\n## How many orbits separate an orbit-periodic misalignment from the attitude error\n\n\
         The time-varying calibration on the first N orbits (seed {}). Per Fourier coefficient: \
         the calibration's formal σ, the Cramér–Rao σ with the per-image attitude rotations \
         eliminated and with the attitude known, and ρ = √(1 − σ²_known/σ²), the multiple \
         correlation of the coefficient with the attitude rotations. Detected: the true \
         amplitude over {} formal σ of the amplitude.\n",
        r.scenario.seed, s.detect_sigmas
    );
    let _ = writeln!(
        md,
        "| orbits | images | coefficient | estimate ″ | formal σ ″ | CRB σ ″ | CRB σ, attitude known ″ | ρ |\n|---:|---:|---|---:|---:|---:|---:|---:|"
    );
    for row in &s.rows {
        for k in &row.coefficients {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:+.2} | {:.2} | {:.2} | {:.3} | {:.3} |",
                row.orbits,
                row.images,
                k.name,
                k.estimate_arcsec,
                k.formal_sigma_arcsec,
                k.crb_sigma_arcsec,
                k.crb_sigma_known_attitude_arcsec,
                k.attitude_correlation
            );
        }
    }
    let _ = writeln!(
        md,
        "\nσ of the amplitude, arcsec (true amplitude / σ), formal and Cramér–Rao:\n\n| orbits | pitch formal | pitch CRB | roll formal | roll CRB | yaw formal | yaw CRB |\n|---:|---:|---:|---:|---:|---:|---:|"
    );
    for row in &s.rows {
        let cell = |sd: f64, snr: f64| format!("{sd:.2} ({snr:.1})");
        let cells: Vec<String> = (0..3)
            .flat_map(|a| {
                [
                    cell(row.amplitude_sigma_arcsec[a], row.amplitude_snr[a]),
                    cell(row.amplitude_crb_sigma_arcsec[a], row.amplitude_crb_snr[a]),
                ]
            })
            .collect();
        let _ = writeln!(md, "| {} | {} |", row.orbits, cells.join(" | "));
    }
    let _ = writeln!(md);
    for (a, name) in AXES.iter().enumerate() {
        let _ = writeln!(
            md,
            "- {name} ({:.0}″): over {:.0} formal σ from {} orbits ({:.1} with σ ∝ 1/√N from the longest run); over {:.0} Cramér–Rao σ from {} orbits ({:.1})",
            d.mounting_amplitude_arcsec[a],
            s.detect_sigmas,
            s.detected_at[a].map_or("none of the".to_string(), |n| n.to_string()),
            s.detected_extrapolated[a],
            s.detect_sigmas,
            s.detected_at_crb[a].map_or("none of the".to_string(), |n| n.to_string()),
            s.detected_extrapolated_crb[a]
        );
    }
    md
}

/// Writes `report.md`, `results.json`, the tables as CSV and the figures into `out`;
/// returns the files.
pub fn write_thermal_report(
    r: &ThermalReport,
    out: &Path,
) -> Result<Vec<PathBuf>, ExperimentError> {
    std::fs::create_dir_all(out)
        .map_err(|e| ExperimentError::Evaluation(format!("{}: {e}", out.display())))?;
    let mut files = Vec::new();
    let mut put = |name: &str, text: String| -> Result<(), ExperimentError> {
        let p = out.join(name);
        write(&p, &text)?;
        files.push(p);
        Ok(())
    };
    put(
        "results.json",
        navcal_io::nonfinite::to_string_pretty(r)
            .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}")),
    )?;
    let mut csv = String::from("t_s,temp_c,constant_rms_arcsec,constant_max_arcsec,varying_rms_arcsec,varying_max_arcsec\n");
    for s in &r.comparison.samples {
        let _ = writeln!(
            csv,
            "{},{:.4},{:.6},{:.6},{:.6},{:.6}",
            s.t_s, s.temp_c, s.constant_rms, s.constant_max, s.varying_rms, s.varying_max
        );
    }
    put("error-vs-time.csv", csv)?;
    let mut csv = String::from(
        "coefficient,unit,truth,mean_error,mc_rms,crb_sigma,formal_sigma,mc_over_crb\n",
    );
    for k in &r.monte_carlo.coefficients {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            k.name, k.unit, k.truth, k.mean_error, k.mc_rms, k.crb_sigma, k.formal_sigma, k.ratio
        );
    }
    put("monte-carlo.csv", csv)?;
    let mut csv = String::from("lambda,memory_batches,gain,gain_theory,delay_min,delay_theory_min,delay_approx_min,noise_arcsec,noise_theory_arcsec,error_rms_arcsec,formal_sigma_arcsec\n");
    for k in &r.tracking.rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{}",
            k.lambda,
            k.memory_batches,
            k.gain,
            k.gain_theory,
            k.delay_min,
            k.delay_theory_min,
            k.delay_approx_min,
            k.noise_arcsec,
            k.noise_theory_arcsec,
            k.error_rms_arcsec,
            k.formal_sigma_arcsec
        );
    }
    put("tracking.csv", csv)?;
    let mut csv = String::from("orbits,images,coefficient,estimate_arcsec,formal_sigma_arcsec,crb_sigma_arcsec,crb_sigma_known_attitude_arcsec,attitude_correlation\n");
    for row in &r.separation.rows {
        for k in &row.coefficients {
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{}",
                row.orbits,
                row.images,
                k.name,
                k.estimate_arcsec,
                k.formal_sigma_arcsec,
                k.crb_sigma_arcsec,
                k.crb_sigma_known_attitude_arcsec,
                k.attitude_correlation
            );
        }
    }
    put("orbits.csv", csv)?;

    let mut figure = |name: &str, draw: &dyn Fn(&Path) -> Result<(), PlotError>| {
        let p = out.join(name);
        draw(&p).map_err(plot_err)?;
        files.push(p);
        Ok::<(), ExperimentError>(())
    };
    let minutes = |v: &[(f64, f64)]| v.iter().map(|&(t, y)| (t / 60.0, y)).collect::<Vec<_>>();
    let c = &r.comparison;
    let series = |f: fn(&TimeSample) -> f64| -> Vec<(f64, f64)> {
        c.samples.iter().map(|s| (s.t_s / 60.0, f(s))).collect()
    };
    figure("thermal-error.svg", &|p| {
        plot_lines(
            &[
                Line {
                    name: "constant: RMS".into(),
                    points: series(|s| s.constant_rms),
                    dashed: false,
                    markers: false,
                    colour: 3,
                },
                Line {
                    name: "constant: max".into(),
                    points: series(|s| s.constant_max),
                    dashed: true,
                    markers: false,
                    colour: 3,
                },
                Line {
                    name: "time-varying: RMS".into(),
                    points: series(|s| s.varying_rms),
                    dashed: false,
                    markers: false,
                    colour: 0,
                },
                Line {
                    name: "time-varying: max".into(),
                    points: series(|s| s.varying_max),
                    dashed: true,
                    markers: false,
                    colour: 0,
                },
            ],
            ("t (min)", false),
            ("focal-plane error (arcsec)", true),
            SeriesLabelPosition::MiddleRight,
            "Constant against time-varying calibration of a drifting camera",
            p,
        )
    })?;
    let m = &r.monte_carlo;
    figure("thermal-mc.svg", &|p| {
        plot_bars(
            &m.coefficients
                .iter()
                .map(|k| k.name.clone())
                .chain(std::iter::once("focal plane".to_string()))
                .collect::<Vec<_>>(),
            &m.coefficients
                .iter()
                .map(|k| k.ratio)
                .chain(std::iter::once(m.ratio))
                .collect::<Vec<_>>(),
            false,
            "Monte Carlo RMS / Cramér–Rao σ",
            &format!(
                "Time-varying calibration, {} seeds, against the augmented bound",
                m.runs
            ),
            p,
        )
    })?;
    let t = &r.tracking;
    figure("thermal-track.svg", &|p| {
        let mut lines = vec![Line {
            name: "truth".into(),
            points: minutes(&t.truth),
            dashed: true,
            markers: false,
            colour: 7,
        }];
        for (k, (lambda, s)) in t.series.iter().enumerate() {
            lines.push(Line {
                name: format!("tracked, λ = {lambda}"),
                points: minutes(s),
                dashed: false,
                markers: false,
                colour: k,
            });
        }
        plot_lines(
            &lines,
            ("t (min)", false),
            ("pitch − reference (arcsec)", false),
            SeriesLabelPosition::UpperRight,
            "Tracked pitch against its truth (exponential forgetting)",
            p,
        )
    })?;
    let s = &r.separation;
    figure("thermal-orbits.svg", &|p| {
        let mut lines = Vec::new();
        for (a, name) in AXES.iter().enumerate() {
            let pts: Vec<(f64, f64)> = s
                .rows
                .iter()
                .map(|row| (row.orbits as f64, row.amplitude_sigma_arcsec[a]))
                .collect();
            let amp = r
                .scenario
                .drift
                .unwrap_or_default()
                .mounting_amplitude_arcsec[a];
            lines.push(Line {
                name: format!("{name}: formal σ of the amplitude"),
                points: pts.clone(),
                dashed: false,
                markers: true,
                colour: a,
            });
            lines.push(Line {
                name: format!("{name}: Cramér–Rao σ"),
                points: s
                    .rows
                    .iter()
                    .map(|row| (row.orbits as f64, row.amplitude_crb_sigma_arcsec[a]))
                    .collect(),
                dashed: true,
                markers: true,
                colour: a,
            });
            lines.push(Line {
                name: format!("{name}: {amp:.0}″ / {:.0}", s.detect_sigmas),
                points: pts.iter().map(|q| (q.0, amp / s.detect_sigmas)).collect(),
                dashed: true,
                markers: false,
                colour: a,
            });
        }
        plot_lines(
            &lines,
            ("orbits", true),
            ("σ of the once-per-orbit amplitude (arcsec)", true),
            SeriesLabelPosition::LowerLeft,
            "Orbit-periodic mounting against the per-image attitude error",
            p,
        )
    })?;
    let mut md = format!(
        "# A drifting camera (`navcal experiment thermal`{})\n\n\
         The scenario: the paper's camera and sky, {} images ({} rows) one every {:.0} s \
         ({:.1} orbits of {:.0} min), the optics' temperature {:.0} ± {:.0} °C once per orbit, the \
         focal length {:.0} µm/K, the mounting {:?}″ once per orbit (phases {:?}°); centroid σ \
         {} px, attitude σ {}″ per image. {:.0} s.\n\n",
        if r.quick { " --quick" } else { "" },
        r.images,
        r.rows,
        r.scenario.drift.unwrap_or_default().image_interval_s,
        r.orbits,
        r.scenario.drift.unwrap_or_default().orbit_period_s / 60.0,
        r.scenario.drift.unwrap_or_default().temp_mean_c,
        r.scenario.drift.unwrap_or_default().temp_amplitude_k,
        r.scenario.drift.unwrap_or_default().focal_um_per_k,
        r.scenario
            .drift
            .unwrap_or_default()
            .mounting_amplitude_arcsec,
        r.scenario.drift.unwrap_or_default().mounting_phase_deg,
        r.scenario.noise.centroid_sigma_px,
        r.scenario.noise.attitude_sigma_arcsec,
        r.seconds
    );
    md.push_str(&thermal_markdown(r));
    md.push_str("\n![error against time](thermal-error.svg)\n\n![Monte Carlo / bound](thermal-mc.svg)\n\n![tracker](thermal-track.svg)\n\n![orbits](thermal-orbits.svg)\n");
    let p = out.join("report.md");
    write(&p, &md)?;
    files.push(p);
    Ok(files)
}
