//! The calibration pipeline behind `navcal calibrate`, `run`, `experiment` and `compare`:
//! choose the internal model to estimate, set the weights (docs/spec.md §4 "Weights", §9), build
//! the problem and its linearization, run the scheme, and turn the outcome into a
//! [`Calibration`] (docs/spec.md §8). One function, so every command calibrates the same way.
//!
//! navcal-pipeline may depend on `navcal-estimator`, `navcal-models` and `navcal-io` (the
//! calibration JSON it produces); never on the simulation or the lab, so a flight ground
//! segment can link the service without them.

pub mod determination;
pub mod error;
pub mod job;
pub mod request;
pub mod residuals;
pub mod track;

pub use error::PipelineError;
/// The internal model to estimate (`--model`, `--degree`): data over the models' registry.
pub use navcal_models::camera::ModelChoice;

use navcal_estimator::thread_pool;
use navcal_estimator::{
    EstimationError, GaussNewton, Linearization, ObservationSource, RobustLoss, Scheme,
    SchemeState, SchemeSummary, Screening, SolveSummary, Solver, Termination, FAR_Z,
};
use navcal_models::camera::CameraModel;
use navcal_models::dependence::Dependence;
use navcal_models::frames::Mounting;
use navcal_models::problems::{
    AttitudeCorrection, AttitudeNuisance, CalibrationLinearization, CalibrationProblem, Whitening,
};
use navcal_models::Observation;

use navcal_io::calib_file::{
    Calibration, CalibrationOptions, CoefficientValue, DependenceResult, ExternalAngles,
    FlaggedRow, FormalEntry, FormalUncertainty, InputInfo, ResidualScreen, StageReport, Verdict,
    CALIBRATION_FORMAT, CALIBRATION_VERSION,
};

/// Rows beyond this many robust σ count as outliers in the screening after a solve.
pub const SCREEN_K: f64 = 5.0;
/// A plain least-squares solve warns when more than this fraction of rows is beyond
/// [`SCREEN_K`] (a Gaussian sample has ~1e-5 there; 0.5 % is many).
pub const SCREEN_WARN_FRACTION: f64 = 0.005;
/// How many of the worst rows a screening names.
pub const SCREEN_WORST: usize = 5;

/// Options of one calibration (docs/spec.md §9 flags).
#[derive(Debug)]
pub struct CalibrateConfig {
    pub scheme: Scheme,
    pub model: ModelChoice,
    pub solver: Box<dyn Solver>,
    pub centroid_sigma_px: Option<f64>,
    /// Weight each row by its own `sigma_s, sigma_l` (`--centroid-sigma-from-file`), rows
    /// without them by [`CalibrateConfig::centroid_sigma_px`] (docs/spec.md §4 "Weights").
    pub centroid_sigma_from_file: bool,
    pub attitude_sigma_arcsec: Option<f64>,
    pub robust: RobustLoss,
    /// Screen the residuals at the solution ([`navcal_estimator::screen`], two extra passes).
    pub screen: bool,
    /// Parameters that depend on temperature and time (the camera file's `[dependence]`,
    /// docs/spec.md §15), their coefficients estimated with their base; empty: constants.
    pub dependence: Dependence,
}

impl CalibrateConfig {
    /// The paper's method: stepwise, cubic polynomial, Gauss-Newton, unit weights.
    pub fn paper() -> Self {
        Self {
            scheme: navcal_models::schemes::stepwise(1),
            model: ModelChoice::polynomial(3),
            solver: Box::new(GaussNewton::default()),
            centroid_sigma_px: None,
            centroid_sigma_from_file: false,
            attitude_sigma_arcsec: None,
            robust: RobustLoss::None,
            screen: false,
            dependence: Dependence::default(),
        }
    }

    pub fn robust_name(&self) -> (&'static str, f64) {
        let k = match self.robust {
            RobustLoss::None => 0.0,
            other => other.k(),
        };
        (self.robust.name(), k)
    }
}

/// A solver by the names of `--solver` (the estimator's [`navcal_estimator::SOLVERS`]).
pub fn solver_by_name(name: &str) -> Result<Box<dyn Solver>, PipelineError> {
    navcal_estimator::solver_by_name(name).map_err(|e| PipelineError::Config(e.to_string()))
}

