//! Running a comparison: each Monte Carlo run simulates once and solves every combination on
//! the same observations; a failed solve is a recorded outcome, never an abort; the runs of
//! a combination are then summarised.

use std::time::Instant;

use navcal_catalogs::Catalog;
use navcal_estimator::{
    Correlation, Diagnostics, Parameter, SchemeSummary, SliceSource, Termination,
};
use navcal_models::camera::CameraModel;
use navcal_models::frames::Mounting;
use navcal_models::problems::{CalibrationLinearization, CalibrationProblem};
use navcal_models::Observation;
use navcal_models::StrictCamera;
use navcal_pipeline::{solver_by_name, starting_camera, CalibrationRun};
use navcal_sim::evaluate::ARCSEC_PER_RAD;
use navcal_sim::simulate::simulate;

use super::results::{
    CombinationResult, CompareReport, Endpoint, Heatmap, PairSummary, RunRecord, Scatter,
    StageRecord, StageSummary, TrackedValue,
};
use super::{Combination, CompareConfig, CompareError};
use crate::judge::Judge;
use crate::stats::{max_nan, mean, median, sample_sd};

/// Outcome of one solve of one combination, with the diagnostics even when it failed.
struct Solved {
    summary: Option<SchemeSummary>,
    run: Option<CalibrationRun>,
    /// Where a failed solve stopped, when its failing stage moved at all: not a
    /// calibration, but what using it anyway would give.
    endpoint: Option<CalibrationRun>,
    /// Diagnostics of each stage's normal matrix at the point the stage started from.
    start_diagnostics: Vec<Option<Diagnostics>>,
    error: Option<String>,
    params: Vec<Parameter>,
    seconds: f64,
}

impl Solved {
    fn panicked(payload: &(dyn std::any::Any + Send)) -> Self {
        let msg = payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "unknown panic".into());
        Solved {
            summary: None,
            run: None,
            endpoint: None,
            start_diagnostics: vec![],
            error: Some(format!("internal error (a bug): {msg}")),
            params: vec![],
            seconds: f64::NAN,
        }
    }
}

fn solve_combination(
    comb: &Combination,
    obs: &[Observation],
    mounting0: &Mounting,
    ground: &dyn CameraModel,
) -> Solved {
    let t0 = Instant::now();
    let camera0 = match starting_camera(ground, comb.model) {
        Ok(c) => c,
        Err(e) => {
            return Solved {
                summary: None,
                run: None,
                endpoint: None,
                start_diagnostics: vec![],
                error: Some(format!("start: {e}")),
                params: vec![],
                seconds: t0.elapsed().as_secs_f64(),
            }
        }
    };
    // The paper's unit weights (docs/spec.md §4): this comparison is about the paper's estimator.
    let problem = CalibrationProblem::new(camera0.as_ref(), 1.0);
    let params = problem.parameters_owned();
    let scheme = match comb.scheme(&params) {
        Ok(s) => s,
        Err(e) => {
            return Solved {
                summary: None,
                run: None,
                endpoint: None,
                start_diagnostics: vec![],
                error: Some(e),
                params,
                seconds: t0.elapsed().as_secs_f64(),
            }
        }
    };
    let solver = solver_by_name(&comb.solver).expect("validated at parse");
    let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(obs));
    let x0 = CalibrationProblem::start(mounting0, camera0.as_ref());
    let outcome = scheme.run(&mut lin, &x0, solver.as_ref());
    let seconds = t0.elapsed().as_secs_f64();
    match outcome {
        Err(e) => Solved {
            summary: None,
            run: None,
            endpoint: None,
            start_diagnostics: vec![],
            error: Some(error_chain(&e)),
            params,
            seconds,
        },
        Ok(summary) => {
            let start_diagnostics = start_diagnostics(&mut lin, &params, &x0, &summary);
            let as_run = |summary: &SchemeSummary| -> Result<CalibrationRun, String> {
                let mounting = Mounting::from_array(&summary.x[..3]);
                let mut internal = camera0.clone_box();
                internal
                    .set_values(&summary.x[3..])
                    .map_err(|e| format!("the solution is not a valid camera: {e}"))?;
                Ok(CalibrationRun {
                    mounting,
                    internal,
                    summary: summary.clone(),
                    screening: None,
                    dependence: Default::default(),
                    coefficients: Vec::new(),
                })
            };
            if let Some((stage, s)) = summary.failure() {
                let reason = match &s.termination {
                    Termination::Failed { reason } => reason.clone(),
                    other => other.to_string(),
                };
                let endpoint = if s.iterations > 0 {
                    as_run(&summary).ok()
                } else {
                    None
                };
                return Solved {
                    error: Some(format!("stage {stage} failed: {reason}")),
                    summary: Some(summary),
                    run: None,
                    endpoint,
                    start_diagnostics,
                    params,
                    seconds,
                };
            }
            match as_run(&summary) {
                Ok(run) => Solved {
                    run: Some(run),
                    summary: Some(summary),
                    endpoint: None,
                    start_diagnostics,
                    error: None,
                    params,
                    seconds,
                },
                Err(e) => Solved {
                    summary: Some(summary),
                    run: None,
                    endpoint: None,
                    start_diagnostics,
                    error: Some(e),
                    params,
                    seconds,
                },
            }
        }
    }
}

