//! The camera description TOML of docs/spec.md §8.3: `[detector]` (width, height, pixel_pitch_mm),
//! `[external]` (initial mounting angles pitch_deg, roll_deg, yaw_deg) and `[internal]`
//! (`model = NAME` and the model's own fields: `pinhole` has focal_mm, x0_px, y0_px;
//! `strict` adds phi_deg, omega_deg, kappa_deg, scale, k1, p1, p2). `[internal]` is read
//! through the model's own serde form and validation (`navcal_models::camera::registry`),
//! so any registered model with a camera-file form is accepted under its own keys.
//!
//! Unknown, missing and misplaced keys are errors, so a typo never passes silently; every
//! error names the file and the line:column of the offending key or value (from toml's
//! spans). Numbers are checked for physical sanity (sizes, pitch here; the internal
//! model's values by the model). The writer prints shortest round-trip floats and chooses each
//! angle's decimal degrees so that reading it back gives the identical radians.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use navcal_models::camera::registry::{self, Field, FieldError};
use navcal_models::dependence::{Basis, Dependence};
use navcal_models::frames::{Detector, Mounting};
use navcal_models::problems::CalibrationProblem;
use navcal_models::CameraModel;
use serde::Deserialize;
use toml::Spanned;

use crate::error::{FileError, FileErrorKind};
use crate::kind::{self, FileKind};

/// A camera file, parsed: the detector, the (initial) mounting and the internal model.
#[derive(Clone, Debug)]
pub struct CameraFile {
    pub detector: Detector,
    /// Mounting angles in radians.
    pub mounting: Mounting,
    /// A model with a camera-file form (pinhole, strict), built on `detector`.
    pub internal: Box<dyn CameraModel>,
    /// How the camera's images are stored relative to (s, l) (`[detector]` readout keys).
    pub readout: Readout,
    /// Parameters that depend on temperature and time (`[dependence]`, docs/spec.md §15);
    /// empty: every parameter is a constant.
    pub dependence: Dependence,
}