/// The robust loss of `--robust`/`--robust-k`.
pub fn robust_by_name(name: &str, k: f64) -> Result<RobustLoss, PipelineError> {
    if !(k.is_finite() && k > 0.0) {
        return Err(PipelineError::Config(format!(
            "--robust-k must be > 0, got {k}"
        )));
    }
    RobustLoss::by_name(name, k).map_err(|e| PipelineError::Config(e.to_string()))
}

/// The starting internal model of the kind asked for, from whatever model the camera file
/// or an earlier calibration gives, by the kind's own rule ([`navcal_models::ModelKind::start`]).
pub fn starting_camera(
    start: &dyn CameraModel,
    choice: ModelChoice,
) -> Result<Box<dyn CameraModel>, PipelineError> {
    Ok(choice.start(start)?)
}

/// The outcome of a calibration run.
#[derive(Debug, Clone)]
pub struct CalibrationRun {
    pub mounting: Mounting,
    pub internal: Box<dyn CameraModel>,
    pub summary: SchemeSummary,
    /// Residual screening at the solution, when [`CalibrateConfig::screen`] asked for it.
    pub screening: Option<Screening>,
    /// The dependence the run estimated and its coefficients (internal units, in the order
    /// of the problem's vector; empty without one). `mounting` and `internal` are the
    /// values at the reference conditions.
    pub dependence: Dependence,
    pub coefficients: Vec<f64>,
}

impl CalibrationRun {
    /// The problem (unit weights) whose vector the run's summary is over: mounting,
    /// camera, coefficients.
    pub fn problem(&self) -> CalibrationProblem {
        CalibrationProblem::new(self.internal.as_ref(), 1.0)
            .with_dependence(&self.dependence)
            .expect("the run was solved with this dependence")
    }

    /// The run's parameter vector: `[mounting | camera | coefficients]`.
    pub fn x(&self) -> Vec<f64> {
        let mut x = CalibrationProblem::start(&self.mounting, self.internal.as_ref());
        x.extend_from_slice(&self.coefficients);
        x
    }

    /// The mounting and camera at the conditions `at` (docs/spec.md §15): `mounting` and
    /// `internal` moved by the estimated dependences (unchanged without one).
    pub fn at(
        &self,
        at: navcal_models::dependence::Conditions,
    ) -> Result<(Mounting, Box<dyn CameraModel>), String> {
        self.problem().model_at(&self.x(), at)
    }
}

/// Run a calibration from `mounting0` and `camera0` (already of the kind to estimate) over a
/// re-readable source of observations. A failed stage is an error carrying its diagnostics.
pub fn calibrate<S: ObservationSource<Observation>>(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    source: S,
    cfg: &CalibrateConfig,
) -> Result<CalibrationRun, PipelineError> {
    calibrate_resumable(mounting0, camera0, source, cfg, None, &mut |_| Ok(()))
}

/// [`calibrate`], resuming from a checkpointed scheme state and saving it as it goes.
pub fn calibrate_resumable<S: ObservationSource<Observation>>(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    source: S,
    cfg: &CalibrateConfig,
    resume: Option<SchemeState>,
    save: &mut dyn FnMut(&SchemeState) -> Result<(), EstimationError>,
) -> Result<CalibrationRun, PipelineError> {
    calibrate_resumable_threads(mounting0, camera0, source, cfg, 1, resume, save, None)
}

/// [`calibrate`] with each pass's fold spread over `threads` threads (0: one per core).
/// One thread is exactly [`calibrate`]; more give the same answer up to the rounding of
/// the merged per-thread sums (a given thread count is bitwise reproducible).
pub fn calibrate_threads<S: ObservationSource<Observation>>(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    source: S,
    cfg: &CalibrateConfig,
    threads: usize,
) -> Result<CalibrationRun, PipelineError> {
    calibrate_resumable_threads(
        mounting0,
        camera0,
        source,
        cfg,
        threads,
        None,
        &mut |_| Ok(()),
        None,
    )
}

/// Receives each image's estimated attitude correction, in file order (`--attitude-out`).
pub type AttitudeSink<'a> = dyn FnMut(&AttitudeCorrection) -> Result<(), EstimationError> + 'a;

