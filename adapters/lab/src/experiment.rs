//! Config-driven pipelines: `navcal run EXPERIMENT.toml` (simulate → calibrate → evaluate)
//! and `navcal experiment paper` (the paper's experiments E1, E2, E3 of docs/spec.md §7, plus
//! navcal's attitude-aware variant), with the accuracy-versus-images curves of docs/spec.md §6.
//!
//! Everything random comes from the scenario's seeds; the same config gives the same
//! numbers on every machine.

use std::time::Instant;

use navcal_estimator::{GaussNewton, RobustLoss, Scheme, SliceSource, Solver};
use navcal_models::camera::CameraModel;
use navcal_models::dependence::Dependence;
use navcal_models::frames::Mounting;
use navcal_models::Observation;
use serde::{Deserialize, Serialize};

pub use crate::error::ExperimentError;
use crate::judge::{first_images, Judge};
use crate::prediction::PredictionPoint;
use navcal_catalogs::Catalog;
use navcal_pipeline::{calibrate, starting_camera, CalibrateConfig, CalibrationRun, ModelChoice};
use navcal_sim::crb::{NoiseModel, DEFAULT_DRAWS};
use navcal_sim::evaluate::{
    accuracy_image_counts, AccuracyPoint, CheckStats, FocalPlaneMap, MapStats,
};
use navcal_sim::scenario::{MountingDeg, Scenario};
use navcal_sim::simulate::{simulate, Simulation};

/// Where a calibration starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// Ground (table 2 "initial") mounting and internal model.
    Ground,
    /// True mounting, ground internal model (E1: external known).
    TrueExternal,
}

/// Calibration settings of a config file: scheme and solver are serde/typetag values.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSpec {
    #[serde(default = "default_scheme")]
    pub scheme: Scheme,
    #[serde(default = "default_model")]
    pub model: ModelChoice,
    #[serde(default = "default_solver")]
    pub solver: Box<dyn Solver>,
    #[serde(default)]
    pub centroid_sigma_px: Option<f64>,
    /// Weight each row by its own centroid σ (`--centroid-sigma-from-file`; rows without one
    /// by `centroid_sigma_px`).
    #[serde(default)]
    pub centroid_sigma_from_file: bool,
    #[serde(default)]
    pub attitude_sigma_arcsec: Option<f64>,
    #[serde(default)]
    pub robust: RobustLoss,
    #[serde(default = "default_start")]
    pub start: Start,
    /// Parameters that depend on temperature and time (docs/spec.md §15), in the camera
    /// file's `[dependence]` form (`[calibration.dependence]`). Absent: the dependence that
    /// describes the scenario's `[drift]` when it has one (what `simulate` writes into
    /// `camera.toml`), else constants; `dependence = {}` calibrates constants on a drift.
    #[serde(default)]
    pub dependence: Option<Dependence>,
}

fn default_scheme() -> Scheme {
    navcal_models::schemes::stepwise(1)
}
fn default_model() -> ModelChoice {
    ModelChoice::polynomial(3)
}
fn default_solver() -> Box<dyn Solver> {
    Box::new(GaussNewton::default())
}
fn default_start() -> Start {
    Start::Ground
}

impl CalibrationSpec {
    /// The pipeline config (solver and scheme cloned through serde, as typetag allows).
    pub fn config(&self) -> CalibrateConfig {
        CalibrateConfig {
            scheme: clone_serde(&self.scheme),
            model: self.model,
            solver: clone_serde(&self.solver),
            centroid_sigma_px: self.centroid_sigma_px,
            centroid_sigma_from_file: self.centroid_sigma_from_file,
            attitude_sigma_arcsec: self.attitude_sigma_arcsec,
            robust: self.robust,
            screen: false,
            dependence: self.dependence.clone().unwrap_or_default(),
        }
    }
}

/// Deep copy of a serde value (typetag boxes are not `Clone`).
pub fn clone_serde<T: Serialize + for<'de> Deserialize<'de>>(v: &T) -> T {
    let j = serde_json::to_value(v).expect("config values serialise");
    serde_json::from_value(j).expect("config values deserialise")
}

