//! The pull-based calibration job (docs/distributed.md): it says which pass it needs
//! ([`Need::Pass`]: fold these rows at this point, for the normal equations, the cost, the
//! robust scale, the screening or the attitude recovery) and absorbs the merged [`Part`]
//! ([`CalibrationJob::absorb`]) until it is [`Need::Done`]. It does no I/O: whoever holds
//! the data folds the parts (Spark's `mapInArrow` + `treeReduce`, a Rust loop over
//! in-memory parts, an MPI reduce), so every front end is a loop over the same job, and the
//! job runs the pipeline's own scheme, solver, stopping rule, screening and verdict: the
//! answer is `navcal calibrate`'s on the same rows, up to the rounding of merged sums.
//!
//! The solvers pull their passes (`Linearization::normals`, `cost`, `accept`) from inside
//! their step machines, Levenberg-Marquardt several per iteration. Rather than rewrite each
//! as a resumable coroutine, the job runs the scheme on a worker thread whose linearization
//! hands each pass over a channel and blocks for its part: the caller's thread sees a plain
//! request/response loop, and the solvers stay written once.

use std::collections::HashMap;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;

use navcal_estimator::{
    screen_scale, screen_scale_state, EstimationError, Linearization, NormalEquations, Parameter,
    RobustState, Screening,
};
use navcal_io::calib_file::{Calibration, InputInfo, SKIPPED_ROWS_IN_JSON};
use navcal_io::observations::skipped::{SkippedRows, LISTED_SKIPPED_ROWS};
use navcal_models::problems::{AttitudeCorrection, CalibrationProblem};

use super::pass::{absorb_scale, note_excluded, Op, Part, Task};
use crate::request::Prepared;
use crate::{finish_run, problem_for, solve_scheme, CalibrationRun, PipelineError, SCREEN_K};

/// The data a job calibrates from, as its scan of every part found it.
#[derive(Clone, Debug, Default)]
pub struct JobInput {
    /// The observations' name, in the calibration file and in messages.
    pub origin: String,
    /// Valid rows over all parts (the too-few-rows check uses them).
    pub rows: u64,
    /// Distinct images over all parts.
    pub images: u64,
    /// The rows the parts' readers skipped ([`merge_skipped`]).
    pub skipped: SkippedRows,
    /// Recover each image's attitude correction at the solution (`--attitude-out`); needs
    /// the per-image attitude term.
    pub attitudes: bool,
}

/// What a finished job gives.
#[derive(Debug)]
pub struct JobOutcome {
    /// The calibration file, its verdict included.
    pub calibration: Calibration,
    pub run: CalibrationRun,
    /// Each image's attitude correction, by image id, when [`JobInput::attitudes`].
    pub attitudes: Option<Vec<AttitudeCorrection>>,
    pub skipped: SkippedRows,
}

/// What the job needs next.
#[derive(Debug)]
pub enum Need {
    /// Fold this task over every part, merge the parts ([`Part::merge`]) and
    /// [`absorb`](CalibrationJob::absorb) the result.
    Pass(Task),
    /// The calibration is done.
    Done(Box<JobOutcome>),
}

/// The skipped rows of every part, in part order: counted, the first ones listed.
pub fn merge_skipped(parts: impl IntoIterator<Item = SkippedRows>) -> SkippedRows {
    let mut all = SkippedRows::default();
    for part in parts {
        all.count += part.count;
        let room = LISTED_SKIPPED_ROWS.saturating_sub(all.listed.len());
        all.listed.extend(part.listed.into_iter().take(room));
    }
    all
}

enum Event {
    Pass(Task),
    Finished(Result<Box<JobOutcome>, PipelineError>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// The job may be asked what it needs.
    Ready,
    /// A pass was handed out; its part is due.
    Awaiting,
    Finished,
}

/// A calibration whose passes are folded by the caller (see the module documentation).
pub struct CalibrationJob {
    events: Receiver<Event>,
    parts: Option<Sender<Part>>,
    worker: Option<JoinHandle<()>>,
    phase: Phase,
    passes: usize,
}

impl std::fmt::Debug for CalibrationJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CalibrationJob")
            .field("phase", &self.phase)
            .field("passes", &self.passes)
            .finish()
    }
}

fn usage(m: &str) -> PipelineError {
    PipelineError::Config(format!("calibration job: {m}"))
}

