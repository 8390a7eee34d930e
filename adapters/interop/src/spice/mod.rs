//! SPICE kernels of a navcal calibration (NAIF's toolkit, the geometry standard of deep-space
//! missions): a frames kernel (FK) defining the camera frame as a fixed-offset (TK) frame
//! relative to the spacecraft frame, and an instrument kernel (IK) with the field of view
//! `GETFOV` reads and the calibrated intrinsics; and the same kernels (or a mission's) read
//! back as a starting camera.
//!
//! Frames (docs/spec.md §2): the spacecraft frame is navcal's ADCS frame, the camera frame
//! navcal's camera frame (+Z the optical axis, the image inverted: a pixel's direction is
//! `∝ (−tx, −ty, 1)`). SPICE reads `TKFRAME_<id>_MATRIX` column by column as the matrix from
//! the TK frame to its RELATIVE frame, so the nine numbers written are the rows of the
//! mounting matrix `M` (ADCS → camera): `pxform(SPACECRAFT, CAMERA)` returns `M`.
//!
//! IK keywords (`INS<id>_…`, documented in docs/interop.md): `FOV_FRAME`, `FOV_SHAPE =
//! 'POLYGON'`, `BORESIGHT` (the line of sight of the detector centre), `FOV_CLASS_SPEC =
//! 'CORNERS'`, `FOV_BOUNDARY_CORNERS` (the lines of sight of the four outer pixel corners, so
//! distortion is in the FOV), `PIXEL_SAMPLES`, `PIXEL_LINES`, `PIXEL_SIZE` (mm), `FOCAL_LENGTH`
//! (mm), `IFOV` (rad), `CCD_CENTER` (the principal point, 0-based pixel centres), and for the
//! strict model the distortion as OpNav IKs give it, `OD_K = (k1)` (px⁻²) and `OD_P = (p1 p2)`
//! (px⁻¹, photogrammetric: navcal's §3.2, correction from measured to ideal). Every parameter
//! of the model is also written exactly as navcal files it (`NAVCAL_MODEL` and
//! `NAVCAL_<FIELD>`), so navcal → SPICE → navcal gives the model back bit for bit.

pub mod pool;

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use navcal_io::calib_file::Calibration;
use navcal_models::camera::Pinhole;
use navcal_models::frames::{Detector, Mounting};
use navcal_models::CameraModel;

use crate::error::InteropError;
use pool::{assign_int, assign_numbers, assign_text, Pool, PoolValue};

/// Names and NAIF ids of the kernels.
#[derive(Clone, Debug)]
pub struct SpiceNames {
    /// The camera frame's name and id (also the instrument id of the IK).
    pub camera_frame: String,
    pub camera_id: i64,
    /// The spacecraft (ADCS) frame the camera frame is relative to.
    pub spacecraft_frame: String,
    /// The spacecraft's NAIF id (the camera frame's CENTER).
    pub spacecraft_id: i64,
    /// Define the spacecraft frame too, as a placeholder fixed to J2000 (a mission has its
    /// own, C-kernel based; name it instead).
    pub define_spacecraft_frame: bool,
}

impl Default for SpiceNames {
    fn default() -> Self {
        Self {
            camera_frame: "NAVCAL_CAMERA".into(),
            camera_id: -999100,
            spacecraft_frame: "NAVCAL_SPACECRAFT".into(),
            spacecraft_id: -999,
            define_spacecraft_frame: true,
        }
    }
}

/// The two kernels' text.
#[derive(Clone, Debug)]
pub struct Kernels {
    pub fk: String,
    pub ik: String,
}

fn tk_frame(name: &str, id: i64, center: i64, relative: &str, m_rows: &[f64; 9]) -> String {
    let mut s = String::new();
    s += &assign_int(&format!("FRAME_{name}"), id);
    s += &assign_text(&format!("FRAME_{id}_NAME"), name);
    s += &assign_int(&format!("FRAME_{id}_CLASS"), 4);
    s += &assign_int(&format!("FRAME_{id}_CLASS_ID"), id);
    s += &assign_int(&format!("FRAME_{id}_CENTER"), center);
    s += &assign_text(&format!("TKFRAME_{id}_RELATIVE"), relative);
    s += &assign_text(&format!("TKFRAME_{id}_SPEC"), "MATRIX");
    s += &assign_numbers(&format!("TKFRAME_{id}_MATRIX"), m_rows);
    s
}