/// The `run EXPERIMENT.toml` file.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub scenario: Scenario,
    pub calibration: CalibrationSpec,
    /// Compute the accuracy-versus-images curve.
    #[serde(default = "yes")]
    pub curve: bool,
    /// `[images]`: calibrate from star images instead of the simulation's star list
    /// (docs/spec.md §14.6): images → extract → identify → calibrate → evaluate.
    #[serde(default)]
    pub images: Option<crate::images::ImagesSection>,
}

fn yes() -> bool {
    true
}

impl RunConfig {
    pub fn parse(text: &str, origin: &str) -> Result<Self, ExperimentError> {
        toml::from_str(text).map_err(|e| ExperimentError::Config {
            path: origin.into(),
            message: navcal_io::toml_error::one_line(&e, text),
        })
    }
}

/// Result of one calibration + evaluation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Evaluated {
    pub id: String,
    pub title: String,
    pub mounting_deg: [f64; 3],
    pub true_mounting_deg: [f64; 3],
    pub model: String,
    /// Internal parameters (raw, paper convention for the polynomial).
    pub internal_raw: Vec<(String, f64)>,
    pub map: MapStats,
    pub check: CheckStats,
    pub curve: Vec<AccuracyPoint>,
    /// Points of the curve that could not be computed, and why (too few stars...).
    pub curve_skipped: Vec<(usize, String)>,
    pub iterations: Vec<(String, usize)>,
    pub scaled_condition: Vec<(String, f64)>,
    pub seconds: f64,
    /// The dependence coefficients (docs/spec.md §15) against the scenario's drift; empty
    /// for constants.
    #[serde(default)]
    pub coefficients: Vec<CoefficientEstimate>,
    #[serde(skip)]
    pub focal_plane: Option<FocalPlaneMap>,
}

/// One estimated dependence coefficient against its truth, in `unit` (the parameter file
/// field's unit per basis unit; arcsec for the mounting's).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CoefficientEstimate {
    pub name: String,
    pub unit: String,
    pub value: f64,
    /// Formal 1-σ, when the stage that estimated it reported one.
    pub sigma: Option<f64>,
    /// The scenario's true value, when its drift has this coefficient.
    pub truth: Option<f64>,
}

impl CoefficientEstimate {
    /// `(value − truth)/σ`, when both are known.
    pub fn z(&self) -> Option<f64> {
        Some((self.value - self.truth?) / self.sigma?)
    }
}

/// The run's dependence coefficients with their σ and the true ones of `truth`.
pub fn coefficient_estimates(
    run: &CalibrationRun,
    truth: Option<&navcal_sim::drift::DriftTruth>,
) -> Vec<CoefficientEstimate> {
    let problem = run.problem();
    let params = problem.parameters_owned();
    let units = problem.display_units();
    let sigma = navcal_pipeline::formal_std_devs(run);
    let x = run.x();
    (problem.n_base()..params.len())
        .map(|i| {
            let u = &units[i];
            // Angles' coefficients in arcsec: a mounting term is a few of them.
            let (unit, per) = match u.unit.strip_prefix("deg") {
                Some(rest) => (format!("arcsec{rest}"), u.per_internal * 3600.0),
                None => (u.unit.clone(), u.per_internal),
            };
            let name = &params[i].name;
            CoefficientEstimate {
                name: name.clone(),
                unit,
                value: x[i] * per,
                sigma: sigma[i].map(|s| s * per),
                truth: truth
                    .and_then(|t| t.coefficients.iter().find(|(n, _)| n == name))
                    .map(|(_, v)| v * per),
            }
        })
        .collect()
}

