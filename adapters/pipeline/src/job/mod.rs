//! The calibration as a job that others fold (docs/distributed.md): [`pass`] is what crosses
//! between the job and the folders (tasks out, mergeable parts back), [`fold`] folds one
//! part's rows for a task, [`driver`] is the pull-based job that runs the scheme on merged
//! parts, and [`accumulator`] is one pass of one Gauss-Newton stage as a value (for engines
//! that keep the loop themselves). None of them does I/O; [`run_in_parts`] is the loop a
//! Rust embedder with its data in memory writes.

pub mod accumulator;
pub mod driver;
pub mod fold;
pub mod pass;

pub use accumulator::PassAccumulator;
pub use driver::{merge_skipped, CalibrationJob, JobInput, JobOutcome, Need};
pub use fold::{JobSpec, PartFolder};
pub use pass::{absorb_scale, note_excluded, AttitudeRow, Op, Part, Task};

use navcal_models::Observation;

use crate::PipelineError;

/// The job of `spec` over data held as `parts` (each made [`PartFolder::ready`] by this
/// call), every pass folded part by part and merged in order: the reference loop of a
/// front end, and what a map-reduce over the same parts computes. Returns the outcome and
/// the number of passes over the data.
pub fn run_in_parts(
    spec: JobSpec,
    mut parts: Vec<Vec<Observation>>,
    input: JobInput,
) -> Result<(JobOutcome, usize), PipelineError> {
    let folder = PartFolder::new(spec)?;
    for p in &mut parts {
        folder.ready(p)?;
    }
    let (_, prepared) = folder.spec().prepare()?;
    let mut job = CalibrationJob::start(prepared, input)?;
    loop {
        match job.need()? {
            Need::Pass(task) => {
                let mut merged = Part::default();
                for p in &parts {
                    merged.merge(folder.fold(task.clone(), p)?)?;
                }
                job.absorb(merged)?;
            }
            Need::Done(outcome) => return Ok((*outcome, job.passes())),
        }
    }
}