/// The readout orientation of a camera's image files (docs/spec.md §8.3): a camera that reads
/// out mirrored or transposed stores its raster so that the stored (column, row) are not
/// (s, l). Applied when an image is read: transpose first, then flip s, then flip l.
/// All false (the default) is the convention of docs/spec.md §14.1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Readout {
    /// s → W − 1 − s.
    pub flip_s: bool,
    /// l → H − 1 − l.
    pub flip_l: bool,
    /// Stored column ↔ row.
    pub transpose: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    detector: Spanned<DetectorToml>,
    external: Spanned<ExternalToml>,
    internal: Spanned<InternalToml>,
    #[serde(default)]
    // Not `Spanned`: toml 0.8 has no span for a table that headers or dotted keys define
    // implicitly (`[dependence.f.temperature]` made `Spanned` fail with "expected a borrowed
    // string"), so errors are placed by `dependence_key_span` instead.
    dependence: Option<BTreeMap<String, Basis>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DetectorToml {
    width: Spanned<i64>,
    height: Spanned<i64>,
    pixel_pitch_mm: Spanned<f64>,
    #[serde(default)]
    flip_s: bool,
    #[serde(default)]
    flip_l: bool,
    #[serde(default)]
    transpose: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExternalToml {
    pitch_deg: Spanned<f64>,
    roll_deg: Spanned<f64>,
    yaw_deg: Spanned<f64>,
}

/// `model` and the model's own keys, with their positions.
type InternalToml = BTreeMap<Spanned<String>, Spanned<toml::Value>>;

fn field(v: &toml::Value) -> Field {
    match v {
        toml::Value::Float(x) => Field::Number(*x),
        toml::Value::Integer(i) => Field::Integer(*i),
        toml::Value::String(s) => Field::Text(s.clone()),
        toml::Value::Boolean(b) => Field::Bool(*b),
        other => Field::Json(serde_json::to_value(other).unwrap_or_default()),
    }
}

/// 1-based line and column (in characters) of byte offset `pos` of `text`.
pub(crate) fn line_col(text: &str, pos: usize) -> (u64, usize) {
    let pos = pos.min(text.len());
    let before = &text.as_bytes()[..pos];
    let line = before.iter().filter(|&&b| b == b'\n').count() as u64 + 1;
    let start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let col = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
    (line, col)
}

struct Ctx<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, kind: FileErrorKind) -> FileError {
        let (line, col) = line_col(self.text, span.start);
        FileError::new(self.path, kind).at_position(line, col)
    }

    fn invalid(&self, span: Range<usize>, msg: String) -> FileError {
        self.err(span, FileErrorKind::Invalid(msg))
    }

    fn finite(&self, key: &str, v: &Spanned<f64>) -> Result<f64, FileError> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.invalid(
                v.span(),
                format!("`{key}` must be a finite number, got {x}"),
            ))
        }
    }

    fn positive(&self, key: &str, v: &Spanned<f64>) -> Result<f64, FileError> {
        let x = self.finite(key, v)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(v.span(), format!("`{key}` must be > 0, got {x}")))
        }
    }

    /// The `[internal]` table as the model it names, through the model's serde form; each
    /// error is placed at the key or value it concerns.
    fn internal(
        &self,
        table: Spanned<InternalToml>,
        detector: Detector,
    ) -> Result<Box<dyn CameraModel>, FileError> {
        let span = table.span();
        let mut entries: Vec<_> = table.into_inner().into_iter().collect();
        entries.sort_by_key(|(k, _)| k.span().start);
        let kinds = registry::file_kind_names();
        let Some(i) = entries.iter().position(|(k, _)| k.get_ref() == "model") else {
            return Err(self.invalid(
                span,
                format!("[internal] needs key `model` (one of {kinds})"),
            ));
        };
        let (_, model) = entries.remove(i);
        let Some(name) = model.get_ref().as_str().map(str::to_string) else {
            return Err(self.invalid(
                model.span(),
                format!("`model` must be a string, one of {kinds}"),
            ));
        };
        let value_span = |key: &str| {
            entries
                .iter()
                .find(|(k, _)| k.get_ref() == key)
                .map(|(k, v)| (k.span(), v.span()))
        };
        let fields = entries
            .iter()
            .map(|(k, v)| (k.get_ref().clone(), field(v.get_ref())))
            .collect();
        let own_keys = || {
            registry::kind(&name)
                .map_or(Vec::new(), |k| k.fields())
                .join(", ")
        };
        registry::from_fields(&name, detector, fields).map_err(|e| match e {
            FieldError::UnknownKind { .. } => self.invalid(
                model.span(),
                format!("unknown internal model {name:?}, expected one of {kinds}"),
            ),
            FieldError::NoFileForm(_) => self.invalid(
                model.span(),
                format!("model {name:?} has no camera-file form (those that have: {kinds})"),
            ),
            FieldError::UnknownField { field, expected } => {
                let (key_span, val_span) =
                    value_span(&field).unwrap_or((span.clone(), span.clone()));
                let elsewhere = registry::kinds()
                    .iter()
                    .any(|k| k.camera_file && k.fields().contains(&field.as_str()));
                if elsewhere {
                    self.invalid(
                        val_span,
                        format!(
                            "key `{field}` is not a parameter of model {name:?} (it has {})",
                            expected.join(", ")
                        ),
                    )
                } else {
                    let keys: Vec<String> = std::iter::once("model")
                        .chain(expected)
                        .map(|k| format!("`{k}`"))
                        .collect();
                    self.err(
                        key_span,
                        FileErrorKind::Syntax(format!(
                            "unknown field `{field}`, expected one of {}",
                            keys.join(", ")
                        )),
                    )
                }
            }
            FieldError::MissingField(key) => self.invalid(
                span.clone(),
                format!(
                    "[internal] model {name:?} needs key `{key}` (all of {})",
                    own_keys()
                ),
            ),
            // The model names the offending key in backquotes.
            FieldError::Invalid(msg) => {
                let at = entries
                    .iter()
                    .find(|(k, _)| msg.contains(&format!("`{}`", k.get_ref())))
                    .map_or(span.clone(), |(_, v)| v.span());
                self.invalid(at, msg)
            }
        })
    }

    /// The `[dependence]` table, checked against the internal model's parameters (and
    /// `mounting`); an error is placed at the key it concerns.
    fn dependence(
        &self,
        entries: BTreeMap<String, Basis>,
        internal: &dyn CameraModel,
    ) -> Result<Dependence, FileError> {
        let mut dep = Dependence::default();
        for (k, v) in &entries {
            v.validate(k)
                .map_err(|e| self.invalid(self.dependence_key_span(k), e.to_string()))?;
            dep.terms.insert(k.clone(), *v);
        }
        if let Err(e) = CalibrationProblem::new(internal, 1.0).with_dependence(&dep) {
            let msg = e.to_string();
            let span = entries
                .keys()
                .find(|k| msg.contains(&format!("`{k}`")))
                .map_or(0..0, |k| self.dependence_key_span(k));
            return Err(self.invalid(span, msg));
        }
        Ok(dep)
    }

    /// Where `key` of the `[dependence]` table is written: `key = …` or `key.… = …` under
    /// `[dependence]`, or a `[dependence.key…]` header; the start of the file if not found.
    fn dependence_key_span(&self, key: &str) -> Range<usize> {
        let mut section = String::new();
        let mut offset = 0;
        for line in self.text.split_inclusive('\n') {
            let start = offset;
            offset += line.len();
            let indent = line.len() - line.trim_start().len();
            let t = line.trim();
            if let Some(h) = t.strip_prefix('[') {
                section = h
                    .trim_start_matches('[')
                    .split(']')
                    .next()
                    .unwrap_or("")
                    .replace(' ', "");
                if let Some(rest) = section.strip_prefix("dependence.") {
                    if rest == key || rest.starts_with(&format!("{key}.")) {
                        return start + indent..start + line.trim_end().len();
                    }
                }
                continue;
            }
            if section == "dependence" {
                if let Some(rest) = t.strip_prefix(key) {
                    if rest.trim_start().starts_with(['=', '.']) {
                        return start + indent..start + indent + key.len();
                    }
                }
            }
        }
        0..0
    }

    fn size(&self, key: &str, v: &Spanned<i64>) -> Result<u32, FileError> {
        let x = *v.get_ref();
        let most = navcal_models::frames::Detector::MAX_SIDE_PX;
        match u32::try_from(x) {
            Ok(n) if n > 0 && n <= most => Ok(n),
            _ => Err(self.invalid(
                v.span(),
                format!("`{key}` must be a pixel count from 1 to {most}, got {x}"),
            )),
        }
    }
}

