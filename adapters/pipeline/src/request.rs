//! A calibration asked for by the names and values of the `calibrate` flags (docs/spec.md §9):
//! the checks on their values and combinations, the model chosen by (name, degree), the
//! starting camera (camera file, or an earlier calibration), the model kind's default-fixed
//! parameters merged with `--fix`/`--free`, the scheme, solver and robust loss by name, the
//! too-few-rows check, the run and its calibration file with the verdict. `navcal calibrate`
//! and the Python package both call it, so they calibrate the same way.

use std::path::Path;

use serde::{Deserialize, Serialize};

use navcal_estimator::{EstimationError, Mask, ObservationSource, Parameter, SchemeState};
use navcal_io::calib_file::{Calibration, InputInfo};
use navcal_io::camera_file::CameraFile;
use navcal_models::camera::{registry, CameraModel};
use navcal_models::frames::Mounting;
use navcal_models::problems::CalibrationProblem;
use navcal_models::{schemes, Observation};

use crate::{
    calibrate_resumable_threads, robust_by_name, solver_by_name, starting_camera, to_calibration,
    AttitudeSink, CalibrateConfig, CalibrationRun, ModelChoice, PipelineError,
};

/// The most fold threads a request may ask for: each holds its own partial sums, and a
/// count far past the machine's cores is a typo that would only cost memory and time.
pub const MAX_THREADS: usize = 1024;

/// The range of `--robust-k`, in robust standard deviations (Huber's usual 1.345, Cauchy's
/// 2.385 and a 3–5σ clip inside it).
pub const ROBUST_K_RANGE: (f64, f64) = (0.5, 50.0);

/// `--degree` when a model that takes one is given none.
pub const DEFAULT_DEGREE: u32 = 3;

/// `--robust-k` when `--robust` is given without it.
pub const DEFAULT_ROBUST_K: f64 = 5.0;

/// The calibration options, the one definition every front end reads (issue 23 move 1):
/// `navcal calibrate` flattens it into its flags (clap, the names, defaults and help texts of
/// docs/spec.md §9), the Python package and Spark's broadcast job deserialise it from their
/// keyword arguments (serde: the field names are the keywords, an unknown one is an error
/// listing the valid ones, an omitted one takes the flag's default). Adding an option is one
/// field here plus its documentation; `tests/request_schema.rs` checks every front end sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationRequest {
    /// stepwise | joint | internal-only | external-only | stepwise-xN (the stepwise stages
    /// alternated N times)
    #[arg(long, default_value = "stepwise")]
    pub scheme: String,
    #[arg(long, default_value = "polynomial", help = model_help(), value_parser = model_name)]
    pub model: String,
    #[arg(long, help = degree_help(), allow_negative_numbers = true, value_parser = degree_parser())]
    pub degree: Option<u32>,
    /// gauss-newton | lm (also argmin-gauss-newton | argmin-lm)
    #[arg(long, default_value = "gauss-newton")]
    pub solver: String,
    /// Centroid noise σ per axis, px (sets the weights).
    #[arg(long, allow_negative_numbers = true)]
    pub centroid_sigma_px: Option<f64>,
    /// Weight each row by its own centroid σ, the observation file's `sigma_s, sigma_l`
    /// columns (px, as `navcal identify` writes them); rows without them by
    /// --centroid-sigma-px, which without it is an error naming the first such line.
    #[arg(long)]
    pub centroid_sigma_from_file: bool,
    /// Attitude error σ per axis, arcsec: one nuisance rotation per image, eliminated image by
    /// image (rows of an image that are not together are grouped through the scratch file
    /// first; with --no-spill that is an error, docs/spec.md §8.1).
    #[arg(long, allow_negative_numbers = true)]
    pub attitude_sigma_arcsec: Option<f64>,
    /// none | huber | cauchy | clip
    #[arg(long, default_value = "none")]
    pub robust: String,
    /// Robust threshold in robust standard deviations (default 5; needs --robust).
    #[arg(long, allow_negative_numbers = true)]
    pub robust_k: Option<f64>,
    /// Parameters to hold at their start values in every stage, comma-separated, by the
    /// names the JSON and the diagnostics use (e.g. `scale,k1` or `y0`).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub fix: Vec<String>,
    /// Parameters to free in the internal (or joint) stage besides the model's default set,
    /// comma-separated (e.g. `p1,p2` for the strict model's tangential terms).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub free: Vec<String>,
    /// Threads that fold each pass (0: one per core). 1 gives the sequential fold; more
    /// agree with it to rounding (≤ 1e-9 relative: the sums' rounding amplified by the
    /// condition number) and are reproducible for a given count.
    #[arg(long, default_value_t = 0, value_parser = clap::builder::RangedI64ValueParser::<usize>::new().range(0..=MAX_THREADS as i64))]
    pub threads: usize,
    /// The solver's iteration cap per stage (at least 1; default: the solver's own, 50 for
    /// gauss-newton, 100 for lm).
    #[arg(long, value_name = "N", value_parser = clap::builder::RangedI64ValueParser::<usize>::new().range(1..))]
    pub max_iterations: Option<usize>,
}

