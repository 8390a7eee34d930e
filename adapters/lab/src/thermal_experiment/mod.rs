//! `navcal experiment thermal` (docs/time-varying.md, docs/spec.md §15):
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
//! It writes `report.md`, `results.json`, one CSV per table and the SVG figures. This module
//! holds the configuration, the report's types, the calibration and focal-plane helpers the
//! parts share, and part 1; parts 2–4 and the report are its submodules.

mod monte_carlo;
mod report;
mod separation;
mod tracking;

use monte_carlo::monte_carlo;
pub use report::{thermal_markdown, write_thermal_report};
use separation::separation;
use tracking::tracking;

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
    pub const DEFAULT_TOML: &'static str = include_str!("../../configs/thermal.toml");

    pub fn parse(text: &str, origin: &str) -> Result<Self, ExperimentError> {
        let bad = |message: String| ExperimentError::Config {
            path: origin.into(),
            message,
        };
        let cfg: Self =
            toml::from_str(text).map_err(|e| bad(navcal_io::toml_error::one_line(&e, text)))?;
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