/// Pixel pitches no star camera has (mm): below 0.5 µm or above 100 µm.
const PLAUSIBLE_PITCH_MM: (f64, f64) = (0.0005, 0.1);

/// The widest field (half the diagonal, degrees) a camera file plausibly describes; beyond it
/// a unit slip (pitch in µm written as mm, focal length in m) is the likely cause.
const PLAUSIBLE_FIELD_RADIUS_DEG: f64 = 65.0;

impl CameraFile {
    /// What in the file is physically implausible, as warnings a front end prints: a pixel
    /// pitch outside 0.5–100 µm, a field wider than 130° across the diagonal. A unit slip in
    /// the camera file otherwise shows up far away, as stars that cannot be identified or
    /// rows "behind the camera".
    pub fn plausibility(&self) -> Vec<String> {
        let mut out = Vec::new();
        let pitch = self.detector.pixel_pitch_mm;
        let (lo, hi) = PLAUSIBLE_PITCH_MM;
        if !(lo..=hi).contains(&pitch) {
            out.push(format!(
                "[detector] pixel_pitch_mm = {pitch} is {:.4} µm, outside the 0.5–100 µm of \
                 real sensors: the value is in millimetres (0.021 for 21 µm pixels)",
                pitch * 1000.0
            ));
        }
        let radius = navcal_models::projection::field_radius(self.internal.as_ref()).to_degrees();
        if radius.is_nan() || radius >= PLAUSIBLE_FIELD_RADIUS_DEG {
            out.push(format!(
                "the detector and the focal length give a field of {:.1}° across the \
                 diagonal: check focal_mm and pixel_pitch_mm (both in millimetres)",
                2.0 * radius
            ));
        }
        out
    }

