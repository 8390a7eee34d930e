//! The camera description TOML of SPEC §9: `[detector]` (width, height, pixel_pitch_mm),
//! `[external]` (initial mounting angles pitch_deg, roll_deg, yaw_deg) and `[internal]`
//! (`model = "pinhole"` with focal_mm, x0_px, y0_px, or `model = "strict"` with all of
//! focal_mm, x0_px, y0_px, phi_deg, omega_deg, kappa_deg, scale, k1, p1, p2).
//!
//! Unknown, missing and misplaced keys are errors, so a typo never passes silently; every
//! error names the file and the line:column of the offending key or value (from toml's
//! spans). Numbers are checked for physical sanity (sizes, pitch, focal length, scale > 0,
//! everything finite). The writer prints shortest round-trip floats and chooses each
//! angle's decimal degrees so that reading it back gives the identical radians.

use std::ops::Range;
use std::path::{Path, PathBuf};

use navcal_models::frames::{Detector, Mounting};
use navcal_models::{CameraModel, Pinhole, StrictCamera};
use serde::Deserialize;
use toml::Spanned;

use crate::error::{FileError, FileErrorKind};

/// A camera file, parsed: the detector, the (initial) mounting and the internal model.
#[derive(Clone, Debug)]
pub struct CameraFile {
    pub detector: Detector,
    /// Mounting angles in radians.
    pub mounting: Mounting,
    /// `Pinhole` or `StrictCamera`, built on `detector`.
    pub internal: Box<dyn CameraModel>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    detector: Spanned<DetectorToml>,
    external: Spanned<ExternalToml>,
    internal: Spanned<InternalToml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DetectorToml {
    width: Spanned<i64>,
    height: Spanned<i64>,
    pixel_pitch_mm: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExternalToml {
    pitch_deg: Spanned<f64>,
    roll_deg: Spanned<f64>,
    yaw_deg: Spanned<f64>,
}

/// Every key either model may have; which are required depends on `model`. Kept flat (not
/// a tagged enum) so toml reports unknown keys at their own position.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InternalToml {
    model: Spanned<String>,
    focal_mm: Option<Spanned<f64>>,
    x0_px: Option<Spanned<f64>>,
    y0_px: Option<Spanned<f64>>,
    phi_deg: Option<Spanned<f64>>,
    omega_deg: Option<Spanned<f64>>,
    kappa_deg: Option<Spanned<f64>>,
    scale: Option<Spanned<f64>>,
    k1: Option<Spanned<f64>>,
    p1: Option<Spanned<f64>>,
    p2: Option<Spanned<f64>>,
}

const PINHOLE_KEYS: [&str; 3] = ["focal_mm", "x0_px", "y0_px"];
const STRICT_KEYS: [&str; 10] = [
    "focal_mm",
    "x0_px",
    "y0_px",
    "phi_deg",
    "omega_deg",
    "kappa_deg",
    "scale",
    "k1",
    "p1",
    "p2",
];

impl InternalToml {
    fn entries(&self) -> [(&'static str, &Option<Spanned<f64>>); 10] {
        [
            ("focal_mm", &self.focal_mm),
            ("x0_px", &self.x0_px),
            ("y0_px", &self.y0_px),
            ("phi_deg", &self.phi_deg),
            ("omega_deg", &self.omega_deg),
            ("kappa_deg", &self.kappa_deg),
            ("scale", &self.scale),
            ("k1", &self.k1),
            ("p1", &self.p1),
            ("p2", &self.p2),
        ]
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

    fn size(&self, key: &str, v: &Spanned<i64>) -> Result<u32, FileError> {
        let x = *v.get_ref();
        match u32::try_from(x) {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(self.invalid(
                v.span(),
                format!("`{key}` must be a pixel count > 0, got {x}"),
            )),
        }
    }
}

impl CameraFile {
    /// Reads and validates a camera file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, FileError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses camera TOML `text`; `origin` names it in errors.
    pub fn parse(text: &str, origin: impl AsRef<Path>) -> Result<Self, FileError> {
        let ctx = Ctx {
            path: origin.as_ref(),
            text,
        };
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

        let internal_span = raw.internal.span();
        let i = raw.internal.get_ref();
        let model = i.model.get_ref().as_str();
        let keys: &[&str] = match model {
            "pinhole" => &PINHOLE_KEYS,
            "strict" => &STRICT_KEYS,
            other => {
                return Err(ctx.invalid(
                    i.model.span(),
                    format!("unknown internal model {other:?}, expected \"pinhole\" or \"strict\""),
                ))
            }
        };
        for (key, value) in i.entries() {
            match (keys.contains(&key), value) {
                (false, Some(v)) => {
                    return Err(ctx.invalid(
                        v.span(),
                        format!(
                            "key `{key}` is not a parameter of model {model:?} (it has {})",
                            keys.join(", ")
                        ),
                    ))
                }
                (true, None) => {
                    return Err(ctx.invalid(
                        internal_span.clone(),
                        format!(
                            "[internal] model {model:?} needs key `{key}` (all of {})",
                            keys.join(", ")
                        ),
                    ))
                }
                _ => {}
            }
        }
        // Every key of `keys` is present now.
        fn get(v: &Option<Spanned<f64>>) -> &Spanned<f64> {
            v.as_ref().expect("checked above")
        }
        let focal_mm = ctx.positive("focal_mm", get(&i.focal_mm))?;
        let x0_px = ctx.finite("x0_px", get(&i.x0_px))?;
        let y0_px = ctx.finite("y0_px", get(&i.y0_px))?;
        let internal: Box<dyn CameraModel> = if model == "pinhole" {
            Box::new(Pinhole::new(detector, focal_mm, x0_px, y0_px))
        } else {
            Box::new(StrictCamera {
                detector,
                focal_mm,
                x0_px,
                y0_px,
                phi_deg: ctx.finite("phi_deg", get(&i.phi_deg))?,
                omega_deg: ctx.finite("omega_deg", get(&i.omega_deg))?,
                kappa_deg: ctx.finite("kappa_deg", get(&i.kappa_deg))?,
                scale: ctx.positive("scale", get(&i.scale))?,
                k1: ctx.finite("k1", get(&i.k1))?,
                p1: ctx.finite("p1", get(&i.p1))?,
                p2: ctx.finite("p2", get(&i.p2))?,
            })
        };
        Ok(Self {
            detector,
            mounting,
            internal,
        })
    }

    /// The TOML text of this camera. Only pinhole and strict internal models have a camera
    /// file form (SPEC §9).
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
        std::fs::write(path, text).map_err(|e| FileError::new(path, FileErrorKind::Write(e)))
    }

    fn render(&self) -> Result<String, String> {
        if self.internal.detector() != &self.detector {
            return Err(format!(
                "the internal model's detector {:?} differs from the camera's {:?}",
                self.internal.detector(),
                self.detector
            ));
        }
        let kind = self.internal.kind();
        let keys: &[&str] = match kind {
            "pinhole" => &PINHOLE_KEYS,
            "strict" => &STRICT_KEYS,
            other => {
                return Err(format!(
                    "a camera file cannot hold a {other:?} internal model (only pinhole or strict)"
                ))
            }
        };
        // The models serialise their fields in file units under the same names as the
        // camera file's keys, so read them from there instead of knowing each model's
        // parameter order.
        let value = serde_json::to_value(&*self.internal).map_err(|e| e.to_string())?;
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
        let mut out = String::from("# navcal camera description (SPEC §9)\n\n[detector]\n");
        out += &format!("width = {}\nheight = {}\n", d.width, d.height);
        out += &num("pixel_pitch_mm", d.pixel_pitch_mm)?;
        out += "\n[external]\n";
        out += &num("pitch_deg", p)?;
        out += &num("roll_deg", r)?;
        out += &num("yaw_deg", y)?;
        out += &format!("\n[internal]\nmodel = \"{kind}\"\n");
        for key in keys {
            let x = value
                .get(key)
                .and_then(|v| v.as_f64())
                .ok_or_else(|| format!("the {kind} model has no number `{key}`"))?;
            out += &num(key, x)?;
        }
        Ok(out)
    }
}

/// Degrees whose conversion back to radians (`to_radians`) gives exactly `rad`, so angles
/// survive a write → read bit for bit. Such a double exists for most angles (~90% of uniform ones); where
/// the degree grid is coarser than the radian grid (when the binary exponents of degrees
/// and radians differ by 6, since 64·π/180 > 1) the nearest degrees are returned, 1 ulp
/// of radians (~1e-17 rad) away at most.
pub fn exact_degrees(rad: f64) -> f64 {
    let d0 = rad.to_degrees();
    if !d0.is_finite() || d0.to_radians() == rad {
        return d0;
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
