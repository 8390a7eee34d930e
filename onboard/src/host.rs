//! The ground adapter of the core (feature `host`, never linked on board): runs a
//! [`Calibrator`] over any re-readable source of navcal observations with the options of a
//! host [`CalibrateConfig`], and reports the outcome as the host engine does
//! ([`navcal_pipeline::CalibrationRun`], so `navcal calibrate --engine onboard` writes the
//! same calibration JSON). What the core does not support is a [`PipelineError::Config`]
//! naming it. The formal σ, the stage diagnostics and the residual screening are the host's
//! reporting code applied to the core's normals and solution.

use std::string::{String, ToString};
use std::vec::Vec;
use std::{boxed::Box, format, vec};

use navcal_estimator::{
    Diagnostics, EstimationError, GaussNewton, IterationRecord, Mask, NormalEquations,
    ObservationSource, Parameter, RobustLoss, SchemeSummary, SolveSummary, Termination,
};
use navcal_models::camera::{CameraModel, PointingPolynomial};
use navcal_models::dependence::Dependence;
use navcal_models::frames::Mounting;
use navcal_models::problems::CalibrationProblem;
use navcal_models::Observation;
use navcal_pipeline::{CalibrateConfig, CalibrationRun, PipelineError};

use crate::engine::{
    Calibrator, Config, StageHealth, Star, Step, MAX_HARMONICS, MAX_ITERATIONS, STAGES_EXTERNAL,
    STAGES_INTERNAL, STAGE_CONVERGED_STALL, STAGE_CONVERGED_STEP, STAGE_ITERATION_CAP,
};
use crate::status::Status;

/// What the host configuration asks of the core, once checked to be supported.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    pub config: Config,
    pub degree: u32,
    pub harmonics: u32,
}

fn unsupported(what: String) -> PipelineError {
    PipelineError::Config(format!(
        "--engine onboard: {what}; the onboard core supports the stepwise, internal-only and external-only schemes with one round, the polynomial model (degree 1-5), Gauss-Newton, one centroid σ (--centroid-sigma-px), the attitude term (--attitude-sigma-arcsec) and orbit harmonics of the mounting (up to {MAX_HARMONICS}); use --engine host"
    ))
}

/// The core's configuration for `cfg` from `camera0`, or an error naming what it lacks.
pub fn plan(camera0: &dyn CameraModel, cfg: &CalibrateConfig) -> Result<Plan, PipelineError> {
    let poly = camera0
        .as_any()
        .downcast_ref::<PointingPolynomial>()
        .ok_or_else(|| unsupported(format!("model `{}`", cfg.model.name())))?;
    if cfg.robust != RobustLoss::None {
        return Err(unsupported(format!("--robust {}", cfg.robust.name())));
    }
    if cfg.centroid_sigma_from_file {
        return Err(unsupported("--centroid-sigma-from-file".into()));
    }
    let gn = gauss_newton(cfg)?;
    let harmonics = harmonics(&cfg.dependence)?;
    let (problem, _) = navcal_pipeline::problem_for(camera0, cfg)?;
    let stages = stages(cfg, problem.parameters_owned().as_slice(), problem.n_base())?;
    let (orbit_period_s, orbit_t0_s) = match cfg.dependence.terms.get("mounting") {
        Some(b) => b.orbit.map_or((0.0, 0.0), |o| (o.period_s, o.t0_s)),
        None => (0.0, 0.0),
    };
    let config = Config {
        width: poly.detector.width,
        height: poly.detector.height,
        stages,
        max_iterations: u32::try_from(gn.max_iterations)
            .ok()
            .filter(|n| (1..=MAX_ITERATIONS as u32).contains(n))
            .ok_or_else(|| {
                unsupported(format!(
                    "an iteration cap of {} (1..={MAX_ITERATIONS})",
                    gn.max_iterations
                ))
            })?,
        sigma_t: problem.sigma_t(),
        attitude_sigma_rad: cfg
            .attitude_sigma_arcsec
            .map_or(0.0, |s| (s / 3600.0).to_radians()),
        step_tolerance: gn.step_tolerance,
        cost_tolerance: gn.cost_tolerance,
        gate_k: 0.0,
        orbit_period_s,
        orbit_t0_s,
    };
    Ok(Plan {
        config,
        degree: poly.degree,
        harmonics,
    })
}