/// Diagnostics of every stage at its starting point (the start vector, then the previous
/// stage's result): where the solver takes its first step. One extra pass per stage.
fn start_diagnostics(
    lin: &mut dyn navcal_estimator::Linearization,
    params: &[Parameter],
    x0: &[f64],
    summary: &SchemeSummary,
) -> Vec<Option<Diagnostics>> {
    let mut x = x0.to_vec();
    let mut out = Vec::new();
    for (_, s) in &summary.stages {
        let free: Vec<usize> = s
            .free
            .iter()
            .filter_map(|n| params.iter().position(|p| &p.name == n))
            .collect();
        let fp: Vec<Parameter> = free.iter().map(|&i| params[i].clone()).collect();
        out.push(
            lin.normals(&x, &free)
                .ok()
                .map(|n| Diagnostics::from_normals(&n, &fp, None)),
        );
        x = s.x.clone();
    }
    out
}

/// Tilt and twist of the rotation `M_est M_trueᵀ` (camera frame), arcsec.
pub fn tilt_twist_arcsec(est: &Mounting, truth: &Mounting) -> [f64; 2] {
    let r = est.matrix() * truth.matrix().transpose();
    let v = nalgebra::Rotation3::from_matrix_unchecked(r).scaled_axis() * ARCSEC_PER_RAD;
    [(v.x * v.x + v.y * v.y).sqrt(), v.z]
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

fn stage_record(
    name: &str,
    s: &navcal_estimator::SolveSummary,
    start: Option<&Diagnostics>,
    pairs: &[[String; 2]],
) -> StageRecord {
    let d = s.diagnostics.as_ref();
    StageRecord {
        name: name.into(),
        termination: s.termination.to_string(),
        converged: s.termination.is_converged(),
        failed: s.termination.is_failed(),
        iterations: s.iterations,
        scaled_condition: d.map(|d| d.scaled_condition_number).unwrap_or(f64::NAN),
        top_correlations: d.map(|d| d.top_correlations.clone()).unwrap_or_default(),
        pairs: d.map(|d| pair_correlations(d, pairs)).unwrap_or_default(),
        start_scaled_condition: start.map(|d| d.scaled_condition_number).unwrap_or(f64::NAN),
        start_top_correlations: start
            .map(|d| d.top_correlations.clone())
            .unwrap_or_default(),
        start_pairs: start
            .map(|d| pair_correlations(d, pairs))
            .unwrap_or_default(),
    }
}

fn pair_correlations(d: &Diagnostics, pairs: &[[String; 2]]) -> Vec<Correlation> {
    pairs
        .iter()
        .filter_map(|[a, b]| {
            d.correlation_of(a, b)
                .filter(|c| c.is_finite())
                .map(|c| Correlation {
                    a: a.clone(),
                    b: b.clone(),
                    correlation: c,
                })
        })
        .collect()
}

/// Estimates and formal σ of the tracked parameters: σ from the last stage that freed each.
fn tracked_values(
    summary: &SchemeSummary,
    params: &[Parameter],
    names: &[String],
) -> Vec<TrackedValue> {
    names
        .iter()
        .filter_map(|name| {
            let i = params.iter().position(|p| &p.name == name)?;
            let formal_sd = summary
                .stages
                .iter()
                .rev()
                .find_map(|(_, s)| s.diagnostics.as_ref().and_then(|d| d.std_dev_of(name)));
            Some(TrackedValue {
                name: name.clone(),
                unit: params[i].unit.clone(),
                value: summary.x[i],
                formal_sd,
            })
        })
        .collect()
}

/// Truth of a tracked parameter, when it is a parameter of the true model.
fn truth_of(name: &str, sim_truth: &[(String, f64)]) -> Option<f64> {
    sim_truth.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
}

/// Run the comparison. `progress` hears what is being done.
pub fn run_compare(
    cfg: &CompareConfig,
    catalog: &dyn Catalog,
    progress: &dyn Fn(&str),
) -> Result<CompareReport, CompareError> {
    let t0 = Instant::now();
    let combos = cfg.combinations().map_err(|message| CompareError::Config {
        path: cfg.name.clone(),
        message,
    })?;
    let mut records: Vec<Vec<RunRecord>> = vec![Vec::new(); combos.len()];
    let mut seeds = Vec::new();
    let mut rows = Vec::new();
    let mut heatmap: Option<Heatmap> = None;
    // The true parameters (the same in every run: only the noise seed changes).
    let mut last_truth: Vec<(String, f64)> = Vec::new();
    let heat_label = heatmap_label(cfg, &combos);
    for run in 0..cfg.runs {
        let (seed, sim) = simulate_run(cfg, run, catalog, progress)?;
        let obs = sim.calibration_observations();
        let check = sim.check_observations();
        seeds.push(seed);
        rows.push(obs.len());
        let truth_cam = sim.truth.true_camera.clone();
        let true_m = sim.truth.true_mounting();
        let ground = sim.truth.ground;
        let ground_model = ground.model();
        let data = RunData {
            run,
            seed,
            obs: &obs,
            judge: Judge {
                camera: &truth_cam,
                mounting: true_m,
                check: &check,
                ifov_rad: ground.ifov_rad(),
            },
            ground_mounting: ground.mounting(),
            ground_model: ground_model.as_ref(),
        };
        let true_params = true_parameters(&truth_cam, &true_m);
        for (ci, comb) in combos.iter().enumerate() {
            progress(&format!("run {}/{}: {}", run + 1, cfg.runs, comb.label));
            let solved = solve_guarded(comb, &data);
            if run == 0 && heatmap.is_none() && heat_label.as_deref() == Some(&comb.label) {
                heatmap = heatmap_of(comb, &solved);
            }
            records[ci].push(data.record(&solved, cfg));
        }
        last_truth = true_params;
    }
    let results = combos
        .iter()
        .zip(records.iter())
        .map(|(c, r)| summarise(c, r, &last_truth))
        .collect();
    Ok(CompareReport {
        name: cfg.name.clone(),
        scenario: cfg.scenario,
        runs: cfg.runs,
        seeds,
        rows_per_run: rows,
        results,
        heatmap,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The combination whose correlation matrix is drawn: the configured one, else the first
/// joint strict-model solve.
fn heatmap_label(cfg: &CompareConfig, combos: &[Combination]) -> Option<String> {
    cfg.heatmap.clone().or_else(|| {
        combos
            .iter()
            .find(|c| c.scheme == "joint" && c.model.name() == "strict")
            .map(|c| c.label.clone())
    })
}

/// Monte Carlo run `run`'s simulation, seeded `scenario.seed + run`; returns the seed too.
fn simulate_run(
    cfg: &CompareConfig,
    run: usize,
    catalog: &dyn Catalog,
    progress: &dyn Fn(&str),
) -> Result<(u64, navcal_sim::simulate::Simulation), CompareError> {
    let mut scenario = cfg.scenario;
    scenario.seed = cfg.scenario.seed.wrapping_add(run as u64);
    progress(&format!(
        "run {}/{}: simulating {} images (seed {})",
        run + 1,
        cfg.runs,
        scenario.images,
        scenario.seed
    ));
    let sim = simulate(&scenario, catalog).map_err(|source| CompareError::Simulation {
        run,
        seed: scenario.seed,
        source,
    })?;
    Ok((scenario.seed, sim))
}

/// The strict camera's and the mounting's true parameters, by name.
fn true_parameters(truth_cam: &StrictCamera, true_m: &Mounting) -> Vec<(String, f64)> {
    CalibrationProblem::new(truth_cam, 1.0)
        .parameters_owned()
        .into_iter()
        .map(|p| p.name)
        .zip(CalibrationProblem::start(true_m, truth_cam))
        .collect()
}

/// One Monte Carlo run's data, which every combination solves.
struct RunData<'a> {
    run: usize,
    seed: u64,
    obs: &'a [Observation],
    judge: Judge<'a>,
    ground_mounting: Mounting,
    ground_model: &'a dyn CameraModel,
}

/// [`solve_combination`] on the run's data, a panic inside it (a bug) becoming that row's
/// failure so that the rest of the comparison still runs; the panic hook has already
/// reported it.
fn solve_guarded(comb: &Combination, data: &RunData) -> Solved {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        solve_combination(comb, data.obs, &data.ground_mounting, data.ground_model)
    }))
    .unwrap_or_else(|payload| Solved::panicked(payload.as_ref()))
}