impl CalibrationJob {
    /// The job of the prepared request `prepared` over `input`. Invalid input (too few rows
    /// for the free parameters, attitudes without the attitude term) is the error here,
    /// before any pass.
    pub fn start(prepared: Prepared, input: JobInput) -> Result<Self, PipelineError> {
        if input.attitudes && prepared.cfg.attitude_sigma_arcsec.is_none() {
            return Err(PipelineError::Config(
                "attitude corrections are estimated only with the per-image attitude term: \
                 give its σ (option attitude_sigma_arcsec, flag --attitude-sigma-arcsec)"
                    .into(),
            ));
        }
        prepared.check_rows(&input.origin, input.rows)?;
        problem_for(prepared.start.as_ref(), &prepared.cfg)?;
        let (event_tx, events) = channel();
        let (parts_tx, parts_rx) = channel();
        let worker = std::thread::Builder::new()
            .name("navcal-calibration-job".into())
            .spawn(move || {
                let link = Link::new(&prepared, event_tx.clone(), parts_rx);
                let outcome = link.and_then(|link| drive(&prepared, input, link));
                // The caller may have gone (it dropped the job): nobody to tell.
                let _ = event_tx.send(Event::Finished(outcome));
            })
            .map_err(|e| usage(&format!("cannot start its thread: {e}")))?;
        Ok(Self {
            events,
            parts: Some(parts_tx),
            worker: Some(worker),
            phase: Phase::Ready,
            passes: 0,
        })
    }

    /// The next pass to fold, or the finished calibration; a failed solve (with its
    /// diagnostics) or a row the models cannot evaluate is the error.
    pub fn need(&mut self) -> Result<Need, PipelineError> {
        match self.phase {
            Phase::Awaiting => return Err(usage("absorb the part of the pass it asked for first")),
            Phase::Finished => return Err(usage("it is finished")),
            Phase::Ready => {}
        }
        match self.events.recv() {
            Ok(Event::Pass(task)) => {
                self.phase = Phase::Awaiting;
                self.passes += 1;
                Ok(Need::Pass(task))
            }
            Ok(Event::Finished(outcome)) => {
                self.finish();
                outcome.map(Need::Done)
            }
            Err(_) => {
                self.finish();
                Err(usage("its solver stopped without an answer"))
            }
        }
    }

    /// The merged part of the pass [`need`](Self::need) asked for.
    pub fn absorb(&mut self, part: Part) -> Result<(), PipelineError> {
        if self.phase != Phase::Awaiting {
            return Err(usage("no pass is waiting for a part"));
        }
        self.phase = Phase::Ready;
        let sent = self.parts.as_ref().is_some_and(|p| p.send(part).is_ok());
        if sent {
            Ok(())
        } else {
            Err(usage("its solver stopped without an answer"))
        }
    }

    /// Passes handed out so far.
    pub fn passes(&self) -> usize {
        self.passes
    }

    fn finish(&mut self) {
        self.phase = Phase::Finished;
        self.parts = None;
        if let Some(w) = self.worker.take() {
            // A panic on the worker was already seen as a closed channel.
            let _ = w.join();
        }
    }
}

impl Drop for CalibrationJob {
    /// An abandoned job: closing the parts channel ends the worker's pass with an error,
    /// which ends its scheme.
    fn drop(&mut self) {
        self.finish();
    }
}

/// The worker's linearization: each pass goes out as a task, its merged part comes back.
struct Link {
    params: Vec<Parameter>,
    robust: RobustState,
    /// Images of the flagged/excluded rows (ordering them as the grouped pass does).
    images: HashMap<u64, u64>,
    grouped: bool,
    tasks: Sender<Event>,
    parts: Receiver<Part>,
}

impl Link {
    fn new(
        prepared: &Prepared,
        tasks: Sender<Event>,
        parts: Receiver<Part>,
    ) -> Result<Self, PipelineError> {
        let (problem, _) = problem_for(prepared.start.as_ref(), &prepared.cfg)?;
        Ok(Self {
            params: problem.parameters_owned(),
            robust: RobustState::new(prepared.cfg.robust),
            images: HashMap::new(),
            grouped: prepared.cfg.attitude_sigma_arcsec.is_some(),
            tasks,
            parts,
        })
    }

    fn pass(&mut self, op: Op) -> Result<Part, EstimationError> {
        let gone = || EstimationError::InvalidInput("the calibration job was abandoned".into());
        let task = Task::new(op, &self.robust);
        self.tasks.send(Event::Pass(task)).map_err(|_| gone())?;
        let part = self.parts.recv().map_err(|_| gone())?;
        self.images.extend(part.images.iter().copied());
        Ok(part)
    }