/// The Gauss-Newton configuration of `cfg`'s solver (the only solver the core runs).
fn gauss_newton(cfg: &CalibrateConfig) -> Result<GaussNewton, PipelineError> {
    let mut v = serde_json::to_value(&cfg.solver)
        .map_err(|e| PipelineError::Config(format!("solver config: {e}")))?;
    let kind = v.get("kind").and_then(|k| k.as_str()).unwrap_or_default();
    if kind != "gauss_newton" {
        return Err(unsupported(format!("solver `{}`", cfg.solver.name())));
    }
    if let Some(m) = v.as_object_mut() {
        m.remove("kind");
    }
    serde_json::from_value(v).map_err(|e| PipelineError::Config(format!("solver config: {e}")))
}

/// The number of orbit harmonics of a dependence the core supports: none, or an orbit
/// series (only) of the three mounting angles.
fn harmonics(dep: &Dependence) -> Result<u32, PipelineError> {
    if dep.is_empty() {
        return Ok(0);
    }
    let keys: Vec<&str> = dep.terms.keys().map(String::as_str).collect();
    match (keys.as_slice(), dep.terms.get("mounting")) {
        (["mounting"], Some(b)) if b.temperature.is_none() && b.time.is_none() => match b.orbit {
            Some(o) if (1..=MAX_HARMONICS as u32).contains(&o.harmonics) => Ok(o.harmonics),
            _ => Err(unsupported(format!(
                "a mounting dependence other than 1..={MAX_HARMONICS} orbit harmonics"
            ))),
        },
        _ => Err(unsupported(format!(
            "a dependence of {} (only the mounting's orbit harmonics are supported)",
            keys.join(", ")
        ))),
    }
}