/// The frames kernel.
fn frames_kernel(calib: &Calibration, names: &SpiceNames, source: &str) -> String {
    let m = calib.mounting().matrix();
    let rows: [f64; 9] = std::array::from_fn(|k| m[(k / 3, k % 3)]);
    let [p, r, y] = calib.mounting().degrees();
    let mut s = format!(
        "KPL/FK\n\nnavcal camera frame\n===================\n\n\
Written by {} from {source}.\n\n\
The camera frame {cam} (+Z the optical axis; a pixel's line of sight is\n\
(-tx, -ty, 1), docs/spec.md section 2) is a fixed offset (TK) frame relative to\n\
{sc}, navcal's ADCS frame. The mounting angles are pitch = {p} deg,\n\
roll = {r} deg, yaw = {y} deg: M = Ry(pitch) Rx(roll) Rz(yaw)^T maps ADCS components\n\
to camera components, and pxform('{sc}', '{cam}', et) returns M.\n\
The same rotation as SPICE angles: TKFRAME_{id}_ANGLES = ( -yaw, roll, -pitch ),\n\
TKFRAME_{id}_AXES = ( 3, 1, 2 ), UNITS 'DEGREES'.\n",
        Calibration::creator(),
        cam = names.camera_frame,
        sc = names.spacecraft_frame,
        id = names.camera_id,
    );
    if names.define_spacecraft_frame {
        s += &format!(
            "\n{sc} is defined here only as a placeholder fixed to J2000 (id {}),\n\
so that the kernel loads on its own; a mission's spacecraft frame comes from its own\n\
FK and C-kernels (export with --spacecraft-frame NAME to refer to it instead).\n",
            names.spacecraft_id * 1000,
            sc = names.spacecraft_frame
        );
    }
    s += "\n\\begindata\n\n";
    if names.define_spacecraft_frame {
        let id = names.spacecraft_id * 1000;
        let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        s += &tk_frame(
            &names.spacecraft_frame,
            id,
            names.spacecraft_id,
            "J2000",
            &eye,
        );
        s += "\n";
    }
    s += &tk_frame(
        &names.camera_frame,
        names.camera_id,
        names.spacecraft_id,
        &names.spacecraft_frame,
        &rows,
    );
    s += &format!(
        "\nNAIF_BODY_NAME += '{}'\nNAIF_BODY_CODE += {}\n",
        names.camera_frame, names.camera_id
    );
    s += "\n\\begintext\n";
    s
}

/// The principal point (0-based pixel centres) and focal length (mm) of a model: its own
/// for the physical models, else the optical axis's pixel and the central scale.
fn intrinsics(model: &dyn CameraModel) -> ((f64, f64), f64) {
    let d = model.detector();
    if let Some((f, x0, y0)) = navcal_models::camera::registry::focal_and_principal_point(model) {
        return (d.uncentred(x0, y0), f);
    }
    let c = model
        .project(&Vector3::z())
        .map(|p| (p.x, p.y))
        .unwrap_or_else(|_| d.uncentred(0.0, 0.0));
    (c, model.focal_px() * d.pixel_pitch_mm)
}