    /// Reads and validates a camera file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, FileError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses camera TOML `text`; `origin` names it in errors.
    pub fn parse(text: &str, origin: impl AsRef<Path>) -> Result<Self, FileError> {
        let origin = origin.as_ref();
        Self::parse_camera(text, origin)
            .map_err(|e| kind::explain(e, text, origin, FileKind::CameraToml))
    }

    fn parse_camera(text: &str, origin: &Path) -> Result<Self, FileError> {
        let ctx = Ctx { path: origin, text };
        let raw: CameraToml = toml::from_str(text).map_err(|e| {
            let kind = FileErrorKind::Syntax(e.message().trim().to_string());
            match e.span() {
                Some(span) => ctx.err(span, kind),
                None => FileError::new(ctx.path, kind),
            }
        })?;

        let d = raw.detector.get_ref();
        let detector = Detector {
            width: ctx.size("width", &d.width)?,
            height: ctx.size("height", &d.height)?,
            pixel_pitch_mm: ctx.positive("pixel_pitch_mm", &d.pixel_pitch_mm)?,
        };

        let e = raw.external.get_ref();
        let mounting = Mounting::from_degrees(
            ctx.finite("pitch_deg", &e.pitch_deg)?,
            ctx.finite("roll_deg", &e.roll_deg)?,
            ctx.finite("yaw_deg", &e.yaw_deg)?,
        );

        let readout = Readout {
            flip_s: d.flip_s,
            flip_l: d.flip_l,
            transpose: d.transpose,
        };
        let internal = ctx.internal(raw.internal, detector)?;
        let dependence = match raw.dependence {
            None => Dependence::default(),
            Some(table) => ctx.dependence(table, internal.as_ref())?,
        };
        Ok(Self {
            detector,
            mounting,
            internal,
            readout,
            dependence,
        })
    }

    /// The TOML text of this camera. Only models registered with a camera-file form
    /// (pinhole, strict) can be written (docs/spec.md §8.3).
    pub fn to_toml_string(&self) -> Result<String, FileError> {
        self.render()
            .map_err(|m| FileError::new(PathBuf::from("<camera>"), FileErrorKind::Invalid(m)))
    }