    fn order(&self, labels: &mut [(u64, f64)]) {
        if self.grouped {
            labels.sort_by_key(|&(l, _)| (self.images.get(&l).copied().unwrap_or(0), l));
        } else {
            labels.sort_by_key(|&(l, _)| l);
        }
    }
}

impl Linearization for Link {
    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn normals(&mut self, x: &[f64], free: &[usize]) -> Result<NormalEquations, EstimationError> {
        let part = self.pass(Op::Normals {
            x: x.to_vec(),
            free: free.to_vec(),
        })?;
        note_excluded(&mut self.robust, &part);
        part.normals
            .ok_or_else(|| EstimationError::InvalidInput("a pass over no rows".into()))
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EstimationError> {
        let part = self.pass(Op::Cost { x: x.to_vec() })?;
        note_excluded(&mut self.robust, &part);
        Ok(part.cost)
    }

    fn accept(&mut self, x: &[f64]) -> Result<(), EstimationError> {
        if !self.robust.is_active() {
            return Ok(());
        }
        let part = self.pass(Op::Accept { x: x.to_vec() })?;
        absorb_scale(&mut self.robust, &part);
        Ok(())
    }

    fn flagged(&self) -> Vec<(u64, f64)> {
        let mut f = self.robust.flagged();
        self.order(&mut f);
        f
    }

    fn excluded(&self) -> Vec<u64> {
        let mut e: Vec<(u64, f64)> = self
            .robust
            .excluded()
            .into_iter()
            .map(|l| (l, 0.0))
            .collect();
        self.order(&mut e);
        e.into_iter().map(|(l, _)| l).collect()
    }
}

/// The worker: the scheme, then the attitude recovery and the screening at the solution,
/// as [`crate::calibrate_resumable_threads`] runs them over a local source.
fn drive(
    prepared: &Prepared,
    input: JobInput,
    mut link: Link,
) -> Result<Box<JobOutcome>, PipelineError> {
    let start = prepared.start.as_ref();
    let (problem, _) = problem_for(start, &prepared.cfg)?;
    let x0 = problem.full_start(CalibrationProblem::start(&prepared.mounting0, start), None);
    let summary = solve_scheme(&mut link, &x0, &prepared.cfg, None, &mut |_| Ok(()))?;
    let attitudes = if input.attitudes {
        // Scaled as the last stage's covariance is (the pipeline's --attitude-out).
        let variance_factor = summary
            .stages
            .last()
            .and_then(|(_, s)| s.diagnostics.as_ref())
            .map_or(1.0, |d| d.variance_factor);
        let op = Op::Attitudes {
            x: summary.x.clone(),
            variance_factor,
        };
        let mut rows = link.pass(op)?.attitudes;
        // Parts come back in any order; the file lists images by id.
        rows.sort_by_key(|r| r.image);
        Some(rows.iter().map(|r| r.correction()).collect())
    } else {
        None
    };
    let screening = if prepared.cfg.screen {
        Some(screen(&mut link, &summary.x)?)
    } else {
        None
    };
    let run = finish_run(start, &problem, &prepared.cfg, summary, screening)?;
    let info = InputInfo {
        obs_file: input.origin.clone(),
        rows: input.rows,
        images: input.images,
        skipped_rows: input.skipped.count,
        skipped: input
            .skipped
            .listed
            .iter()
            .take(SKIPPED_ROWS_IN_JSON)
            .cloned()
            .collect(),
    };
    let calibration = prepared.finish(&run, info);
    Ok(Box::new(JobOutcome {
        calibration,
        run,
        attitudes,
        skipped: input.skipped,
    }))
}

/// The screening's two passes at the solution `x`: the robust scale of the merged
/// histogram, then the rows beyond [`SCREEN_K`] of it (docs/spec.md §11.2).
fn screen(link: &mut Link, x: &[f64]) -> Result<Screening, EstimationError> {
    let part = link.pass(Op::ScreenScale { x: x.to_vec() })?;
    let mut state = screen_scale_state(SCREEN_K);
    if let Some(p) = &part.robust {
        state.merge(p);
    }
    let sigma = screen_scale(state);
    let part = link.pass(Op::ScreenCount {
        x: x.to_vec(),
        sigma,
    })?;
    part.screening
        .ok_or_else(|| EstimationError::InvalidInput("a screening pass over no rows".into()))
}