/// [`calibrate_resumable`] on `threads` threads (see [`calibrate_threads`]). The attitude
/// nuisance and robust losses keep the sequential fold (their state spans chunks).
///
/// With `attitudes`, one more pass at the solution recovers each image's attitude
/// correction (the eliminated nuisance, by back-substitution: docs/spec.md §11.1) and hands
/// it over image by image; that needs [`CalibrateConfig::attitude_sigma_arcsec`].
#[allow(clippy::too_many_arguments)]
pub fn calibrate_resumable_threads<S: ObservationSource<Observation>>(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    source: S,
    cfg: &CalibrateConfig,
    threads: usize,
    resume: Option<SchemeState>,
    save: &mut dyn FnMut(&SchemeState) -> Result<(), EstimationError>,
    attitudes: Option<&mut AttitudeSink<'_>>,
) -> Result<CalibrationRun, PipelineError> {
    let mut source = source;
    if cfg.centroid_sigma_from_file {
        check_row_sigmas(&mut source, cfg.centroid_sigma_px.is_some())?;
    }
    let (problem, local) = problem_for(camera0, cfg)?;
    if problem.has_dependence() {
        check_conditions(&mut source, &problem)?;
    }
    if attitudes.is_some() && local.is_none() {
        return Err(PipelineError::Config(
            "attitude corrections are estimated only with the per-image attitude term: give --attitude-sigma-arcsec".into(),
        ));
    }
    let x0 = problem.full_start(CalibrationProblem::start(mounting0, camera0), None);
    let pool = if threads == 1 || local.is_some() || cfg.robust != RobustLoss::None {
        None
    } else {
        Some(thread_pool(threads)?).filter(|p| p.current_num_threads() > 1)
    };
    let mut lin = CalibrationLinearization::new(&problem, source).with_robust(cfg.robust);
    if let Some(l) = &local {
        lin = lin.with_local(l);
    }
    if let Some(pool) = pool {
        lin = lin.with_pool(pool);
    }
    let summary = solve_scheme(&mut lin, &x0, cfg, resume, save)?;
    if let (Some(sink), Some(l)) = (attitudes, &local) {
        // Scaled as the last stage's covariance is; at the solution the global step is
        // below the stopping rule, so Δg = 0.
        let variance_factor = summary
            .stages
            .last()
            .and_then(|(_, s)| s.diagnostics.as_ref())
            .map_or(1.0, |d| d.variance_factor);
        lin.recover_locals(&summary.x, &[], &[], variance_factor, &mut |e| {
            sink(&l.correction(&e))
        })
        .map_err(unevaluable)?;
    }
    let screening = screening_after(&problem, cfg, lin.source_mut(), &summary.x)?;
    finish_run(camera0, &problem, cfg, summary, screening)
}

/// The screening a run ends with when `cfg.screen` (two more passes at the solution `x`: the
/// robust scale, then the rows beyond [`SCREEN_K`] of it, docs/spec.md §11.2), else none;
/// every engine (the host's here, the flight core's in navcal-onboard) screens through it.
pub fn screening_after<S: ObservationSource<Observation>>(
    problem: &CalibrationProblem,
    cfg: &CalibrateConfig,
    source: &mut S,
    x: &[f64],
) -> Result<Option<Screening>, PipelineError> {
    if !cfg.screen {
        return Ok(None);
    }
    Ok(Some(navcal_estimator::screen(
        problem,
        source,
        x,
        SCREEN_K,
        SCREEN_WORST,
    )?))
}

/// The problem a run of `cfg` solves from `camera0` (its whitening by `--centroid-sigma-px`
/// or each row's own σ) and the per-image attitude term of `--attitude-sigma-arcsec`. A
/// fold of a part of the data elsewhere (the Python package's Spark driver) builds the same.
pub fn problem_for(
    camera0: &dyn CameraModel,
    cfg: &CalibrateConfig,
) -> Result<(CalibrationProblem, Option<AttitudeNuisance>), PipelineError> {
    let f_px = camera0.focal_px();
    let sigma_t = residuals::tangent_sigma(cfg, f_px);
    if let Some(s) = cfg.centroid_sigma_px {
        if !(s.is_finite() && s > 0.0) {
            return Err(PipelineError::Config(format!(
                "--centroid-sigma-px must be > 0, got {s}"
            )));
        }
    }
    let whitening = if cfg.centroid_sigma_from_file {
        Whitening::per_row(f_px, cfg.centroid_sigma_px.map(|_| sigma_t))
    } else {
        Whitening::constant(sigma_t)
    };
    let problem =
        CalibrationProblem::whitened(camera0, whitening).with_dependence(&cfg.dependence)?;
    let local = match cfg.attitude_sigma_arcsec {
        Some(s) if s.is_finite() && s > 0.0 => Some(AttitudeNuisance::for_problem(s, &problem)),
        Some(s) => {
            return Err(PipelineError::Config(format!(
                "--attitude-sigma-arcsec must be > 0, got {s}"
            )))
        }
        None => None,
    };
    Ok((problem, local))
}

