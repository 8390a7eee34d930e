//! What a calibration is judged against: the true camera and mounting, the check stars,
//! and the first-`n`-images slices of the accuracy curves (docs/spec.md §6). Shared by the
//! experiments, the studies and the comparison.

use navcal_models::camera::CameraModel;
use navcal_models::dependence::Conditions;
use navcal_models::frames::Mounting;
use navcal_models::Observation;
use navcal_pipeline::CalibrationRun;
use navcal_sim::evaluate::{
    check_star_errors, check_stars, focal_plane_map, CheckStats, FocalPlaneMap,
};

/// The truth could not be compared with a calibration (a model that fails to evaluate).
#[derive(Debug, thiserror::Error)]
#[error("evaluation failed: {0}")]
pub struct EvaluationError(pub String);

/// The observations of the first `n` images (rows of one image are contiguous).
pub fn first_images(obs: &[Observation], n: usize) -> &[Observation] {
    let mut seen = 0usize;
    let mut last: Option<u64> = None;
    for (i, o) in obs.iter().enumerate() {
        if last != Some(o.image) {
            if seen == n {
                return &obs[..i];
            }
            seen += 1;
            last = Some(o.image);
        }
    }
    obs
}

/// Truth a calibration is judged against.
pub struct Judge<'a> {
    pub camera: &'a dyn CameraModel,
    pub mounting: Mounting,
    pub check: &'a [Observation],
    pub ifov_rad: f64,
}

impl Judge<'_> {
    pub fn evaluate(
        &self,
        run: &CalibrationRun,
    ) -> Result<(FocalPlaneMap, CheckStats), EvaluationError> {
        let map = focal_plane_map(
            run.internal.as_ref(),
            &run.mounting,
            self.camera,
            &self.mounting,
            self.ifov_rad,
            8,
        )
        .map_err(|e| EvaluationError(e.to_string()))?;
        let check = if run.dependence.is_empty() {
            check_stars(run.internal.as_ref(), &run.mounting, self.check)
                .map_err(|e| EvaluationError(e.to_string()))?
        } else {
            self.check_at_conditions(run).map_err(EvaluationError)?
        };
        Ok((map, check))
    }

    /// The check stars of a run with a dependence, each run of rows with the same `t` and
    /// `temp_c` against the model at those conditions (the check images were taken there;
    /// the map compares the constants at the reference conditions).
    fn check_at_conditions(&self, run: &CalibrationRun) -> Result<CheckStats, String> {
        if self.check.is_empty() {
            return Err(navcal_sim::evaluate::EvalError::NoCheckStars.to_string());
        }
        let mut errors = Vec::with_capacity(self.check.len());
        let mut rest = self.check;
        while let Some(first) = rest.first() {
            let same = rest
                .iter()
                .take_while(|o| o.t == first.t && o.temp_c == first.temp_c)
                .count();
            let at = Conditions {
                t: first.t,
                temp_c: first.temp_c,
            };
            let (m, cam) = run
                .at(at)
                .map_err(|e| format!("check star line {}: {e}", first.line))?;
            errors.extend(check_star_errors(cam.as_ref(), &m, &rest[..same]));
            rest = &rest[same..];
        }
        Ok(CheckStats::from_errors(&errors))
    }
}