impl Default for CalibrationRequest {
    /// The flags' defaults (stepwise, cubic polynomial, Gauss-Newton, unit weights), read from
    /// the clap declaration above, so a default is written once for the CLI, for serde's
    /// omitted keys (Python, Spark) and for Rust callers alike.
    fn default() -> Self {
        navcal_io::options::declared_defaults()
    }
}

pub use navcal_io::options::OptionDoc;

impl CalibrationRequest {
    /// The options, in declaration order: what Python's signatures, docstrings and `.pyi`
    /// stubs are checked against (python/tests), and what `--help` shows.
    pub fn options() -> Vec<OptionDoc> {
        navcal_io::options::option_docs(&Self::default())
    }
}

/// `--model`'s help: the registered camera model kinds.
fn model_help() -> String {
    let kinds: Vec<String> = registry::kinds()
        .iter()
        .map(|k| format!("{} ({})", k.name, k.about))
        .collect();
    format!("Camera model to estimate: {}", kinds.join("; "))
}

/// `--degree`'s help: the kinds that take a degree and their ranges.
fn degree_help() -> String {
    let ranges: Vec<String> = registry::kinds()
        .iter()
        .filter_map(|k| {
            let r = k.degrees.as_ref()?;
            Some(format!("{} {}-{}", k.name, r.start(), r.end()))
        })
        .collect();
    format!(
        "Total degree, for models that take one ({}; default {DEFAULT_DEGREE}); an error with the others",
        ranges.join(", ")
    )
}

/// `--degree`'s parser: a whole number within the degrees of some registered kind (1..=5),
/// so `--degree -1` or `--degree 9` is refused naming that range before any file is read;
/// which degrees the chosen model takes is checked with the model.
pub fn degree_parser() -> clap::builder::RangedI64ValueParser<u32> {
    let (lo, hi) = degree_range();
    clap::builder::RangedI64ValueParser::new().range(i64::from(lo)..=i64::from(hi))
}

/// The degrees some registered kind takes, `(lowest, highest)`.
fn degree_range() -> (u32, u32) {
    let ranges: Vec<_> = registry::kinds()
        .iter()
        .filter_map(|k| k.degrees.clone())
        .collect();
    let lo = ranges.iter().map(|r| *r.start()).min().unwrap_or(0);
    let hi = ranges.iter().map(|r| *r.end()).max().unwrap_or(u32::MAX);
    (lo, hi)
}

/// `--model`'s parser: a registered kind name.
fn model_name(s: &str) -> Result<String, String> {
    registry::kind(s)
        .map(|k| k.name.to_string())
        .map_err(|e| e.to_string())
}

impl CalibrationRequest {
    /// The request of a JSON object of options (the Python keyword arguments, a broadcast
    /// job): an unknown key is an error that lists the valid ones.
    pub fn from_json(text: &str) -> Result<Self, PipelineError> {
        serde_json::from_str(text).map_err(|e| config(format!("calibration options: {e}")))
    }
}

fn config(msg: String) -> PipelineError {
    PipelineError::Config(msg)
}

