//! The calibration result JSON of docs/spec.md §8: external angles (degrees, at top level so an
//! outside tool finds them without knowing navcal), the internal model tagged with its
//! kind (`"model": "pinhole" | "strict" | "polynomial"`, typetag) so it reads back into the
//! right model, the scheme and solver used, the options, the input, every stage's solve
//! summary with its diagnostics, the robust-loss flags by file line, and the formal
//! standard deviations.
//!
//! JSON has no NaN or infinity, but diagnostics legitimately contain them (the condition
//! number of a singular matrix is ∞). Every non-finite float is written as the string
//! `"NaN"`, `"Infinity"` or `"-Infinity"` and read back to the same value (`null` reads as
//! NaN), by a serializer/deserializer adapter around serde_json ([`nonfinite`]), so the
//! file is always valid JSON. Floats are written shortest-round-trip and parsed with
//! serde_json's `float_roundtrip`, so a read gives bit-identical values.
//!
//! It also answers the line-of-sight query of docs/spec.md §8 (eq. 13): `u_cam` from the internal
//! model, `Mᵀ u_cam` in the ADCS frame, `A(q)ᵀ Mᵀ u_cam` in the inertial frame.

use std::path::Path;

use nalgebra::Vector3;
use navcal_estimator::{SchemeSummary, SolveSummary};
use navcal_models::dependence::{Conditions, Dependence};
use navcal_models::frames::{Attitude, Mounting};
use navcal_models::problems::CalibrationProblem;
use navcal_models::projection;
use navcal_models::CameraModel;
use serde::{Deserialize, Serialize};

use crate::camera_file::exact_degrees;
use crate::error::{FileError, FileErrorKind};
use crate::kind::{self, FileKind};
use crate::nonfinite;
use crate::observations::skipped::SkippedRow;

/// Value of the `format` field.
pub const CALIBRATION_FORMAT: &str = "navcal-calibration";

/// Current `version`; files of a later version are refused.
pub const CALIBRATION_VERSION: u32 = 1;

/// Mounting angles in degrees, `M = Ry(pitch)·Rx(roll)·Rz(yaw)ᵀ` (docs/spec.md §2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExternalAngles {
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub yaw_deg: f64,
}

impl ExternalAngles {
    /// Degrees chosen so that [`ExternalAngles::mounting`] gives back exactly `m`.
    pub fn from_mounting(m: &Mounting) -> Self {
        Self {
            pitch_deg: exact_degrees(m.pitch),
            roll_deg: exact_degrees(m.roll),
            yaw_deg: exact_degrees(m.yaw),
        }
    }

    pub fn mounting(&self) -> Mounting {
        Mounting::from_degrees(self.pitch_deg, self.roll_deg, self.yaw_deg)
    }
}

/// The weighting and robustness options of the run (docs/spec.md §9 flags).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOptions {
    pub centroid_sigma_px: Option<f64>,
    /// Each row weighted by its own `sigma_s, sigma_l` (`--centroid-sigma-from-file`);
    /// absent in files written before it (false).
    #[serde(default)]
    pub centroid_sigma_from_file: bool,
    pub attitude_sigma_arcsec: Option<f64>,
    /// `none`, `huber`, `cauchy` or `clip`.
    pub robust: String,
    pub robust_k: f64,
}

/// Skipped rows the calibration JSON lists; the rest are only counted.
pub const SKIPPED_ROWS_IN_JSON: usize = 20;

/// Which observations were used.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InputInfo {
    pub obs_file: String,
    pub rows: u64,
    pub images: u64,
    /// Bad rows `--skip-bad-rows` passed over (docs/spec.md §8.4); 0 in files written
    /// before it existed.
    #[serde(default)]
    pub skipped_rows: u64,
    /// The first [`SKIPPED_ROWS_IN_JSON`] of them: line, column and reason.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<SkippedRow>,
}

/// One stage of the scheme (`external`, `internal`, `joint`, ...) and how its solve went.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageReport {
    pub stage: String,
    pub summary: SolveSummary,
}

impl StageReport {
    pub fn new(stage: impl Into<String>, summary: SolveSummary) -> Self {
        Self {
            stage: stage.into(),
            summary,
        }
    }

    /// The reports of every stage of a scheme run, in order.
    pub fn from_scheme(summary: &SchemeSummary) -> Vec<Self> {
        summary
            .stages
            .iter()
            .map(|(name, s)| Self::new(name.clone(), s.clone()))
            .collect()
    }
}

/// An observation a robust loss down-weighted (weight in (0, 1)) or rejected (weight 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlaggedRow {
    /// Line in the observation file (header is line 1).
    pub line: u64,
    pub weight: f64,
    /// Why it was excluded when it is not a large residual (`"not evaluable: …"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The overall verdict of a run (docs/spec.md §10): `converged` when every stage's stopping
/// rule held, `not_converged` when one stopped at its iteration cap (written only with
/// `--allow-unconverged`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// `converged` or `not_converged`.
    pub status: String,
    /// The first stage that did not converge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    /// What it means and what to try.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
}