/// Calibrate on all images and on the first 1, 2, 5, ... (the accuracy curve), evaluate
/// each against `judge`.
#[allow(clippy::too_many_arguments)]
pub fn calibrate_and_evaluate(
    id: &str,
    title: &str,
    obs: &[Observation],
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    cfg: &CalibrateConfig,
    judge: &Judge,
    curve: bool,
) -> Result<(Evaluated, CalibrationRun), ExperimentError> {
    let t0 = Instant::now();
    let run = calibrate(mounting0, camera0, SliceSource::new(obs), cfg).map_err(|source| {
        ExperimentError::Calibration {
            id: id.into(),
            source,
        }
    })?;
    let (map, check) = judge.evaluate(&run)?;
    let images = obs.last().map(|o| o.image as usize + 1).unwrap_or(0);
    let mut points = Vec::new();
    let mut skipped = Vec::new();
    if curve {
        for n in accuracy_image_counts(images) {
            let part = first_images(obs, n);
            match calibrate(mounting0, camera0, SliceSource::new(part), cfg) {
                Ok(r) => {
                    let (m, c) = judge.evaluate(&r)?;
                    points.push(AccuracyPoint::new(n, &m.stats, &c));
                }
                Err(e) => skipped.push((n, format!("{e}"))),
            }
        }
    }
    let internal_raw = raw_parameters(run.internal.as_ref());
    let [p, r, y] = judge.mounting.degrees();
    let ev = Evaluated {
        id: id.into(),
        title: title.into(),
        mounting_deg: run.mounting.degrees(),
        true_mounting_deg: [p, r, y],
        model: run.internal.kind().into(),
        internal_raw,
        map: map.stats,
        check,
        curve: points,
        curve_skipped: skipped,
        iterations: run
            .summary
            .stages
            .iter()
            .map(|(n, s)| (n.clone(), s.iterations))
            .collect(),
        scaled_condition: run
            .summary
            .stages
            .iter()
            .map(|(n, s)| {
                (
                    n.clone(),
                    s.diagnostics
                        .as_ref()
                        .map(|d| d.scaled_condition_number)
                        .unwrap_or(f64::NAN),
                )
            })
            .collect(),
        seconds: t0.elapsed().as_secs_f64(),
        coefficients: Vec::new(),
        focal_plane: Some(map),
    };
    Ok((ev, run))
}

/// Internal parameters in report units: the polynomial's raw (paper, table 3) coefficients
/// `a0..`, `b0..`; other models their parameter vector.
pub fn raw_parameters(model: &dyn CameraModel) -> Vec<(String, f64)> {
    if let Some(p) = model
        .as_any()
        .downcast_ref::<navcal_models::camera::PointingPolynomial>()
    {
        let (ax, ay) = p.raw_coefficients();
        let mut out: Vec<(String, f64)> = ax
            .iter()
            .enumerate()
            .map(|(i, v)| (format!("a{i}"), *v))
            .collect();
        out.extend(ay.iter().enumerate().map(|(i, v)| (format!("b{i}"), *v)));
        return out;
    }
    model
        .parameters()
        .iter()
        .zip(model.values())
        .map(|(p, v)| (p.name.clone(), v))
        .collect()
}

/// Outcome of `run`.
#[derive(Debug)]
pub struct RunOutcome {
    pub simulation: Simulation,
    pub result: Evaluated,
    pub run: CalibrationRun,
}

/// `navcal run`: simulate the scenario, calibrate as configured, evaluate.
pub fn run_config(cfg: &RunConfig, catalog: &dyn Catalog) -> Result<RunOutcome, ExperimentError> {
    let sim = simulate(&cfg.scenario, catalog)?;
    let obs = sim.calibration_observations();
    let (result, run) = calibrate_scenario(cfg, &sim, &obs)?;
    Ok(RunOutcome {
        simulation: sim,
        result,
        run,
    })
}

/// Outcome of `run` with an `[images]` section.
#[derive(Debug)]
pub struct ImagesRunOutcome {
    pub front_half: crate::images::FrontHalf,
    pub result: Evaluated,
    pub run: CalibrationRun,
}

/// `navcal run` with `[images]`: the front half into `out` (images, `stars.csv`, `obs.csv`,
/// `identify.csv`), then calibrate from the identified observations as configured and
/// evaluate against the scenario's truth (the images are the scenario's, rendered here or
/// earlier by `navcal render` of the same scenario).
pub fn run_images(
    cfg: &RunConfig,
    catalog: &dyn Catalog,
    out: &std::path::Path,
    progress: crate::images::StepProgress<'_>,
) -> Result<ImagesRunOutcome, ExperimentError> {
    let section = cfg.images.as_ref().ok_or_else(|| ExperimentError::Config {
        path: cfg.name.clone(),
        message: "no [images] section".into(),
    })?;
    let front = crate::images::run_front_half(section, &cfg.scenario, catalog, out, progress)?;
    progress("calibrating", 0, 1);
    let sim = simulate(&cfg.scenario, catalog)?;
    let (result, run) = calibrate_scenario(cfg, &sim, &front.observations)?;
    progress("calibrating", 1, 1);
    Ok(ImagesRunOutcome {
        front_half: front,
        result,
        run,
    })
}