/// The instrument kernel.
fn instrument_kernel(
    calib: &Calibration,
    names: &SpiceNames,
    source: &str,
) -> Result<String, InteropError> {
    let model = calib.internal.as_ref();
    let d = *model.detector();
    let ins = format!("INS{}", names.camera_id);
    let ((cs, cl), f_mm) = intrinsics(model);
    let centre = d.uncentred(0.0, 0.0);
    let bore = model.line_of_sight(centre.0, centre.1);
    let ([s0, s1], [l0, l1]) = d.extent();
    let corners: Vec<f64> = [(s0, l0), (s1, l0), (s1, l1), (s0, l1)]
        .iter()
        .flat_map(|&(s, l)| {
            let v = model.line_of_sight(s, l);
            [v.x, v.y, v.z]
        })
        .collect();
    let mut s = format!(
        "KPL/IK\n\nnavcal camera instrument kernel\n===============================\n\n\
Written by {} from {source}: the {} model of a {} x {} px detector.\n\
Keywords (docs/interop.md): FOV_* as GETFOV reads them (boresight: the line of sight\n\
of the detector centre; corners: those of the outer pixel corners, distortion included),\n\
PIXEL_SIZE and FOCAL_LENGTH in mm, IFOV in rad, CCD_CENTER the principal point in\n\
0-based pixel centres (sample, line); OD_K (px^-2) and OD_P (px^-1) the strict model's\n\
radial and tangential distortion in the photogrammetric convention (measured to ideal,\n\
docs/spec.md section 3.2); NAVCAL_* every parameter exactly as navcal files it.\n\n\\begindata\n\n",
        Calibration::creator(),
        model.kind(),
        d.width,
        d.height
    );
    s += &assign_text(&format!("{ins}_FOV_FRAME"), &names.camera_frame);
    s += &assign_text(&format!("{ins}_FOV_SHAPE"), "POLYGON");
    s += &assign_numbers(&format!("{ins}_BORESIGHT"), &[bore.x, bore.y, bore.z]);
    s += &assign_text(&format!("{ins}_FOV_CLASS_SPEC"), "CORNERS");
    s += &assign_numbers(&format!("{ins}_FOV_BOUNDARY_CORNERS"), &corners);
    s += "\n";
    s += &assign_int(&format!("{ins}_PIXEL_SAMPLES"), d.width as i64);
    s += &assign_int(&format!("{ins}_PIXEL_LINES"), d.height as i64);
    s += &assign_numbers(&format!("{ins}_PIXEL_SIZE"), &[d.pixel_pitch_mm]);
    s += &assign_numbers(&format!("{ins}_FOCAL_LENGTH"), &[f_mm]);
    s += &assign_numbers(&format!("{ins}_IFOV"), &[d.pixel_pitch_mm / f_mm]);
    s += &assign_numbers(&format!("{ins}_CCD_CENTER"), &[cs, cl]);
    let value = serde_json::to_value(model).map_err(|e| InteropError::Usage(e.to_string()))?;
    let fields = value.as_object().cloned().unwrap_or_default();
    let num = |k: &str| fields.get(k).and_then(|v| v.as_f64());
    if model.kind() == "strict" {
        if let (Some(k1), Some(p1), Some(p2)) = (num("k1"), num("p1"), num("p2")) {
            s += &assign_numbers(&format!("{ins}_OD_K"), &[k1]);
            s += &assign_numbers(&format!("{ins}_OD_P"), &[p1, p2]);
        }
    }
    s += "\n";
    s += &assign_text(&format!("{ins}_NAVCAL_MODEL"), model.kind());
    for (k, v) in &fields {
        if k == "model" || k == "detector" {
            continue;
        }
        let vals: Vec<f64> = match v {
            serde_json::Value::Array(a) => a.iter().filter_map(|x| x.as_f64()).collect(),
            other => other.as_f64().into_iter().collect(),
        };
        s += &assign_numbers(&format!("{ins}_NAVCAL_{}", k.to_ascii_uppercase()), &vals);
    }
    s += "\n\\begintext\n";
    Ok(s)
}

/// The FK and IK of `calib`; `source` names it in the kernels' comments.
pub fn kernels(
    calib: &Calibration,
    names: &SpiceNames,
    source: &str,
) -> Result<Kernels, InteropError> {
    for (what, name) in [
        ("camera", &names.camera_frame),
        ("spacecraft", &names.spacecraft_frame),
    ] {
        if name.is_empty()
            || name.len() > 32
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(InteropError::Usage(format!(
                "{what} frame name {name:?}: SPICE frame names here are 1-32 characters of A-Z, 0-9, _ and -"
            )));
        }
    }
    Ok(Kernels {
        fk: frames_kernel(calib, names, source),
        ik: instrument_kernel(calib, names, source)?,
    })
}

