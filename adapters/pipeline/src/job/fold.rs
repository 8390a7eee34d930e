//! A calibration as every part of its data needs it ([`JobSpec`]: the options, the camera
//! file's text, an earlier calibration to start from, sent to the folders once) and the fold
//! of one part's rows for a [`Task`] ([`PartFolder::fold`]): the models' linearization with
//! the robust loss, the per-image attitude term and the dependences of docs/spec.md §15, the
//! pass the single-process run makes over all rows, here over some of them.

use std::collections::HashSet;
use std::path::Path;

use serde::{Deserialize, Serialize};

use navcal_estimator::{
    screen_count, screen_scale_part, EstimationError, Linearization, RobustLoss, SliceSource,
};
use navcal_io::calib_file::Calibration;
use navcal_io::camera_file::CameraFile;
use navcal_io::observations::skipped::BadRows;
use navcal_models::problems::CalibrationLinearization;
use navcal_models::Observation;

use super::pass::{AttitudeRow, Op, Part, Task};
use crate::request::{CalibrationRequest, Prepared};
use crate::{check_conditions, check_row_sigmas, problem_for, PipelineError};
use crate::{SCREEN_K, SCREEN_WORST};

/// What a calibration is, as every part needs it. Serialised, it is what a distributed
/// front end broadcasts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobSpec {
    /// The calibration options (the one schema); its `threads` is not used: each part is
    /// folded by one task.
    pub request: CalibrationRequest,
    /// `--skip-bad-rows`: a bad row is skipped (and counted by the job's scan).
    #[serde(default)]
    pub skip_bad_rows: bool,
    pub camera_toml: String,
    /// The camera file's name in messages.
    pub camera_origin: String,
    /// An earlier calibration's JSON to start from (`--from`).
    pub from_json: Option<String>,
}

/// The origin an earlier calibration given as text is named by in messages.
const FROM_ORIGIN: &str = "<calibration>";

impl JobSpec {
    /// The camera file and the prepared request (on one thread: see [`JobSpec::request`]).
    pub fn prepare(&self) -> Result<(CameraFile, Prepared), PipelineError> {
        let camera = CameraFile::parse(&self.camera_toml, &self.camera_origin)?;
        let from = match &self.from_json {
            Some(text) => Some(Calibration::parse(text, FROM_ORIGIN)?),
            None => None,
        };
        let prepared = self
            .request()
            .prepare(&camera, from.as_ref().map(|c| (Path::new(FROM_ORIGIN), c)))?;
        Ok((camera, prepared))
    }

    /// The request with one thread: a part is folded by one task.
    pub fn request(&self) -> CalibrationRequest {
        CalibrationRequest {
            threads: 1,
            ..self.request.clone()
        }
    }

    /// How a part's reader treats a bad row.
    pub fn bad_rows(&self) -> BadRows {
        if self.skip_bad_rows {
            BadRows::Skip
        } else {
            BadRows::Fail
        }
    }
}

/// Folds parts of a calibration's data: the spec, its camera file and prepared request.
#[derive(Debug)]
pub struct PartFolder {
    spec: JobSpec,
    camera: CameraFile,
    prepared: Prepared,
}

impl PartFolder {
    pub fn new(spec: JobSpec) -> Result<Self, PipelineError> {
        let (camera, prepared) = spec.prepare()?;
        Ok(Self {
            spec,
            camera,
            prepared,
        })
    }

    pub fn spec(&self) -> &JobSpec {
        &self.spec
    }

    pub fn camera(&self) -> &CameraFile {
        &self.camera
    }

    pub fn prepared(&self) -> &Prepared {
        &self.prepared
    }

    /// A part's validated rows made ready to fold: each row's σ checked when they weight
    /// it, and grouped by image under the attitude term, whose elimination takes each
    /// image's rows together (a stable sort keeps them in their given order, as the
    /// single-process grouping does).
    pub fn ready(&self, obs: &mut [Observation]) -> Result<(), PipelineError> {
        let request = &self.spec.request;
        if request.centroid_sigma_from_file {
            check_row_sigmas(
                &mut SliceSource::new(obs),
                request.centroid_sigma_px.is_some(),
            )?;
        }
        if request.attitude_sigma_arcsec.is_some() {
            obs.sort_by_key(|o| o.image);
        }
        Ok(())
    }

    /// Runs `task` on a part's rows (made [`ready`](Self::ready)): the part of the pass.
    /// With a dependence, every row must have the conditions it needs (the check the
    /// single-process run makes before solving, here made on each part).
    pub fn fold(&self, task: Task, obs: &[Observation]) -> Result<Part, PipelineError> {
        let cfg = &self.prepared.cfg;
        let (problem, local) = problem_for(self.prepared.start.as_ref(), cfg)?;
        if problem.has_dependence() {
            check_conditions(&mut SliceSource::new(obs), &problem)?;
        }
        let mut part = Part::default();
        let mut lin =
            CalibrationLinearization::new(&problem, SliceSource::new(obs)).with_robust(cfg.robust);
        if let Some(l) = &local {
            lin = lin.with_local(l);
        }
        lin.set_robust_state(task.robust);
        let fold = |part: &mut Part, lin: &mut CalibrationLinearization<'_, _>| {
            match task.op {
                Op::Normals { x, free } => part.normals = Some(lin.normals(&x, &free)?),
                Op::Cost { x } => part.cost = lin.cost(&x)?,
                Op::Accept { x } => lin.accept(&x)?,
                Op::ScreenScale { x } => {
                    let mut rows = SliceSource::new(obs);
                    part.robust = Some(screen_scale_part(&problem, &mut rows, &x, SCREEN_K)?)
                }
                Op::ScreenCount { x, sigma } => {
                    let mut rows = SliceSource::new(obs);
                    part.screening = Some(screen_count(
                        &problem,
                        &mut rows,
                        &x,
                        sigma,
                        SCREEN_K,
                        SCREEN_WORST,
                    )?)
                }
                Op::Attitudes { x, variance_factor } => {
                    let Some(l) = &local else {
                        return Err(EstimationError::InvalidInput(
                            "attitude corrections need the per-image attitude term".into(),
                        ));
                    };
                    let rows = &mut part.attitudes;
                    lin.recover_locals(&x, &[], &[], variance_factor, &mut |e| {
                        rows.push(AttitudeRow::of(&l.correction(&e)));
                        Ok(())
                    })?;
                }
            }
            Ok(())
        };
        fold(&mut part, &mut lin).map_err(crate::unevaluable)?;
        if part.robust.is_none() && cfg.robust != RobustLoss::None {
            let state = lin.robust_state().clone();
            let named: HashSet<u64> = state
                .flagged()
                .iter()
                .map(|f| f.0)
                .chain(state.excluded())
                .collect();
            part.images = obs
                .iter()
                .filter(|o| named.contains(&o.line))
                .map(|o| (o.line, o.image))
                .collect();
            part.robust = Some(state);
        }
        Ok(part)
    }
}