/// Residual screening at the solution (docs/spec.md §9): rows beyond `k` robust σ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResidualScreen {
    /// Threshold in robust standard deviations.
    pub k: f64,
    /// Rows beyond it, and their fraction of the rows evaluated.
    pub beyond: u64,
    pub fraction: f64,
    /// The worst rows by file line, with their residual in robust σ, largest first.
    pub worst: Vec<(u64, f64)>,
    /// A plain least-squares solve with more than 0.5 % of rows beyond `k`, or any row
    /// beyond `far_k`: the solution has probably absorbed outliers; `--robust cauchy` is the
    /// remedy.
    pub warning: Option<String>,
    /// The threshold no noise reaches (10 robust σ) and the rows beyond it, however few
    /// (0 in files written before it).
    #[serde(default)]
    pub far_k: f64,
    #[serde(default)]
    pub far: u64,
}

/// Formal standard deviation of one estimated parameter (docs/spec.md §8.4). `unit` and
/// `std_dev` are as they always were: degrees for the external angles (and their
/// dependence coefficients), the internal unit (§3.4) for the rest. The explicitly named
/// fields say the same σ in both conventions; they are absent in files written before them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FormalEntry {
    pub name: String,
    /// `deg`, `px`, `mm`, `1`, `px^-2`, ...
    pub unit: String,
    pub std_dev: f64,
    /// The unit of the parameter vector (§3.4: `rad` for every angle), that of
    /// `stages[].summary.x` and `dependence.coefficients[].value`, and σ in it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub internal_unit: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub internal_std_dev: Option<f64>,
    /// The file field that holds the value (`pitch_deg`, `kappa_deg`, `focal_mm`, `ax[3]`,
    /// `pitch_deg.cos1`), its unit and σ in it: what `calibrate` prints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field_unit: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field_std_dev: Option<f64>,
}

/// Formal standard deviations of the final parameters (docs/spec.md §4: formal covariance).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FormalUncertainty {
    pub parameters: Vec<FormalEntry>,
}

/// One estimated coefficient of a dependence (docs/spec.md §15), internal units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoefficientValue {
    /// `base.suffix`: `f.temp1`, `pitch.cos1` (docs/spec.md §3.4 names).
    pub name: String,
    /// Internal unit: `mm/K`, `rad`, `px/s`, ...
    pub unit: String,
    pub value: f64,
    /// Formal σ in `unit`, as `value` (`formal` has it too, external ones in degrees);
    /// absent when no stage freed it and in files written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_dev: Option<f64>,
}

/// The dependences of a calibration's parameters on temperature and time, and their
/// estimated coefficients in the order of the problem's vector (docs/spec.md §15). The
/// `external` angles and `internal` model are the values at the reference conditions (every
/// basis function zero: `T = T₀`, `t = t₀`, Fourier terms aside).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DependenceResult {
    pub terms: Dependence,
    pub coefficients: Vec<CoefficientValue>,
}

/// A calibration result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Calibration {
    /// Always [`CALIBRATION_FORMAT`].
    pub format: String,
    pub version: u32,
    pub external: ExternalAngles,
    /// The calibrated internal model, tagged by kind.
    pub internal: Box<dyn CameraModel>,
    /// `stepwise`, `joint`, `internal-only`, `external-only`.
    pub scheme: String,
    /// The solver configuration as typetag serialised it.
    pub solver: serde_json::Value,
    /// `polynomial`, `strict` or `pinhole` (the `--model` asked for).
    pub model: String,
    pub options: CalibrationOptions,
    pub input: InputInfo,
    pub stages: Vec<StageReport>,
    #[serde(default)]
    pub flagged: Vec<FlaggedRow>,
    #[serde(default)]
    pub formal: Option<FormalUncertainty>,
    /// The overall verdict (absent in files written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verdict: Option<Verdict>,
    /// Residual screening at the solution, when `calibrate` ran it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub screening: Option<ResidualScreen>,
    /// Parameters that depend on temperature and time, with their coefficients (absent:
    /// every parameter is a constant).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dependence: Option<DependenceResult>,
    pub created_by: String,
}

impl Calibration {
    /// `navcal <version>`, for `created_by`.
    pub fn creator() -> String {
        format!("navcal {}", env!("CARGO_PKG_VERSION"))
    }

    /// The mounting in radians.
    pub fn mounting(&self) -> Mounting {
        self.external.mounting()
    }

    /// The mounting and internal model at `at` (docs/spec.md §15): the constants when the
    /// calibration has no dependence; an error names a condition the dependence needs and
    /// `at` lacks, or coefficients that do not fit the terms.
    pub fn at(&self, at: Conditions) -> Result<(Mounting, Box<dyn CameraModel>), String> {
        let Some(dep) = &self.dependence else {
            return Ok((self.mounting(), self.internal.clone()));
        };
        let problem = CalibrationProblem::new(self.internal.as_ref(), 1.0)
            .with_dependence(&dep.terms)
            .map_err(|e| e.to_string())?;
        let names: Vec<String> = problem.parameters_owned()[problem.n_base()..]
            .iter()
            .map(|p| p.name.clone())
            .collect();
        let got: Vec<&str> = dep.coefficients.iter().map(|c| c.name.as_str()).collect();
        if !names.iter().map(String::as_str).eq(got.iter().copied()) {
            return Err(format!(
                "dependence: the coefficients {got:?} are not those of its terms {names:?}"
            ));
        }
        let values: Vec<f64> = dep.coefficients.iter().map(|c| c.value).collect();
        let x = problem.full_start(
            CalibrationProblem::start(&self.mounting(), self.internal.as_ref()),
            Some(&values),
        );
        problem.model_at(&x, at)
    }