/// Writes `<dir>/<frame>.tf` and `<dir>/<frame>.ti` (the frame name in lower case), each
/// atomically, creating `dir`; returns the two paths.
pub fn write(
    dir: &Path,
    kernels: &Kernels,
    names: &SpiceNames,
) -> Result<[PathBuf; 2], InteropError> {
    if dir.exists() && !dir.is_dir() {
        return Err(InteropError::Usage(format!(
            "{} is a file: a SPICE export is a folder of two kernels (the FK `.tf` and the IK \
             `.ti`); give --out a folder name (it is created if missing)",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|source| InteropError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let stem = names.camera_frame.to_ascii_lowercase();
    let fk = dir.join(format!("{stem}.tf"));
    let ik = dir.join(format!("{stem}.ti"));
    for (path, text) in [(&fk, &kernels.fk), (&ik, &kernels.ik)] {
        navcal_io::atomic::write_atomic(path, text).map_err(|source| InteropError::Write {
            path: path.clone(),
            source,
        })?;
    }
    Ok([fk, ik])
}

/// A camera read from SPICE kernels: mounting relative to the spacecraft frame, internal
/// model, and what was not used.
#[derive(Debug)]
pub struct SpiceCamera {
    pub mounting: Mounting,
    pub internal: Box<dyn CameraModel>,
    /// The frame the mounting is relative to.
    pub spacecraft_frame: String,
    pub notes: Vec<String>,
}

/// Reads the camera of instrument `instrument` (or the one instrument with an FOV) from the
/// text kernels `files`; the mounting is the TK chain from its FOV frame up to
/// `spacecraft_frame` (or to the first frame that is not TK, or is a TK frame fixed to a
/// frame the kernels do not define).
pub fn read(
    files: &[PathBuf],
    instrument: Option<i64>,
    spacecraft_frame: Option<&str>,
) -> Result<SpiceCamera, InteropError> {
    let mut pool = Pool::default();
    for f in files {
        let text = std::fs::read_to_string(f)
            .map_err(|e| InteropError::input(f, format!("cannot read: {e}")))?;
        pool.load(&text, f)?;
    }
    let all = files
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let where_ = PathBuf::from(&all);
    let id = match instrument {
        Some(i) => i,
        None => {
            let ids: Vec<i64> = pool
                .vars
                .keys()
                .filter_map(|k| {
                    k.strip_prefix("INS")?
                        .strip_suffix("_FOV_FRAME")?
                        .parse()
                        .ok()
                })
                .collect();
            match ids.as_slice() {
                [one] => *one,
                [] => {
                    return Err(InteropError::missing(
                        &where_,
                        "INS<id>_FOV_FRAME",
                        "the instrument and its frame (an IK)",
                    ))
                }
                many => {
                    return Err(InteropError::input(
                        &where_,
                        format!("several instruments {many:?}: choose one with --instrument-id"),
                    ))
                }
            }
        }
    };
    let ins = format!("INS{id}");
    let frame = pool.text(&format!("{ins}_FOV_FRAME")).ok_or_else(|| {
        InteropError::missing(
            &where_,
            format!("{ins}_FOV_FRAME"),
            "the instrument's frame",
        )
    })?;
    let (mounting, sc) = mounting(&pool, &frame, spacecraft_frame, &where_)?;
    let (internal, notes) = internal_model(&pool, &ins, &where_)?;
    Ok(SpiceCamera {
        mounting,
        internal,
        spacecraft_frame: sc,
        notes,
    })
}

/// The rotation camera frame → spacecraft frame along the TK chain, as a mounting.
fn mounting(
    pool: &Pool,
    frame: &str,
    stop: Option<&str>,
    at: &Path,
) -> Result<(Mounting, String), InteropError> {
    let mut to_parent = Matrix3::identity();
    let mut name = frame.to_string();
    for _ in 0..32 {
        if Some(name.as_str()) == stop {
            break;
        }
        let Some(id) = pool.number(&format!("FRAME_{name}")) else {
            if name == frame {
                return Err(InteropError::missing(
                    at,
                    format!("FRAME_{name}"),
                    "the camera frame's id (an FK)",
                ));
            }
            break;
        };
        let id = id as i64;
        if pool.number(&format!("FRAME_{id}_CLASS")) != Some(4.0) {
            if name == frame {
                return Err(InteropError::input(
                    at,
                    format!("frame {name} is not a fixed-offset (TK, class 4) frame"),
                ));
            }
            break;
        }
        let rel = pool
            .text(&format!("TKFRAME_{id}_RELATIVE"))
            .ok_or_else(|| {
                InteropError::missing(
                    at,
                    format!("TKFRAME_{id}_RELATIVE"),
                    "the frame the camera frame is fixed to",
                )
            })?;
        // A TK frame fixed to a frame these kernels do not define (J2000, say) is the
        // spacecraft frame itself (as the placeholder navcal writes), not a mount.
        if name != frame && stop.is_none() && pool.number(&format!("FRAME_{rel}")).is_none() {
            break;
        }
        to_parent = tk_rotation(pool, id, at)? * to_parent;
        name = rel;
    }
    let m = to_parent.transpose();
    let mounting = Mounting::from_matrix(&m).ok_or_else(|| {
        InteropError::input(at, format!("the rotation from {name} to {frame} has roll ±90°: no pitch/roll/yaw mounting (docs/spec.md §2)"))
    })?;
    Ok((mounting, name))
}

/// TK frame → RELATIVE frame rotation of frame `id`.
fn tk_rotation(pool: &Pool, id: i64, at: &Path) -> Result<Matrix3<f64>, InteropError> {
    let spec = pool
        .text(&format!("TKFRAME_{id}_SPEC"))
        .unwrap_or_default()
        .to_ascii_uppercase();
    match spec.as_str() {
        "MATRIX" => {
            let v = pool.numbers(
                &format!("TKFRAME_{id}_MATRIX"),
                Some(9),
                "the frame's rotation",
                at,
            )?;
            Ok(Matrix3::from_column_slice(&v))
        }
        "ANGLES" => {
            let a = pool.numbers(
                &format!("TKFRAME_{id}_ANGLES"),
                Some(3),
                "the frame's rotation",
                at,
            )?;
            let axes = pool.numbers(
                &format!("TKFRAME_{id}_AXES"),
                Some(3),
                "the frame's rotation",
                at,
            )?;
            let units = pool
                .text(&format!("TKFRAME_{id}_UNITS"))
                .unwrap_or_default()
                .to_ascii_uppercase();
            let k = match units.as_str() {
                "DEGREES" => std::f64::consts::PI / 180.0,
                "RADIANS" => 1.0,
                "ARCSECONDS" => std::f64::consts::PI / 180.0 / 3600.0,
                "" => {
                    return Err(InteropError::missing(
                        at,
                        format!("TKFRAME_{id}_UNITS"),
                        "the unit of the angles",
                    ))
                }
                u => {
                    return Err(InteropError::input(
                        at,
                        format!(
                            "TKFRAME_{id}_UNITS = '{u}': navcal reads DEGREES, RADIANS, ARCSECONDS"
                        ),
                    ))
                }
            };
            // SPICE's [θ]_i are frame rotations; TK → RELATIVE is [a1]_x1 [a2]_x2 [a3]_x3.
            let mut r = Matrix3::identity();
            for (angle, axis) in a.iter().zip(&axes) {
                r *= frame_rotation(*axis as i64, angle * k).ok_or_else(|| {
                    InteropError::input(
                        at,
                        format!("TKFRAME_{id}_AXES: axis {axis} is not 1, 2 or 3"),
                    )
                })?;
            }
            Ok(r)
        }
        "" => Err(InteropError::missing(
            at,
            format!("TKFRAME_{id}_SPEC"),
            "how the frame's rotation is given",
        )),
        other => Err(InteropError::input(
            at,
            format!("TKFRAME_{id}_SPEC = '{other}': navcal reads MATRIX and ANGLES"),
        )),
    }
}

/// SPICE's `[θ]_axis`: the frame rotation (navcal's `Ry` is `[θ]_2`, its `Rx(θ)` is `[−θ]_1`).
fn frame_rotation(axis: i64, t: f64) -> Option<Matrix3<f64>> {
    use navcal_models::frames::{rx, ry, rz};
    match axis {
        1 => Some(rx(-t)),
        2 => Some(ry(t)),
        3 => Some(rz(t).transpose()),
        _ => None,
    }
}

fn detector(pool: &Pool, ins: &str, at: &Path) -> Result<Detector, InteropError> {
    let n = |k: &str, why: &str| -> Result<f64, InteropError> {
        Ok(pool.numbers(&format!("{ins}_{k}"), Some(1), why, at)?[0])
    };
    let w = n("PIXEL_SAMPLES", "the detector width")?;
    let h = n("PIXEL_LINES", "the detector height")?;
    let pitch = match pool.get(&format!("{ins}_PIXEL_SIZE")) {
        Some(_) => n("PIXEL_SIZE", "the pixel pitch, mm")?,
        None => n(
            "PIXEL_PITCH",
            "the pixel pitch, mm (PIXEL_SIZE or PIXEL_PITCH)",
        )?,
    };
    let ok = |v: f64| v.fract() == 0.0 && (1.0..1e6).contains(&v);
    if !(ok(w) && ok(h) && pitch > 0.0) {
        return Err(InteropError::input(at, format!("{ins}: PIXEL_SAMPLES = {w}, PIXEL_LINES = {h}, pixel size {pitch} mm do not make a detector")));
    }
    Ok(Detector {
        width: w as u32,
        height: h as u32,
        pixel_pitch_mm: pitch,
    })
}

/// The internal model: navcal's own keywords when present (exact), else a pinhole from the
/// standard ones.
fn internal_model(
    pool: &Pool,
    ins: &str,
    at: &Path,
) -> Result<(Box<dyn CameraModel>, Vec<String>), InteropError> {
    let det = detector(pool, ins, at)?;
    let mut notes = Vec::new();
    if let Some(kind) = pool.text(&format!("{ins}_NAVCAL_MODEL")) {
        let prefix = format!("{ins}_NAVCAL_");
        let mut obj = serde_json::Map::new();
        obj.insert("model".into(), kind.clone().into());
        obj.insert(
            "detector".into(),
            serde_json::to_value(det).map_err(|e| InteropError::Usage(e.to_string()))?,
        );
        for (k, (vals, _)) in &pool.vars {
            let Some(field) = k.strip_prefix(&prefix) else {
                continue;
            };
            if field == "MODEL" {
                continue;
            }
            let json = |v: &PoolValue| match v {
                PoolValue::Number(x) if x.fract() == 0.0 && x.abs() < 9e15 => {
                    serde_json::Value::from(*x as i64)
                }
                PoolValue::Number(x) => serde_json::Value::from(*x),
                PoolValue::Text(t) => serde_json::Value::from(t.clone()),
            };
            let value = if matches!(field, "AX" | "AY") {
                serde_json::Value::Array(vals.iter().map(json).collect())
            } else {
                vals.first().map(json).unwrap_or(serde_json::Value::Null)
            };
            obj.insert(field.to_ascii_lowercase(), value);
        }
        let model: Box<dyn CameraModel> = serde_json::from_value(serde_json::Value::Object(obj))
            .map_err(|e| {
                InteropError::input(
                    at,
                    format!("{ins}_NAVCAL_*: not a navcal `{kind}` model: {e}"),
                )
            })?;
        return Ok((model, notes));
    }
    let f = pool.numbers(
        &format!("{ins}_FOCAL_LENGTH"),
        Some(1),
        "the focal length, mm",
        at,
    )?[0];
    if !(f.is_finite() && f > 0.0) {
        return Err(InteropError::input(
            at,
            format!("{ins}_FOCAL_LENGTH = {f} mm must be > 0"),
        ));
    }
    let (x0, y0) = match pool.get(&format!("{ins}_CCD_CENTER")) {
        Some(_) => {
            let c = pool.numbers(
                &format!("{ins}_CCD_CENTER"),
                Some(2),
                "the principal point",
                at,
            )?;
            det.centred(c[0], c[1])
        }
        None => {
            notes.push(format!(
                "no {ins}_CCD_CENTER: the principal point starts at the detector centre"
            ));
            (0.0, 0.0)
        }
    };
    for k in ["OD_K", "OD_P", "OD_T"] {
        if pool.get(&format!("{ins}_{k}")).is_some() {
            notes.push(format!("{ins}_{k} is not navcal's keyword set (no NAVCAL_MODEL): the start is a pinhole without it, which `calibrate` then solves"));
        }
    }
    Ok((Box::new(Pinhole::new(det, f, x0, y0)), notes))
}