pub(crate) fn unevaluable(e: EstimationError) -> PipelineError {
    match e {
        EstimationError::Evaluation { index, reason } => PipelineError::Unevaluable {
            line: index,
            reason,
        },
        other => other.into(),
    }
}

/// Runs the scheme of `cfg` from `x0` on any linearization of the problem (the one of
/// [`calibrate_resumable_threads`], or passes folded elsewhere); a failed stage is an error
/// carrying its diagnostics.
pub fn solve_scheme<L: Linearization>(
    lin: &mut L,
    x0: &[f64],
    cfg: &CalibrateConfig,
    resume: Option<SchemeState>,
    save: &mut dyn FnMut(&SchemeState) -> Result<(), EstimationError>,
) -> Result<SchemeSummary, PipelineError> {
    let summary = cfg
        .scheme
        .run_resumable(lin, x0, cfg.solver.as_ref(), resume, save)
        .map_err(unevaluable)?;
    if let Some((stage, s)) = summary.failure() {
        let reason = match &s.termination {
            Termination::Failed { reason } => reason.clone(),
            other => format!("{other:?}"),
        };
        let advice = match conditioning_advice(s) {
            Some(a) => format!("; {a}"),
            None => String::new(),
        };
        return Err(PipelineError::SolveFailed {
            stage: stage.clone(),
            reason,
            advice,
        });
    }
    Ok(summary)
}

/// The run of a solved scheme: the mounting and the internal model at its solution.
pub fn finish_run(
    camera0: &dyn CameraModel,
    problem: &CalibrationProblem,
    cfg: &CalibrateConfig,
    summary: SchemeSummary,
    screening: Option<Screening>,
) -> Result<CalibrationRun, PipelineError> {
    let mounting = Mounting::from_array(&summary.x[..3]);
    let mut internal = camera0.clone_box();
    let n_base = problem.n_base();
    internal.set_values(&summary.x[3..n_base])?;
    let coefficients = summary.x[n_base..].to_vec();
    Ok(CalibrationRun {
        mounting,
        internal,
        summary,
        screening,
        dependence: cfg.dependence.clone(),
        coefficients,
    })
}

/// Before a run weighted by each row's own σ (one pass): every row's `sigma_s, sigma_l` must
/// be finite and > 0, and a row without them needs the `--centroid-sigma-px` fallback; the
/// first row that breaks either is the error, named by its line.
pub fn check_row_sigmas<S: ObservationSource<Observation>>(
    source: &mut S,
    fallback: bool,
) -> Result<(), PipelineError> {
    let mut bad: Option<(u64, String)> = None;
    let mut index = 0u64;
    source.pass(&mut |chunk| {
        for o in chunk {
            index += 1;
            if bad.is_some() {
                return Ok(());
            }
            let line = if o.line > 0 { o.line } else { index };
            bad = match o.centroid_sigma_px {
                Some([a, b]) if !(a.is_finite() && a > 0.0 && b.is_finite() && b > 0.0) => Some((
                    line,
                    format!("sigma_s, sigma_l = {a}, {b} px cannot weight the row (--centroid-sigma-from-file): both must be > 0"),
                )),
                None if !fallback => Some((
                    line,
                    "the row has no sigma_s, sigma_l to weight it by (--centroid-sigma-from-file); give --centroid-sigma-px S to weight rows without them by S".into(),
                )),
                _ => None,
            };
        }
        Ok(())
    })?;
    match bad {
        Some((line, reason)) => Err(PipelineError::RowSigma { line, reason }),
        None => Ok(()),
    }
}

/// Before a run with a dependence (one pass): every row has the `t`/`temp_c` it needs;
/// the first that does not is the error, named by its line. Public for a fold of a part
/// of the data elsewhere (the Python package's accumulator and Spark job), which checks
/// each part before folding it.
pub fn check_conditions<S: ObservationSource<Observation>>(
    source: &mut S,
    problem: &CalibrationProblem,
) -> Result<(), PipelineError> {
    let dep = problem.dependence();
    let mut b = vec![0.0; dep.coefficients().len()];
    let mut bad: Option<(u64, String)> = None;
    let mut index = 0u64;
    source.pass(&mut |chunk| {
        for o in chunk {
            index += 1;
            if bad.is_some() {
                return Ok(());
            }
            let at = navcal_models::dependence::Conditions {
                t: o.t,
                temp_c: o.temp_c,
            };
            if let Err(reason) = dep.basis(at, &mut b) {
                bad = Some((if o.line > 0 { o.line } else { index }, reason));
            }
        }
        Ok(())
    })?;
    match bad {
        Some((line, reason)) => Err(PipelineError::RowConditions { line, reason }),
        None => Ok(()),
    }
}