/// Calibrates `obs` as `cfg` says, from the scenario's ground camera (or the true mounting),
/// and evaluates against the simulation's truth and check stars: the part `run` shares with
/// and without images.
fn calibrate_scenario(
    cfg: &RunConfig,
    sim: &Simulation,
    obs: &[Observation],
) -> Result<(Evaluated, CalibrationRun), ExperimentError> {
    let check = sim.check_observations();
    let ground = &sim.truth.ground;
    let true_m = sim.truth.true_mounting();
    let mounting0 = match cfg.calibration.start {
        Start::Ground => ground.mounting(),
        Start::TrueExternal => true_m,
    };
    let mut cal = cfg.calibration.config();
    if cfg.calibration.dependence.is_none() {
        if let Some(d) = &sim.truth.drift {
            cal.dependence = d.terms.clone();
        }
    }
    let camera0 = starting_camera(ground.model().as_ref(), cal.model).map_err(|source| {
        ExperimentError::Calibration {
            id: cfg.name.clone(),
            source,
        }
    })?;
    let judge = Judge {
        camera: &sim.truth.true_camera,
        mounting: true_m,
        check: &check,
        ifov_rad: ground.ifov_rad(),
    };
    let (mut result, run) = calibrate_and_evaluate(
        &cfg.name,
        &cfg.name,
        obs,
        &mounting0,
        camera0.as_ref(),
        &cal,
        &judge,
        cfg.curve,
    )?;
    result.coefficients = coefficient_estimates(&run, sim.truth.drift.as_ref());
    Ok((result, run))
}

/// The `experiment paper` config (docs/experiments/paper.toml).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperConfig {
    #[serde(default)]
    pub scenario: Scenario,
    /// E3: the new true mounting and the start (the paper's table 4).
    pub e3_true_mounting: MountingDeg,
    pub e3_start_mounting: MountingDeg,
    /// E3 simulates new images with this seed.
    pub e3_seed: u64,
    /// Polynomial degree (the paper: 3).
    #[serde(default = "three")]
    pub degree: u32,
    #[serde(default = "default_solver")]
    pub solver: Box<dyn Solver>,
    /// navcal's attitude-aware weighting, run beside the paper's unit weights.
    pub navcal_centroid_sigma_px: f64,
    pub navcal_attitude_sigma_arcsec: f64,
}

fn three() -> u32 {
    3
}

impl PaperConfig {
    /// The shipped config.
    pub const DEFAULT_TOML: &'static str = include_str!("../configs/paper.toml");

    pub fn parse(text: &str, origin: &str) -> Result<Self, ExperimentError> {
        toml::from_str(text).map_err(|e| ExperimentError::Config {
            path: origin.into(),
            message: navcal_io::toml_error::one_line(&e, text),
        })
    }
}

/// What the paper reports, for the side-by-side table.
pub mod paper_claims {
    /// E1 max per-pixel error, arcsec.
    pub const E1_MAX_ARCSEC: f64 = 0.2;
    /// E2 max per-pixel error, arcsec.
    pub const E2_MAX_ARCSEC: f64 = 0.3;
    /// E2 external result (table 3), degrees.
    pub const E2_EXTERNAL_DEG: [f64; 3] = [30.028841, 19.997071, 14.987725];
    /// E3 result (table 4), degrees.
    pub const E3_EXTERNAL_DEG: [f64; 3] = [30.030837, 19.995062, 14.988801];
    /// Table 3 coefficients a0..a9, b0..b9 as printed (a6/a7 and b6/b7 swapped relative to
    /// eq. 11, docs/spec.md §7).
    pub const TABLE3_A: [f64; 10] = [
        2.4480767e-6,
        1.0019344e-5,
        -2.8177559e-10,
        -7.6677322e-11,
        1.8303567e-11,
        -3.0324824e-11,
        -5.9807857e-13,
        -2.9989689e-15,
        -5.7881757e-13,
        2.1377457e-14,
    ];
    pub const TABLE3_B: [f64; 10] = [
        -9.0377395e-7,
        -1.2058016e-10,
        1.0023755e-5,
        9.8131873e-12,
        -4.7674132e-11,
        2.9503587e-11,
        3.3012964e-14,
        -6.2350349e-13,
        1.1342395e-14,
        -5.7303517e-13,
    ];
}