impl CalibrationRequest {
    /// The degree and robust threshold the request runs with, after the checks of
    /// docs/spec.md §9: a value out of range or a flag the others make meaningless is an
    /// error, never silently ignored.
    pub fn checked(&self) -> Result<(u32, f64), PipelineError> {
        let positive = |flag: &str, v: Option<f64>, unit: &str| match v {
            Some(x) if !(x.is_finite() && x > 0.0) => Err(config(format!(
                "{flag} {x}: must be a positive number of {unit}"
            ))),
            _ => Ok(()),
        };
        positive("--centroid-sigma-px", self.centroid_sigma_px, "pixels")?;
        positive(
            "--attitude-sigma-arcsec",
            self.attitude_sigma_arcsec,
            "arcseconds",
        )?;
        // A cut far below the robust scale down-weights almost every row (the solve then
        // sees no data and would blame the parameters), far above it is no robust loss.
        if let Some(k) = self
            .robust_k
            .filter(|k| !(ROBUST_K_RANGE.0..=ROBUST_K_RANGE.1).contains(k))
        {
            return Err(config(format!(
                "--robust-k {k}: must be from {} to {} robust standard deviations (below {} almost every row is down-weighted as an outlier)",
                ROBUST_K_RANGE.0, ROBUST_K_RANGE.1, ROBUST_K_RANGE.0
            )));
        }
        if self.threads > MAX_THREADS {
            return Err(config(format!(
                "--threads {}: must be a whole number from 0 to {MAX_THREADS} (0: one per core)",
                self.threads
            )));
        }
        if self.max_iterations == Some(0) {
            return Err(config(
                "--max-iterations 0 (max_iterations=0): the iteration cap must be at least 1"
                    .into(),
            ));
        }
        if self.robust_k.is_some() && self.robust == "none" {
            return Err(config("--robust-k has no effect without a robust loss: add --robust huber|cauchy|clip, or drop --robust-k".into()));
        }
        // The parser's range check, for requests that did not come through it (Python,
        // Spark), in the CLI's words.
        let (lo, hi) = degree_range();
        if let Some(d) = self.degree.filter(|d| !(lo..=hi).contains(d)) {
            return Err(config(format!(
                "--degree {d}: must be a whole number from {lo} to {hi}"
            )));
        }
        let kind = registry::kind(&self.model)?;
        if let (Some(d), None) = (self.degree, &kind.degrees) {
            return Err(config(format!(
                "--degree {d}: model `{}` has no degree (models with one: {})",
                kind.name,
                registry::kinds()
                    .iter()
                    .filter(|k| k.degrees.is_some())
                    .map(|k| k.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        Ok((
            self.degree.unwrap_or(DEFAULT_DEGREE),
            self.robust_k.unwrap_or(DEFAULT_ROBUST_K),
        ))
    }

    /// Everything the run needs before the observations: the checked flags, the starting
    /// camera from `camera` or from the earlier calibration `from` (its origin names it in
    /// errors), the stages with their free sets, solver and robust loss.
    pub fn prepare(
        &self,
        camera: &CameraFile,
        from: Option<(&Path, &Calibration)>,
    ) -> Result<Prepared, PipelineError> {
        let (degree, robust_k) = self.checked()?;
        let mut scheme = schemes::by_name(&self.scheme).map_err(|e| config(e.to_string()))?;
        scheme.name = self.scheme.clone();
        let model = ModelChoice::from_cli(&self.model, degree)
            .map_err(|e| config(format!("--model {} --degree {degree}: {e}", self.model)))?;
        let (mounting0, internal0) = match from {
            Some((p, c)) => {
                if c.internal.detector() != &camera.detector {
                    return Err(config(format!(
                        "{}: its detector ({}) differs from the camera file's ({})",
                        p.display(),
                        c.internal.detector(),
                        camera.detector
                    )));
                }
                (c.mounting(), c.internal.clone())
            }
            None => (camera.mounting, camera.internal.clone()),
        };
        let start = starting_camera(internal0.as_ref(), model)
            .map_err(|e| config(format!("building the starting internal model: {e}")))?;
        // The coefficients of the camera's dependences are parameters too (`--fix f.temp1`).
        let params = CalibrationProblem::new(start.as_ref(), 1.0)
            .with_dependence(&camera.dependence)
            .map_err(|e| {
                // A dependence names a parameter of the model being calibrated, which is the
                // one of --model, not necessarily the camera file's.
                config(format!(
                    "the camera file's [dependence]: {e}; its names are parameters of the \
                     model calibrated (--model {}): choose the model whose parameter it names \
                     (e.g. --model strict for `f`)",
                    model.kind().name
                ))
            })?
            .parameters_owned();
        if let Some(both) = self.fix.iter().find(|n| self.free.contains(n)) {
            return Err(config(format!("--fix and --free both name `{both}`")));
        }
        let fixed: Vec<String> = model
            .kind()
            .default_fixed
            .iter()
            .map(|n| n.to_string())
            .filter(|n| !self.free.contains(n))
            .chain(self.fix.iter().cloned())
            .collect();
        let scheme_name = scheme.name.clone();
        let mut scheme = schemes::with_fixed_and_freed(scheme, &params, &fixed, &self.free)
            .map_err(|e| config(format!("--fix/--free: {e}")))?;
        // The JSON's `scheme` stays the `--scheme` name; the free sets are in each stage.
        scheme.name = scheme_name;
        let cfg = CalibrateConfig {
            scheme,
            model,
            solver: match self.max_iterations {
                Some(n) => with_max_iterations(solver_by_name(&self.solver)?, n)?,
                None => solver_by_name(&self.solver)?,
            },
            centroid_sigma_px: self.centroid_sigma_px,
            centroid_sigma_from_file: self.centroid_sigma_from_file,
            attitude_sigma_arcsec: self.attitude_sigma_arcsec,
            robust: robust_by_name(&self.robust, robust_k)?,
            screen: true,
            dependence: camera.dependence.clone(),
        };
        Ok(Prepared {
            cfg,
            mounting0,
            start,
            params,
            degree,
            robust_k,
            threads: self.threads,
        })
    }
}

/// `solver` with its iteration cap set to `n`. Every solver's config names its cap
/// `max_iterations`; the config is changed through its serialised form (the solvers are
/// typetag objects), so a new solver needs nothing here.
fn with_max_iterations(
    solver: Box<dyn navcal_estimator::Solver>,
    n: usize,
) -> Result<Box<dyn navcal_estimator::Solver>, PipelineError> {
    if n == 0 {
        return Err(config("max_iterations must be at least 1".into()));
    }
    let mut v = serde_json::to_value(&solver).map_err(|e| config(format!("solver config: {e}")))?;
    fn set(v: &mut serde_json::Value, n: usize) -> bool {
        match v {
            serde_json::Value::Object(m) => {
                if let Some(slot) = m.get_mut("max_iterations") {
                    *slot = n.into();
                    return true;
                }
                m.values_mut().any(|c| set(c, n))
            }
            _ => false,
        }
    }
    if !set(&mut v, n) {
        return Err(config(format!(
            "solver `{}` has no iteration cap to set",
            solver.name()
        )));
    }
    serde_json::from_value(v).map_err(|e| config(format!("solver config: {e}")))
}

/// A checked request with its starting point: what [`Prepared::run`] solves from.
/// An attitude prior this loose (a minute of arc or more; an ADCS is good to a few
/// arcseconds, docs/images.md uses 3600″ for images without one) leaves each image's
/// attitude in effect free, and with it every [`ROTATION_TWINS`] parameter unmeasured.
pub const LOOSE_ATTITUDE_ARCSEC: f64 = 60.0;

/// Internal parameters that are, to first order, a rotation of the camera: the principal
/// point `x0, y0` shifts every star like a rotation about the camera's x and y axes, `kappa`
/// (the strict model's detector rotation) is one about its boresight.
pub const ROTATION_TWINS: &[&str] = &["x0", "y0", "kappa"];

#[derive(Debug)]
pub struct Prepared {
    pub cfg: CalibrateConfig,
    pub mounting0: Mounting,
    /// The starting internal model, of the kind to estimate.
    pub start: Box<dyn CameraModel>,
    /// The parameters of the problem, mounting angles first.
    pub params: Vec<Parameter>,
    pub degree: u32,
    pub robust_k: f64,
    pub threads: usize,
}

impl Prepared {
    /// The most parameters any stage frees.
    pub fn max_free(&self) -> usize {
        self.cfg
            .scheme
            .stages
            .iter()
            .map(|st| {
                Mask::from_selectors(&self.params, &st.free)
                    .map(|m| m.n_free())
                    .unwrap_or(0)
            })
            .max()
            .unwrap_or(0)
    }

    /// What a person should know before trusting the solve, one sentence each: too little
    /// redundancy (fewer than two residuals per free parameter: the fit follows the noise
    /// and its formal σ's are optimistic), and internal parameters that move every star like
    /// a small rotation of its image ([`ROTATION_TWINS`]) left free beside a per-image
    /// attitude term whose prior is loose ([`LOOSE_ATTITUDE_ARCSEC`]): nothing measures them.
    pub fn warnings(&self, origin: &str, rows: u64) -> Vec<String> {
        let mut out = Vec::new();
        let free = self.max_free();
        let residuals = 2 * rows as usize;
        if residuals < 2 * free {
            out.push(format!(
                "{origin}: {rows} rows give {residuals} residuals for {free} free parameters \
(redundancy {}): the solution can follow the noise and its formal σ's are optimistic; use \
fewer parameters (a lower --degree, --fix) or more images",
                residuals.saturating_sub(free)
            ));
        }
        if let Some(sigma) = self
            .cfg
            .attitude_sigma_arcsec
            .filter(|&s| s >= LOOSE_ATTITUDE_ARCSEC)
        {
            let twins: Vec<&str> = ROTATION_TWINS
                .iter()
                .copied()
                .filter(|name| self.is_free(name))
                .collect();
            if !twins.is_empty() {
                let (verb, pronoun) = if twins.len() == 1 {
                    ("moves", "it is")
                } else {
                    ("move", "they are")
                };
                out.push(format!(
                    "{} {verb} every star like a small rotation of its image, which the per-image \
attitude term also estimates, and its prior ({sigma}″ per image) leaves the attitudes in effect \
free: {pronoun} hardly measured; hold {} (--fix {}), as φ and ω are held by default",
                    twins.join(", "),
                    if twins.len() == 1 { "it" } else { "them" },
                    twins.join(",")
                ));
            }
        }
        out
    }

    /// Whether some stage frees the parameter `name`.
    fn is_free(&self, name: &str) -> bool {
        let Some(i) = self.params.iter().position(|p| p.name == name) else {
            return false;
        };
        self.cfg
            .scheme
            .stages
            .iter()
            .any(|st| Mask::from_selectors(&self.params, &st.free).is_ok_and(|m| m.is_free(i)))
    }

    /// The too-few-rows check: `rows` observations of `origin` give two residuals each,
    /// which must outnumber the free parameters of every stage.
    pub fn check_rows(&self, origin: &str, rows: u64) -> Result<(), PipelineError> {
        let free = self.max_free();
        if (rows as usize) * 2 < free + 1 {
            return Err(config(format!(
                "{origin}: too few observations: {rows} rows give {} residuals for {free} free parameters",
                rows * 2
            )));
        }
        Ok(())
    }

    /// Runs the scheme over `source` (resuming from `resume`, saving each state through
    /// `save`; `attitudes` receives the per-image attitude corrections).
    pub fn run<S: ObservationSource<Observation>>(
        &self,
        source: S,
        resume: Option<SchemeState>,
        save: &mut dyn FnMut(&SchemeState) -> Result<(), EstimationError>,
        attitudes: Option<&mut AttitudeSink<'_>>,
    ) -> Result<CalibrationRun, PipelineError> {
        calibrate_resumable_threads(
            &self.mounting0,
            self.start.as_ref(),
            source,
            &self.cfg,
            self.threads,
            resume,
            save,
            attitudes,
        )
    }

    /// The calibration file of a run (with its verdict) from this request.
    pub fn finish(&self, run: &CalibrationRun, input: InputInfo) -> Calibration {
        to_calibration(run, &self.cfg, input)
    }
}

/// The whole calibration in one call: prepare, check the row count, run, and the
/// calibration file. `input` describes the observations for the file (its `rows` is the
/// count the too-few-rows check uses).
pub fn run<S: ObservationSource<Observation>>(
    request: &CalibrationRequest,
    camera: &CameraFile,
    from: Option<(&Path, &Calibration)>,
    source: S,
    input: InputInfo,
) -> Result<(Calibration, CalibrationRun), PipelineError> {
    let prepared = request.prepare(camera, from)?;
    prepared.check_rows(&input.obs_file, input.rows)?;
    let run = prepared.run(source, None, &mut |_| Ok(()), None)?;
    let calib = prepared.finish(&run, input);
    Ok((calib, run))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_is_one_flag_and_one_key() {
        let keys: Vec<String> = match serde_json::to_value(CalibrationRequest::default()) {
            Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
            other => panic!("{other:?}"),
        };
        let mut names: Vec<String> = CalibrationRequest::options()
            .into_iter()
            .map(|o| {
                assert_eq!(o.flag, format!("--{}", o.name.replace('_', "-")));
                assert!(!o.help.is_empty(), "{} has no help", o.name);
                o.name
            })
            .collect();
        names.sort();
        let mut keys = keys;
        keys.sort();
        assert_eq!(names, keys);
    }

    #[test]
    fn omitted_keys_take_the_flags_defaults_and_unknown_ones_are_named() {
        let d = CalibrationRequest::default();
        assert_eq!(d.scheme, "stepwise");
        assert_eq!(d.model, "polynomial");
        assert_eq!(d.solver, "gauss-newton");
        assert_eq!(d.robust, "none");
        assert_eq!((d.threads, d.degree, d.max_iterations), (0, None, None));
        assert_eq!(CalibrationRequest::from_json("{}").unwrap(), d);
        let r = CalibrationRequest::from_json(r#"{"model": "strict", "fix": ["k1"]}"#).unwrap();
        assert_eq!(
            (r.model.as_str(), r.fix.clone()),
            ("strict", vec!["k1".to_string()])
        );
        let e = CalibrationRequest::from_json(r#"{"modle": "strict"}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("modle") && e.contains("scheme") && e.contains("max_iterations"),
            "{e}"
        );
        let round = serde_json::to_string(&r).unwrap();
        assert_eq!(CalibrationRequest::from_json(&round).unwrap(), r);
    }
}