/// The stages of `cfg`'s scheme as the core's stage mask: one round of an external stage
/// freeing exactly the mounting (and its harmonics) and/or an internal one freeing exactly
/// the polynomial.
fn stages(
    cfg: &CalibrateConfig,
    params: &[Parameter],
    n_base: usize,
) -> Result<u32, PipelineError> {
    let scheme = &cfg.scheme;
    if scheme.rounds != 1 {
        return Err(unsupported(format!("{} rounds", scheme.rounds)));
    }
    let external: Vec<usize> = (0..3).chain(n_base..params.len()).collect();
    let internal: Vec<usize> = (3..n_base).collect();
    let mut mask = 0u32;
    for st in &scheme.stages {
        let free = Mask::from_selectors(params, &st.free)
            .map_err(|e| PipelineError::Config(e.to_string()))?
            .free_indices();
        let bit = if free == external && mask == 0 {
            STAGES_EXTERNAL
        } else if free == internal && mask & STAGES_INTERNAL == 0 {
            STAGES_INTERNAL
        } else {
            return Err(unsupported(format!(
                "scheme `{}` (stage `{}` frees {}; --fix/--free are not supported)",
                scheme.name,
                st.name,
                free.iter()
                    .map(|&i| params[i].name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        };
        if st.solver.is_some() {
            return Err(unsupported(format!(
                "a solver of its own in stage `{}`",
                st.name
            )));
        }
        mask |= bit;
    }
    if mask == 0 {
        return Err(unsupported(format!(
            "scheme `{}` without stages",
            scheme.name
        )));
    }
    Ok(mask)
}

/// The core's star of a host observation.
pub fn star(o: &Observation) -> Star {
    Star {
        image: o.image,
        q: o.attitude.q,
        v: [o.star.x, o.star.y, o.star.z],
        s: o.s,
        l: o.l,
        t: o.t.unwrap_or(f64::NAN),
    }
}

/// Run the core over `source` from `mounting0` and `camera0` (a pointing polynomial) with
/// the options of `cfg`: the onboard counterpart of [`navcal_pipeline::calibrate`], screened
/// as the host run is when `cfg.screen`.
pub fn calibrate<S: ObservationSource<Observation>>(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    source: &mut S,
    cfg: &CalibrateConfig,
) -> Result<CalibrationRun, PipelineError> {
    let plan = plan(camera0, cfg)?;
    let (problem, _) = navcal_pipeline::problem_for(camera0, cfg)?;
    let poly = camera0
        .as_any()
        .downcast_ref::<PointingPolynomial>()
        .ok_or_else(|| unsupported("a model other than the polynomial".into()))?;
    let start = Start {
        mounting: mounting0.as_array(),
        ax: &poly.ax,
        ay: &poly.ay,
    };
    let outcome = dispatch(&plan, &start, source)?;
    let summary = summarise(&problem, cfg, &outcome)?;
    let screening = navcal_pipeline::screening_after(&problem, cfg, source, &summary.x)?;
    navcal_pipeline::finish_run(camera0, &problem, cfg, summary, screening)
}

/// The start of a run, host units.
struct Start<'a> {
    mounting: [f64; 3],
    ax: &'a [f64],
    ay: &'a [f64],
}

/// What the core gives back: each stage's health, its last normals (dense, row-major,
/// symmetric), and the vector in host order at its end.
pub struct Outcome {
    pub stages: Vec<(Step, StageHealth, Normals, Vec<f64>)>,
    pub x: Vec<f64>,
    pub max_iterations: u32,
    pub step_tolerance: f64,
    pub cost_tolerance: f64,
}

/// A stage's last normal equations, dense.
pub struct Normals {
    pub dim: usize,
    pub matrix: Vec<f64>,
    pub rhs: Vec<f64>,
    pub rtr: f64,
    pub rows: u64,
    pub observations: u64,
}

fn dense<const N: usize>(n: &crate::linalg::Normals<N>) -> Normals {
    let mut matrix = vec![0.0; N * N];
    for i in 0..N {
        for j in 0..N {
            matrix[i * N + j] = crate::linalg::sym(&n.ata, i, j);
        }
    }
    Normals {
        dim: N,
        matrix,
        rhs: n.atb.to_vec(),
        rtr: n.rtr,
        rows: n.rows,
        observations: n.observations,
    }
}

fn dispatch<S: ObservationSource<Observation>>(
    plan: &Plan,
    start: &Start<'_>,
    source: &mut S,
) -> Result<Outcome, PipelineError> {
    macro_rules! run {
        ($nt:literal, $n2:literal, $ne:literal) => {
            drive::<$nt, $n2, $ne, S>(plan.config, start, source)
        };
    }
    match (plan.degree, plan.harmonics) {
        (1, 0) => run!(3, 6, 3),
        (2, 0) => run!(6, 12, 3),
        (3, 0) => run!(10, 20, 3),
        (4, 0) => run!(15, 30, 3),
        (5, 0) => run!(21, 42, 3),
        (1, 1) => run!(3, 6, 9),
        (2, 1) => run!(6, 12, 9),
        (3, 1) => run!(10, 20, 9),
        (4, 1) => run!(15, 30, 9),
        (5, 1) => run!(21, 42, 9),
        (1, 2) => run!(3, 6, 15),
        (2, 2) => run!(6, 12, 15),
        (3, 2) => run!(10, 20, 15),
        (4, 2) => run!(15, 30, 15),
        (5, 2) => run!(21, 42, 15),
        (d, h) => Err(unsupported(format!("degree {d} with {h} harmonics"))),
    }
}

/// The vector in host order: `[mounting | ax | ay | harmonic coefficients]`.
fn host_x<const NT: usize, const N2: usize, const NE: usize>(
    cal: &Calibrator<NT, N2, NE>,
) -> Vec<f64> {
    let ext = cal.external();
    let (ax, ay) = cal.coefficients();
    ext[..3]
        .iter()
        .chain(ax.iter())
        .chain(ay.iter())
        .chain(ext[3..].iter())
        .copied()
        .collect()
}

/// The passes: the stars of `source` replayed until the core is done.
fn drive<const NT: usize, const N2: usize, const NE: usize, S: ObservationSource<Observation>>(
    config: Config,
    start: &Start<'_>,
    source: &mut S,
) -> Result<Outcome, PipelineError> {
    let (mut ax, mut ay) = ([0.0; NT], [0.0; NT]);
    ax.copy_from_slice(start.ax);
    ay.copy_from_slice(start.ay);
    let orbit = vec![0.0; NE - 3];
    let mut cal = Box::new(
        Calibrator::<NT, N2, NE>::new(config, start.mounting, ax, ay, &orbit).map_err(|s| {
            PipelineError::Config(format!("--engine onboard: configuration refused ({s:?})"))
        })?,
    );
    let mut stages = Vec::new();
    while let Some(step) = cal.step() {
        if cal.begin_pass() != Status::Ok {
            return Err(PipelineError::Config(
                "--engine onboard: pass out of order".into(),
            ));
        }
        let mut index = 0u64;
        source.pass(&mut |chunk| {
            for o in chunk {
                index += 1;
                let line = if o.line > 0 { o.line } else { index };
                match cal.add_star(&star(o)) {
                    Status::Ok | Status::Rejected => {}
                    Status::BehindCamera => {
                        return Err(EstimationError::Evaluation {
                            index: line,
                            reason: "star is not in front of the camera with these angles".into(),
                        })
                    }
                    other => {
                        return Err(EstimationError::InvalidInput(format!(
                            "line {line}: the onboard core cannot use the row ({other:?}: a non-finite field, or no `t` for the orbit harmonics)"
                        )))
                    }
                }
            }
            Ok(())
        })
        .map_err(|e| match e {
            EstimationError::Evaluation { index, reason } => {
                PipelineError::Unevaluable { line: index, reason }
            }
            other => other.into(),
        })?;
        let status = cal.end_pass();
        if cal.step() != Some(step) {
            let n = match step {
                Step::External => dense(cal.external_normals()),
                Step::Internal => dense(cal.internal_normals()),
            };
            stages.push((step, *cal.health(step), n, host_x(&cal)));
        }
        if status.is_fatal() {
            let name = match step {
                Step::External => "external",
                Step::Internal => "internal",
            };
            return Err(match status {
                Status::TooFewStars => EstimationError::TooFewObservations {
                    rows: cal.health(step).rows,
                    params: cal.health(step).free as usize,
                }
                .into(),
                other => PipelineError::SolveFailed {
                    stage: name.into(),
                    reason: format!("{other:?}: {}", failure_text(other)),
                    advice: String::new(),
                },
            });
        }
    }
    Ok(Outcome {
        x: host_x(&cal),
        stages,
        max_iterations: config.max_iterations,
        step_tolerance: config.step_tolerance,
        cost_tolerance: config.cost_tolerance,
    })
}

fn failure_text(s: Status) -> &'static str {
    match s {
        Status::Singular => "the normal matrix is not positive definite or its scaled pivots spread by more than 1e14",
        Status::NotFinite => "cost is not finite",
        _ => "the solve could not continue",
    }
}

/// The scheme summary of the core's run, as the host's solver reports it.
fn summarise(
    problem: &CalibrationProblem,
    cfg: &CalibrateConfig,
    out: &Outcome,
) -> Result<SchemeSummary, PipelineError> {
    let params = problem.parameters_owned();
    let mut stages = Vec::new();
    for ((_, h, n, x), st) in out.stages.iter().zip(&cfg.scheme.stages) {
        let free_idx = Mask::from_selectors(&params, &st.free)
            .map_err(|e| PipelineError::Config(e.to_string()))?
            .free_indices();
        let free_params: Vec<Parameter> = free_idx.iter().map(|&i| params[i].clone()).collect();
        // The core's external vector is `[angles | harmonics]`, the host's free order too.
        let mut ne = NormalEquations::new(n.dim);
        ne.add_dense(&n.matrix, &n.rhs, n.rtr);
        ne.add_counts(n.observations, n.rows);
        let iterations = h.iterations as usize;
        let history: Vec<IterationRecord> = (0..iterations.min(MAX_ITERATIONS))
            .map(|i| IterationRecord {
                iteration: i,
                cost: h.history_cost[i],
                step: h.history_step[i],
                damping: 0.0,
            })
            .collect();
        let size = history.last().map_or(f64::NAN, |r| r.step);
        let termination = match h.state {
            STAGE_CONVERGED_STEP => Termination::Converged {
                reason: format!("scaled step {size:.3e} <= {:.1e}", out.step_tolerance),
            },
            STAGE_CONVERGED_STALL => Termination::Converged {
                reason: format!(
                    "cost changed by less than {:.1e} of itself (scaled step {size:.3e})",
                    out.cost_tolerance
                ),
            },
            STAGE_ITERATION_CAP => Termination::IterationCap {
                iterations: out.max_iterations as usize,
            },
            other => Termination::Failed {
                reason: format!("stage state {other}"),
            },
        };
        let summary = SolveSummary {
            solver: "gauss-newton".into(),
            termination,
            iterations,
            // The host counts one pass per Gauss-Newton iteration (its linear internal step
            // answers the second from the first pass); the core counts the passes it read.
            passes: h.iterations as usize,
            x: x.clone(),
            free: free_params.iter().map(|p| p.name.clone()).collect(),
            initial_cost: h.initial_cost,
            final_cost: n.rtr,
            rms: if n.rows > 0 {
                (n.rtr / n.rows as f64).sqrt()
            } else {
                f64::NAN
            },
            observations: n.observations,
            rows: n.rows,
            history,
            diagnostics: Some(Diagnostics::from_normals(&ne, &free_params, None)),
            flagged: Vec::new(),
            excluded: Vec::new(),
        };
        stages.push((st.name.clone(), summary));
    }
    Ok(SchemeSummary {
        scheme: cfg.scheme.name.clone(),
        x: out.x.clone(),
        stages,
    })
}