/// The heatmap of a solve: its stage with the most free parameters (the joint one).
fn heatmap_of(comb: &Combination, solved: &Solved) -> Option<Heatmap> {
    solved.summary.as_ref().and_then(|s| {
        s.stages
            .iter()
            .enumerate()
            .filter_map(|(k, (n, st))| st.diagnostics.as_ref().map(|d| (k, n, d)))
            .max_by_key(|(_, _, d)| d.parameters.len())
            .map(|(k, n, d)| Heatmap {
                label: comb.label.clone(),
                stage: n.clone(),
                names: d.parameters.clone(),
                start: solved
                    .start_diagnostics
                    .get(k)
                    .and_then(|d| d.as_ref())
                    .map(|d| d.correlation.clone()),
                end: d.correlation.clone(),
            })
    })
}

impl RunData<'_> {
    /// What a solve gave in this run: its stages, the tracked values, and the errors of its
    /// calibration (or of where it failed) against the truth.
    fn record(&self, solved: &Solved, cfg: &CompareConfig) -> RunRecord {
        let stages: Vec<StageRecord> = solved
            .summary
            .as_ref()
            .map(|s| {
                s.stages
                    .iter()
                    .enumerate()
                    .map(|(k, (n, st))| {
                        let start = solved.start_diagnostics.get(k).and_then(|d| d.as_ref());
                        stage_record(n, st, start, &cfg.pairs)
                    })
                    .collect()
            })
            .unwrap_or_default();
        let tracked = solved
            .summary
            .as_ref()
            .map(|s| tracked_values(s, &solved.params, &cfg.scatter))
            .unwrap_or_default();
        let mut rec = RunRecord {
            run: self.run,
            seed: self.seed,
            failure: solved.error.clone(),
            stages,
            tracked,
            external_error_arcsec: None,
            mounting_tilt_twist_arcsec: None,
            from_failed_endpoint: solved.run.is_none() && solved.endpoint.is_some(),
            map: None,
            check: None,
            seconds: solved.seconds,
        };
        if let Some(r) = solved.run.as_ref().or(solved.endpoint.as_ref()) {
            self.judge_into(r, &mut rec);
        }
        rec
    }

    /// The mounting, focal-plane and check errors of `r` into `rec`; an evaluation that
    /// fails is the record's failure unless it already has one.
    fn judge_into(&self, r: &CalibrationRun, rec: &mut RunRecord) {
        let true_m = self.judge.mounting;
        let est = r.mounting.as_array();
        let tru = true_m.as_array();
        rec.external_error_arcsec = Some([0, 1, 2].map(|k| (est[k] - tru[k]) * ARCSEC_PER_RAD));
        rec.mounting_tilt_twist_arcsec = Some(tilt_twist_arcsec(&r.mounting, &true_m));
        match self.judge.evaluate(r) {
            Ok((map, check)) => {
                rec.map = Some(map.stats);
                rec.check = Some(check);
            }
            Err(e) if rec.failure.is_none() => {
                rec.failure = Some(format!("evaluation failed: {e}"))
            }
            Err(_) => {}
        }
    }
}