/// When a stage's normal matrix is ill-conditioned: which parameters the data cannot
/// separate, and the `--fix` that would help.
pub fn conditioning_advice(s: &SolveSummary) -> Option<String> {
    let d = s.diagnostics.as_ref()?;
    // Several weak combinations: name a parameter for each at once, so one rerun suffices
    // instead of one failed run per parameter.
    if d.null_fix.len() > 1 {
        return Some(format!(
            "the data cannot see {} combinations of the free parameters ({}scaled condition number {:.3e}); hold these {} at their start values together: `--fix {}`",
            d.null_fix.len(),
            d.null_space
                .as_ref()
                .map_or(String::new(), |n| format!("the weakest: {n}; ")),
            d.scaled_condition_number,
            d.null_fix.len(),
            d.null_fix.join(",")
        ));
    }
    if let Some(null) = &d.null_space {
        // Its dominant component comes first ("+0.743·y0 +0.461·f …").
        let first = null.split('·').nth(1)?.split_whitespace().next()?;
        return Some(format!(
            "the data cannot see the combination {null} (scaled condition number {:.3e}); hold one of its parameters at its start value, e.g. `--fix {first}`",
            d.scaled_condition_number
        ));
    }
    let top = d.top_correlations.first()?;
    if d.scaled_condition_number < 1e8 && top.correlation.abs() < 0.99999 {
        return None;
    }
    Some(format!(
        "the data cannot separate {} from {} (correlation {:+.4}, scaled condition number {:.3e}); hold one at its start value, e.g. `--fix {}`",
        top.a, top.b, top.correlation, d.scaled_condition_number, top.b
    ))
}

/// The run's verdict: converged, or the first stage that stopped at its iteration cap, with
/// what it means and what to try (the worst rows when the screening found outliers, the
/// correlated parameters when the matrix is ill-conditioned).
pub fn verdict(run: &CalibrationRun, robust: RobustLoss) -> Verdict {
    let Some((stage, s)) = run
        .summary
        .stages
        .iter()
        .find(|(_, s)| !s.termination.is_converged())
    else {
        return Verdict {
            status: "converged".into(),
            stage: None,
            message: None,
        };
    };
    let mut message = format!(
        "the {stage} solve stopped at its iteration cap ({} iteration{}) without meeting its stopping rule: the result is not a solution",
        s.iterations,
        if s.iterations == 1 { "" } else { "s" }
    );
    if let Some(sc) = run.screening.as_ref().filter(|sc| sc.beyond > 0) {
        message.push_str(&format!(
            "; {} rows sit beyond {} robust σ (worst: {}){}",
            sc.beyond,
            sc.k,
            worst_lines(sc),
            if robust == RobustLoss::None {
                ", outliers? rerun with `--robust cauchy`, or remove those lines"
            } else {
                ""
            }
        ));
    }
    if let Some(a) = conditioning_advice(s) {
        message.push_str(&format!("; {a}"));
    }
    Verdict {
        status: "not_converged".into(),
        stage: Some(stage.clone()),
        message: Some(message),
    }
}