    /// Unit line of sight of pixel `(s, l)` in the ADCS frame: `Mᵀ u_cam`.
    pub fn line_of_sight_adcs(&self, s: f64, l: f64) -> Vector3<f64> {
        projection::adcs_line_of_sight(self.internal.as_ref(), &self.mounting(), s, l)
    }

    /// Unit line of sight of pixel `(s, l)` in the inertial frame for the reported attitude
    /// `attitude`: `A(q)ᵀ Mᵀ u_cam` (eq. 13).
    pub fn line_of_sight_inertial(&self, s: f64, l: f64, attitude: &Attitude) -> Vector3<f64> {
        projection::adcs_to_inertial(attitude, &self.line_of_sight_adcs(s, l))
    }

    /// Reads a calibration file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, FileError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses calibration JSON `text`; `origin` names it in errors.
    pub fn parse(text: &str, origin: impl AsRef<Path>) -> Result<Self, FileError> {
        let origin = origin.as_ref();
        Self::parse_calibration(text, origin)
            .map_err(|e| kind::explain(e, text, origin, FileKind::Calibration))
    }

    fn parse_calibration(text: &str, origin: &Path) -> Result<Self, FileError> {
        let json_error = |e: serde_json::Error| {
            let kind = match e.classify() {
                serde_json::error::Category::Data => FileErrorKind::Invalid(json_message(&e)),
                _ => FileErrorKind::Syntax(json_message(&e)),
            };
            let err = FileError::new(origin, kind);
            if e.line() > 0 {
                err.at_position(e.line() as u64, e.column())
            } else {
                err
            }
        };
        let mut de = serde_json::Deserializer::from_str(text);
        let calib = Calibration::deserialize(nonfinite::De(&mut de)).map_err(json_error)?;
        de.end().map_err(json_error)?;
        let invalid = |m: String| FileError::new(origin, FileErrorKind::Invalid(m));
        if calib.format != CALIBRATION_FORMAT {
            return Err(invalid(format!(
                "`format` is {:?}, expected {CALIBRATION_FORMAT:?}: not a navcal calibration",
                calib.format
            )));
        }
        if calib.version == 0 || calib.version > CALIBRATION_VERSION {
            return Err(invalid(format!(
                "calibration version {} is not supported (this navcal reads version {CALIBRATION_VERSION})",
                calib.version
            )));
        }
        let e = calib.external;
        let angles = [
            ("pitch_deg", e.pitch_deg),
            ("roll_deg", e.roll_deg),
            ("yaw_deg", e.yaw_deg),
        ];
        if let Some((name, v)) = angles.iter().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(format!(
                "external.{name} is {v}: the mounting angles must be finite numbers"
            )));
        }
        if let Some(bad) = calib.internal.values().iter().find(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "internal {} model has a non-finite parameter ({bad})",
                calib.internal.kind()
            )));
        }
        if let Some(dep) = &calib.dependence {
            if let Some(c) = dep.coefficients.iter().find(|c| !c.value.is_finite()) {
                return Err(invalid(format!(
                    "dependence: coefficient `{}` is not finite ({})",
                    c.name, c.value
                )));
            }
            // Terms and coefficients must fit each other and the model (any conditions).
            let at = Conditions {
                t: Some(0.0),
                temp_c: Some(0.0),
            };
            calib.at(at).map_err(invalid)?;
        }
        Ok(calib)
    }

    /// The JSON text (pretty-printed, always valid JSON).
    pub fn to_json_string(&self) -> Result<String, FileError> {
        serde_json::to_string_pretty(&nonfinite::Ser(self))
            .map_err(|e| FileError::new("<calibration>", FileErrorKind::Invalid(e.to_string())))
    }

    /// Writes the calibration file.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), FileError> {
        let path = path.as_ref();
        let mut text = serde_json::to_string_pretty(&nonfinite::Ser(self))
            .map_err(|e| FileError::new(path, FileErrorKind::Invalid(e.to_string())))?;
        text.push('\n');
        crate::atomic::write_atomic(path, text)
            .map_err(|e| FileError::new(path, FileErrorKind::Write(e)))
    }
}

/// serde_json's message without its trailing " at line L column C" (the location is in
/// the [`FileError`]).
fn json_message(e: &serde_json::Error) -> String {
    let s = e.to_string();
    match s.rfind(" at line ") {
        Some(p) if e.line() > 0 => s[..p].to_string(),
        _ => s,
    }
}