/// The stage records of the runs that got as far as stage `k`.
fn stage_k(runs: &[RunRecord], k: usize) -> impl Iterator<Item = &StageRecord> {
    runs.iter().filter_map(move |r| r.stages.get(k))
}

fn summarise(comb: &Combination, runs: &[RunRecord], truth: &[(String, f64)]) -> CombinationResult {
    let ok: Vec<&RunRecord> = runs.iter().filter(|r| r.failure.is_none()).collect();
    // Stage lists agree between runs unless a run stopped early; the first run that got
    // as far as a stage list is the reference.
    let reference = runs.iter().rev().max_by_key(|r| r.stages.len());
    let (top, start_top) = worst_stage_correlations(reference);
    let ext = if ok.is_empty() {
        None
    } else {
        let e: Vec<[f64; 3]> = ok.iter().filter_map(|r| r.external_error_arcsec).collect();
        Some([0, 1, 2].map(|k| mean(e.iter().map(|v| v[k]))))
    };
    CombinationResult {
        combination: comb.clone(),
        succeeded: ok.len(),
        converged: runs.iter().filter(|r| r.converged()).count(),
        stages: stage_summaries(reference, runs),
        max_scaled_condition: median(runs.iter().map(|r| r.max_scaled_condition()).collect()),
        max_start_scaled_condition: median(
            runs.iter()
                .map(|r| max_nan(r.stages.iter().map(|s| s.start_scaled_condition)))
                .collect(),
        ),
        pairs: pair_summaries(reference, runs),
        top_correlations: top,
        start_top_correlations: start_top,
        scatter: scatter(&ok, truth),
        external_error_arcsec: ext,
        mounting_tilt_twist_arcsec: (!ok.is_empty()).then(|| mean_tilt_twist(&ok)),
        map_rms_arcsec: mean(ok.iter().filter_map(|r| r.map).map(|m| m.rms_arcsec)),
        map_max_arcsec: mean(ok.iter().filter_map(|r| r.map).map(|m| m.max_arcsec)),
        check_mean_arcsec: mean(ok.iter().filter_map(|r| r.check).map(|c| c.mean_arcsec)),
        seconds: mean(runs.iter().map(|r| r.seconds).filter(|s| s.is_finite())),
        failure: runs.iter().find_map(|r| r.failure.clone()),
        endpoint: endpoint_summary(runs),
        runs: runs.to_vec(),
    }
}