/// "line L (z σ), …" for the worst rows of a screening.
pub fn worst_lines(sc: &Screening) -> String {
    sc.worst
        .iter()
        .map(|(line, z)| format!("line {line} ({z:.1} σ)"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The screening as the calibration file records it, with the warning a plain least-squares
/// solve gets when many rows sit beyond [`SCREEN_K`] robust σ.
pub fn residual_screen(sc: &Screening, robust: RobustLoss) -> ResidualScreen {
    let plain = robust == RobustLoss::None;
    let warning = if plain && sc.fraction() > SCREEN_WARN_FRACTION {
        Some(format!(
            "{} of {} rows ({:.2} %) sit beyond {} robust σ after a plain least-squares solve, which has probably absorbed outliers (misidentified stars?); worst: {}; rerun with `--robust cauchy`",
            sc.beyond,
            sc.observations,
            100.0 * sc.fraction(),
            sc.k,
            worst_lines(sc)
        ))
    } else if plain && sc.far > 0 {
        // Few, but far: a handful of misidentified stars can double the RMS.
        Some(format!(
            "{} of {} rows sit beyond {FAR_Z} robust σ after a plain least-squares solve, which they pull on (misidentified stars?); worst: {}; rerun with `--robust cauchy` or remove them",
            sc.far,
            sc.observations,
            worst_lines(sc)
        ))
    } else {
        None
    };
    ResidualScreen {
        k: sc.k,
        beyond: sc.beyond,
        fraction: sc.fraction(),
        worst: sc.worst.clone(),
        warning,
        far_k: FAR_Z,
        far: sc.far,
    }
}

/// The formal σ of each parameter of the run's vector, internal units, from the last stage
/// that freed it (`None`: no stage did).
pub fn formal_std_devs(run: &CalibrationRun) -> Vec<Option<f64>> {
    let params = run.problem().parameters_owned();
    let mut out = vec![None; params.len()];
    for (_, s) in &run.summary.stages {
        if let Some(d) = &s.diagnostics {
            for (k, name) in d.parameters.iter().enumerate() {
                if let Some(i) = params.iter().position(|p| &p.name == name) {
                    out[i] = Some(d.std_dev[k]);
                }
            }
        }
    }
    out
}

/// The calibration file of a run.
pub fn to_calibration(
    run: &CalibrationRun,
    cfg: &CalibrateConfig,
    input: InputInfo,
) -> Calibration {
    let (robust, robust_k) = cfg.robust_name();
    let problem = run.problem();
    let params = problem.parameters_owned();
    let display = problem.display_units();
    let sds = formal_std_devs(run);
    let n_base = params.len() - run.coefficients.len();
    let dependence = (!run.dependence.is_empty()).then(|| DependenceResult {
        terms: run.dependence.clone(),
        coefficients: params[n_base..]
            .iter()
            .zip(&run.coefficients)
            .zip(&sds[n_base..])
            .map(|((p, &value), &std_dev)| CoefficientValue {
                name: p.name.clone(),
                unit: p.unit.clone(),
                value,
                std_dev,
            })
            .collect(),
    });
    let formal: Vec<FormalEntry> = params
        .iter()
        .zip(&display)
        .zip(&sds)
        .filter_map(|((p, d), &sd)| {
            let sd = sd?;
            let (unit, std_dev) = if p.group == "external" {
                ("deg".to_string(), sd.to_degrees())
            } else {
                (p.unit.clone(), sd)
            };
            Some(FormalEntry {
                name: p.name.clone(),
                unit,
                std_dev,
                internal_unit: Some(p.unit.clone()),
                internal_std_dev: Some(sd),
                field: Some(d.field.clone()),
                field_unit: Some(d.unit.clone()),
                field_std_dev: Some(d.show(sd)),
            })
        })
        .collect();
    let flagged: Vec<FlaggedRow> = run
        .summary
        .stages
        .last()
        .map(|(_, s)| {
            let excluded = s.excluded.iter().map(|&line| FlaggedRow {
                line,
                weight: 0.0,
                reason: Some("not evaluable at the solution's angles".into()),
            });
            s.flagged
                .iter()
                .map(|&(line, weight)| FlaggedRow {
                    line,
                    weight,
                    reason: None,
                })
                .chain(excluded)
                .collect()
        })
        .unwrap_or_default();
    Calibration {
        format: CALIBRATION_FORMAT.into(),
        version: CALIBRATION_VERSION,
        external: ExternalAngles::from_mounting(&run.mounting),
        internal: run.internal.clone(),
        scheme: run.summary.scheme.clone(),
        solver: serde_json::to_value(&cfg.solver).unwrap_or(serde_json::Value::Null),
        model: cfg.model.name().into(),
        options: CalibrationOptions {
            centroid_sigma_px: cfg.centroid_sigma_px,
            centroid_sigma_from_file: cfg.centroid_sigma_from_file,
            attitude_sigma_arcsec: cfg.attitude_sigma_arcsec,
            robust: robust.into(),
            robust_k,
        },
        input,
        stages: StageReport::from_scheme(&run.summary),
        flagged,
        formal: Some(FormalUncertainty { parameters: formal }),
        verdict: Some(verdict(run, cfg.robust)),
        screening: run
            .screening
            .as_ref()
            .map(|sc| residual_screen(sc, cfg.robust)),
        dependence,
        created_by: Calibration::creator(),
    }
}