/// Everything `experiment paper` computed.
#[derive(Debug, Serialize, Deserialize)]
pub struct PaperReport {
    pub scenario: Scenario,
    pub calibration_rows: usize,
    pub calibration_images: usize,
    pub stars_per_image: f64,
    pub check_stars: usize,
    pub experiments: Vec<Evaluated>,
    /// The Cramér-Rao bound of E1/E2's data and the unit-weight (paper) estimator's
    /// predicted accuracy, per number of images (`crb`).
    #[serde(default)]
    pub bound_curve: Vec<PredictionPoint>,
    pub seconds: f64,
}

/// Run E1, E2, E3 of docs/spec.md §7 and navcal's attitude-aware E1/E2.
pub fn run_paper(
    cfg: &PaperConfig,
    catalog: &dyn Catalog,
    progress: &dyn Fn(&str),
) -> Result<PaperReport, ExperimentError> {
    let t0 = Instant::now();
    progress("simulating calibration and check images");
    let sim = simulate(&cfg.scenario, catalog)?;
    let obs = sim.calibration_observations();
    let check = sim.check_observations();
    let ground = sim.truth.ground;
    let truth_cam = sim.truth.true_camera.clone();
    let true_m = sim.truth.true_mounting();
    let model = ModelChoice::polynomial(cfg.degree);
    let camera0 = starting_camera(ground.model().as_ref(), model).map_err(|source| {
        ExperimentError::Calibration {
            id: "start".into(),
            source,
        }
    })?;
    let judge = Judge {
        camera: &truth_cam,
        mounting: true_m,
        check: &check,
        ifov_rad: ground.ifov_rad(),
    };
    let paper = PaperCalibrations {
        cfg,
        model,
        obs: &obs,
        camera0: camera0.as_ref(),
        judge: &judge,
    };
    let (mut experiments, e2_run) = paper.e1_e2(&ground.mounting(), progress)?;

    progress("E3: external recalibration with E2's internal model");
    experiments.push(paper.e3(catalog, e2_run.internal.as_ref())?);

    progress("Cramér-Rao bound and unit-weight prediction per number of images");
    let bound_curve = paper_bound_curve(cfg, &obs, &truth_cam, &true_m);

    let images = obs.last().map(|o| o.image as usize + 1).unwrap_or(0);
    Ok(PaperReport {
        scenario: cfg.scenario,
        calibration_rows: obs.len(),
        calibration_images: images,
        stars_per_image: obs.len() as f64 / images.max(1) as f64,
        check_stars: check.len(),
        experiments,
        bound_curve,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The weighting of a paper experiment.
#[derive(Clone, Copy)]
enum Weights {
    /// The paper's estimator: unit weights.
    Unit,
    /// navcal's: the configured centroid σ and the per-image attitude error eliminated.
    AttitudeAware,
}

/// What the paper's experiments share: the config, the model fitted, E1/E2's images, the
/// starting camera and the judge of E1/E2.
struct PaperCalibrations<'a> {
    cfg: &'a PaperConfig,
    model: ModelChoice,
    obs: &'a [Observation],
    camera0: &'a dyn CameraModel,
    judge: &'a Judge<'a>,
}

impl PaperCalibrations<'_> {
    fn config(&self, scheme: Scheme, weights: Weights) -> CalibrateConfig {
        let (centroid, attitude) = match weights {
            Weights::Unit => (None, None),
            Weights::AttitudeAware => (
                Some(self.cfg.navcal_centroid_sigma_px),
                Some(self.cfg.navcal_attitude_sigma_arcsec),
            ),
        };
        CalibrateConfig {
            scheme,
            model: self.model,
            solver: clone_serde(&self.cfg.solver),
            centroid_sigma_px: centroid,
            centroid_sigma_from_file: false,
            attitude_sigma_arcsec: attitude,
            robust: RobustLoss::None,
            screen: false,
            dependence: Default::default(),
        }
    }

    /// One of E1/E2 (and navcal's), from `mounting0` and the starting camera.
    fn calibrate(
        &self,
        id: &str,
        title: &str,
        mounting0: &Mounting,
        scheme: Scheme,
        weights: Weights,
    ) -> Result<(Evaluated, CalibrationRun), ExperimentError> {
        calibrate_and_evaluate(
            id,
            title,
            self.obs,
            mounting0,
            self.camera0,
            &self.config(scheme, weights),
            self.judge,
            true,
        )
    }

    /// E1 and E2 with the paper's unit weights, then with navcal's weighting; returns them
    /// and E2's run (E3 holds its internal model).
    fn e1_e2(
        &self,
        ground_mounting: &Mounting,
        progress: &dyn Fn(&str),
    ) -> Result<(Vec<Evaluated>, CalibrationRun), ExperimentError> {
        let true_m = self.judge.mounting;
        let mut experiments = Vec::new();

        progress("E1: internal only (external angles known)");
        let (e1, _) = self.calibrate(
            "E1",
            "internal only, unit weights (the paper's method)",
            &true_m,
            navcal_models::schemes::internal_only(),
            Weights::Unit,
        )?;
        experiments.push(e1);

        progress("E2: stepwise from the initial values");
        let (e2, e2_run) = self.calibrate(
            "E2",
            "stepwise external then internal, unit weights (the paper's method)",
            ground_mounting,
            navcal_models::schemes::stepwise(1),
            Weights::Unit,
        )?;
        experiments.push(e2);

        progress("E1/E2 with navcal's attitude-aware weighting");
        let (e1n, _) = self.calibrate(
            "E1-navcal",
            "internal only, per-image attitude error eliminated (navcal)",
            &true_m,
            navcal_models::schemes::internal_only(),
            Weights::AttitudeAware,
        )?;
        experiments.push(e1n);
        let (e2n, _) = self.calibrate(
            "E2-navcal",
            "stepwise, per-image attitude error eliminated (navcal)",
            ground_mounting,
            navcal_models::schemes::stepwise(1),
            Weights::AttitudeAware,
        )?;
        experiments.push(e2n);
        Ok((experiments, e2_run))
    }

    /// E3: new images of the new true mounting, the external angles recalibrated from
    /// table 4's start with the internal model held at E2's result.
    fn e3(
        &self,
        catalog: &dyn Catalog,
        internal: &dyn CameraModel,
    ) -> Result<Evaluated, ExperimentError> {
        let cfg = self.cfg;
        let mut s3 = cfg.scenario;
        s3.seed = cfg.e3_seed;
        s3.camera.mounting = cfg.e3_true_mounting;
        let sim3 = simulate(&s3, catalog)?;
        let obs3 = sim3.calibration_observations();
        let check3 = sim3.check_observations();
        let judge3 = Judge {
            camera: self.judge.camera,
            mounting: sim3.truth.true_mounting(),
            check: &check3,
            ifov_rad: self.judge.ifov_rad,
        };
        let (e3, _) = calibrate_and_evaluate(
            "E3",
            "external only, internal fixed at E2's result (the paper's experiment 2)",
            &obs3,
            &cfg.e3_start_mounting.mounting(),
            internal,
            &self.config(navcal_models::schemes::external_only(), Weights::Unit),
            &judge3,
            true,
        )?;
        Ok(e3)
    }
}

/// The Cramér-Rao bound and the unit-weight prediction per number of images.
fn paper_bound_curve(
    cfg: &PaperConfig,
    obs: &[Observation],
    truth_cam: &dyn CameraModel,
    true_m: &Mounting,
) -> Vec<PredictionPoint> {
    let noise = NoiseModel::from_scenario(&cfg.scenario);
    let counts = accuracy_image_counts(cfg.scenario.images);
    // Linearised at the truth with the simulated star positions; E1 and E2 share it (the
    // stepwise estimator's bound is the internal one: see docs/accuracy.md §1).
    crate::prediction::prediction_curve(
        obs,
        truth_cam,
        true_m,
        &noise,
        cfg.degree,
        &counts,
        DEFAULT_DRAWS,
        None,
    )
}