    /// Writes the camera file.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), FileError> {
        let path = path.as_ref();
        let text = self
            .render()
            .map_err(|m| FileError::new(path, FileErrorKind::Invalid(m)))?;
        crate::atomic::write_atomic(path, text)
            .map_err(|e| FileError::new(path, FileErrorKind::Write(e)))
    }

    fn render(&self) -> Result<String, String> {
        if self.internal.detector() != &self.detector {
            return Err(format!(
                "the internal model's detector ({}) differs from the camera's ({})",
                self.internal.detector(),
                self.detector
            ));
        }
        let kind = self.internal.kind();
        // The model's own fields in file units, as the reader takes them.
        let fields = registry::to_fields(&*self.internal).map_err(|e| e.to_string())?;
        let mut buf = ryu::Buffer::new();
        let mut num = |key: &str, x: f64| -> Result<String, String> {
            if x.is_finite() {
                Ok(format!("{key} = {}\n", buf.format_finite(x)))
            } else {
                Err(format!("`{key}` is not finite ({x})"))
            }
        };
        let d = &self.detector;
        let [p, r, y] =
            [self.mounting.pitch, self.mounting.roll, self.mounting.yaw].map(exact_degrees);
        let mut out =
            String::from("# navcal camera description (docs/spec.md §8.3)\n\n[detector]\n");
        out += &format!("width = {}\nheight = {}\n", d.width, d.height);
        out += &num("pixel_pitch_mm", d.pixel_pitch_mm)?;
        // Written only when set, so a plain camera's file is what it always was.
        for (key, on) in [
            ("flip_s", self.readout.flip_s),
            ("flip_l", self.readout.flip_l),
            ("transpose", self.readout.transpose),
        ] {
            if on {
                out += &format!("{key} = true\n");
            }
        }
        out += "\n[external]\n";
        out += &num("pitch_deg", p)?;
        out += &num("roll_deg", r)?;
        out += &num("yaw_deg", y)?;
        out += &format!("\n[internal]\nmodel = \"{kind}\"\n");
        for (key, x) in fields {
            out += &num(key, x)?;
        }
        if !self.dependence.is_empty() {
            out += "\n[dependence]\n";
            for (key, basis) in &self.dependence.terms {
                out += &format!("{key} = {}\n", basis_toml(basis)?);
            }
        }
        Ok(out)
    }
}

/// One dependence as an inline table, floats shortest round-trip.
fn basis_toml(b: &Basis) -> Result<String, String> {
    let mut buf = ryu::Buffer::new();
    let mut f = |x: f64| -> Result<String, String> {
        if x.is_finite() {
            Ok(buf.format_finite(x).to_string())
        } else {
            Err(format!("dependence: {x} is not finite"))
        }
    };
    let mut parts = Vec::new();
    if let Some(p) = b.temperature {
        parts.push(format!(
            "temperature = {{ t0_c = {}, degree = {} }}",
            f(p.t0_c)?,
            p.degree
        ));
    }
    if let Some(p) = b.time {
        parts.push(format!(
            "time = {{ t0_s = {}, degree = {} }}",
            f(p.t0_s)?,
            p.degree
        ));
    }
    if let Some(o) = b.orbit {
        parts.push(format!(
            "orbit = {{ period_s = {}, harmonics = {}, t0_s = {} }}",
            f(o.period_s)?,
            o.harmonics,
            f(o.t0_s)?
        ));
    }
    Ok(format!("{{ {} }}", parts.join(", ")))
}

/// Degrees whose conversion back to radians (`to_radians`) gives exactly `rad`, so angles
/// survive a write → read bit for bit, and of those the one with the fewest significant
/// digits, so an angle a person typed is written back as typed (`30`, not the
/// `29.999999999999996` that `to_degrees` gives for `30f64.to_radians()`). Such a double
/// exists for most angles (~90% of uniform ones); where
/// the degree grid is coarser than the radian grid (when the binary exponents of degrees
/// and radians differ by 6, since 64·π/180 > 1) the nearest degrees are returned, 1 ulp
/// of radians (~1e-17 rad) away at most.
pub fn exact_degrees(rad: f64) -> f64 {
    let d0 = rad.to_degrees();
    if !d0.is_finite() {
        return d0;
    }
    // d0 rounded to 1, 2, … 17 significant digits (17 gives d0 itself).
    for digits in 0..17 {
        let d: f64 = format!("{d0:.digits$e}").parse().unwrap_or(d0);
        if d.to_radians() == rad {
            return d;
        }
    }
    let (mut up, mut down) = (d0, d0);
    for _ in 0..64 {
        up = up.next_up();
        if up.to_radians() == rad {
            return up;
        }
        down = down.next_down();
        if down.to_radians() == rad {
            return down;
        }
    }
    d0
}

/// Reads a camera file (see [`CameraFile::read`]).
pub fn read_camera(path: impl AsRef<Path>) -> Result<CameraFile, FileError> {
    CameraFile::read(path)
}