/// Per stage of the reference run: mean iterations and median condition numbers over the
/// runs.
fn stage_summaries(reference: Option<&RunRecord>, runs: &[RunRecord]) -> Vec<StageSummary> {
    reference
        .map(|f| {
            f.stages
                .iter()
                .enumerate()
                .map(|(k, s)| StageSummary {
                    name: s.name.clone(),
                    iterations: mean(stage_k(runs, k).map(|s| s.iterations as f64)),
                    scaled_condition: median(
                        stage_k(runs, k).map(|s| s.scaled_condition).collect(),
                    ),
                    start_scaled_condition: median(
                        stage_k(runs, k).map(|s| s.start_scaled_condition).collect(),
                    ),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Each configured pair a stage of the reference run freed, its correlation at the end and
/// at the start of that stage, mean over the runs.
fn pair_summaries(reference: Option<&RunRecord>, runs: &[RunRecord]) -> Vec<PairSummary> {
    let mut pairs: Vec<PairSummary> = Vec::new();
    if let Some(f) = reference {
        for (k, st) in f.stages.iter().enumerate() {
            let names = st.pairs.iter().chain(&st.start_pairs).map(|p| (&p.a, &p.b));
            for (a, b) in names {
                if pairs.iter().any(|q| &q.a == a && &q.b == b) {
                    continue;
                }
                let find = |v: &[Correlation]| {
                    v.iter()
                        .find(|q| &q.a == a && &q.b == b)
                        .map(|q| q.correlation)
                };
                pairs.push(PairSummary {
                    a: a.clone(),
                    b: b.clone(),
                    stage: st.name.clone(),
                    correlation: mean(stage_k(runs, k).filter_map(|s| find(&s.pairs))),
                    start_correlation: mean(stage_k(runs, k).filter_map(|s| find(&s.start_pairs))),
                });
            }
        }
    }
    pairs
}

/// The largest correlations of the reference run's worst-conditioned stage at its end, and
/// of its worst-conditioned stage at the start.
type StageCorrelations = (String, Vec<Correlation>);
fn worst_stage_correlations(
    reference: Option<&RunRecord>,
) -> (StageCorrelations, StageCorrelations) {
    let worst = |key: fn(&StageRecord) -> f64| {
        reference.and_then(|f| {
            f.stages
                .iter()
                .filter(|s| !key(s).is_nan())
                .max_by(|a, b| key(a).total_cmp(&key(b)))
        })
    };
    let top = worst(|s| s.scaled_condition)
        .map(|s| (s.name.clone(), s.top_correlations.clone()))
        .unwrap_or_default();
    let start_top = worst(|s| s.start_scaled_condition)
        .map(|s| (s.name.clone(), s.start_top_correlations.clone()))
        .unwrap_or_default();
    (top, start_top)
}

/// Formal σ against Monte Carlo scatter of each value the first successful run tracked.
fn scatter(ok: &[&RunRecord], truth: &[(String, f64)]) -> Vec<Scatter> {
    let mut scatter = Vec::new();
    if let Some(f) = ok.first() {
        for tv in &f.tracked {
            let external = ["pitch", "roll", "yaw"].contains(&tv.name.as_str());
            let k = if external { ARCSEC_PER_RAD } else { 1.0 };
            let values: Vec<f64> = ok
                .iter()
                .filter_map(|r| r.tracked.iter().find(|t| t.name == tv.name))
                .map(|t| t.value * k)
                .collect();
            let formal = mean(
                ok.iter()
                    .filter_map(|r| r.tracked.iter().find(|t| t.name == tv.name))
                    .filter_map(|t| t.formal_sd)
                    .map(|s| s * k),
            );
            // The true model is strict: its parameters are the truth of any fit's parameters
            // of the same name (x0, f...); a polynomial's (ax0...) have none.
            let mean_error =
                truth_of(&tv.name, truth).map(|t| mean(values.iter().copied()) - t * k);
            scatter.push(Scatter {
                name: tv.name.clone(),
                unit: if external {
                    "arcsec".into()
                } else {
                    tv.unit.clone()
                },
                formal_sd: formal,
                monte_carlo_sd: sample_sd(&values),
                mean_error,
            });
        }
    }
    scatter
}

/// Mean tilt and twist of the mounting error over `set`.
fn mean_tilt_twist(set: &[&RunRecord]) -> [f64; 2] {
    let e: Vec<[f64; 2]> = set
        .iter()
        .filter_map(|r| r.mounting_tilt_twist_arcsec)
        .collect();
    [0, 1].map(|k| mean(e.iter().map(|v| v[k])))
}

/// Where the failed solves that moved at all stopped, mean over those runs.
fn endpoint_summary(runs: &[RunRecord]) -> Option<Endpoint> {
    let ends: Vec<&RunRecord> = runs
        .iter()
        .filter(|r| r.from_failed_endpoint && r.map.is_some())
        .collect();
    (!ends.is_empty()).then(|| {
        let e: Vec<[f64; 3]> = ends
            .iter()
            .filter_map(|r| r.external_error_arcsec)
            .collect();
        Endpoint {
            runs: ends.len(),
            external_error_arcsec: [0, 1, 2].map(|k| mean(e.iter().map(|v| v[k]))),
            mounting_tilt_twist_arcsec: mean_tilt_twist(&ends),
            map_rms_arcsec: mean(ends.iter().filter_map(|r| r.map).map(|m| m.rms_arcsec)),
            map_max_arcsec: mean(ends.iter().filter_map(|r| r.map).map(|m| m.max_arcsec)),
            check_mean_arcsec: mean(ends.iter().filter_map(|r| r.check).map(|c| c.mean_arcsec)),
        }
    })
}
