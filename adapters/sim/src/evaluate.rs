//! Accuracy evaluation (docs/spec.md §6, the paper's section 2.3 and eq. 26): check-star angles,
//! the focal-plane error map, and the points of the accuracy-versus-images curve.
//!
//! A calibrated camera is an internal model (`&dyn CameraModel`) plus a [`Mounting`];
//! so is the truth (the true strict model and the true mounting). Angles are computed
//! with `atan2(|a×b|, a·b)`, which is accurate down to zero (an `acos` of the dot product
//! loses everything below ~0.01").

use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;
use navcal_models::projection::inertial_line_of_sight;
use navcal_models::{CameraModel, Mounting, Observation};
use serde::{Deserialize, Serialize};

/// Arcseconds per radian.
pub const ARCSEC_PER_RAD: f64 = 180.0 * 3600.0 / std::f64::consts::PI;

/// Errors of an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("no check observations to evaluate")]
    NoCheckStars,
    #[error("calibrated detector {est:?} differs from the true detector {truth:?}")]
    DetectorMismatch { est: (u32, u32), truth: (u32, u32) },
    #[error("nominal IFOV must be a positive number of radians, got {0}")]
    BadIfov(f64),
    #[error("cannot write `{path}`: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
}

/// Angle between two directions, rad (need not be unit vectors).
pub fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Check-star statistics (arcsec). `mean_arcsec` is eq. 26's Δr.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckStats {
    pub stars: usize,
    pub mean_arcsec: f64,
    pub rms_arcsec: f64,
    pub max_arcsec: f64,
}

/// Angle of each check observation between its calibrated inertial line of sight and its
/// (true) star direction, arcsec, in input order.
pub fn check_star_errors(
    model: &dyn CameraModel,
    mounting: &Mounting,
    check: &[Observation],
) -> Vec<f64> {
    check
        .iter()
        .map(|o| {
            let w = inertial_line_of_sight(model, mounting, &o.attitude, o.s, o.l);
            angle_between(&w, &o.star) * ARCSEC_PER_RAD
        })
        .collect()
}

/// Check rows far from the others: the robust σ per axis of the check-star errors (their
/// median over 1.1774, the median of a 2-D Gaussian error's length in σ) and each row whose
/// error exceeds `k` of it, as (file line, error arcsec, error in σ), worst first. Errors
/// under a milliarcsecond are never far (a fit to rounding would make a tiny σ of them).
pub fn far_check_rows(
    errors: &[f64],
    check: &[Observation],
    k: f64,
) -> (f64, Vec<(u64, f64, f64)>) {
    let mut sorted: Vec<f64> = errors.iter().copied().filter(|e| e.is_finite()).collect();
    if sorted.is_empty() {
        return (f64::NAN, Vec::new());
    }
    sorted.sort_by(f64::total_cmp);
    let sigma = sorted[sorted.len() / 2] / (2.0 * std::f64::consts::LN_2).sqrt();
    let mut far: Vec<(u64, f64, f64)> = errors
        .iter()
        .zip(check)
        .filter(|(e, _)| **e > k * sigma && **e > 1e-3)
        .map(|(e, o)| (o.line, *e, e / sigma))
        .collect();
    far.sort_by(|a, b| b.1.total_cmp(&a.1));
    (sigma, far)
}

/// Check-star metric of docs/spec.md §6 over noise-free check observations.
pub fn check_stars(
    model: &dyn CameraModel,
    mounting: &Mounting,
    check: &[Observation],
) -> Result<CheckStats, EvalError> {
    if check.is_empty() {
        return Err(EvalError::NoCheckStars);
    }
    Ok(CheckStats::from_errors(&check_star_errors(
        model, mounting, check,
    )))
}

impl CheckStats {
    /// The statistics of check-star errors (arcsec); NaN means for none.
    pub fn from_errors(e: &[f64]) -> Self {
        let n = e.len() as f64;
        Self {
            stars: e.len(),
            mean_arcsec: e.iter().sum::<f64>() / n,
            rms_arcsec: (e.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
            max_arcsec: e.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// Focal-plane map statistics, in arcsec and in nominal pixels (arcsec / IFOV).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapStats {
    pub points: usize,
    pub max_arcsec: f64,
    pub rms_arcsec: f64,
    pub mean_arcsec: f64,
    pub max_px: f64,
    pub rms_px: f64,
    pub mean_px: f64,
    pub ifov_arcsec: f64,
}

/// The focal-plane error map of docs/spec.md §6 on the grid of docs/spec.md §7.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FocalPlaneMap {
    /// Grid samples (columns), px.
    pub samples: Vec<f64>,
    /// Grid lines (rows), px.
    pub lines: Vec<f64>,
    /// Angle between true and calibrated ADCS lines of sight, arcsec; row-major:
    /// index `j * samples.len() + i` is `(samples[i], lines[j])`.
    pub error_arcsec: Vec<f64>,
    /// The error vector (calibrated − true) on the true camera's x axis, arcsec
    /// (for arrow plots).
    pub dx_arcsec: Vec<f64>,
    /// The same on the true camera's y axis, arcsec.
    pub dy_arcsec: Vec<f64>,
    pub stats: MapStats,
}

/// Nominal IFOV, rad: pixel pitch / nominal focal length (docs/spec.md §7).
pub fn nominal_ifov_rad(pixel_pitch_mm: f64, nominal_focal_mm: f64) -> f64 {
    pixel_pitch_mm / nominal_focal_mm
}

/// Computes the focal-plane map on `Detector::grid(step)` (docs/spec.md §7: step 8).
pub fn focal_plane_map(
    est: &dyn CameraModel,
    est_mounting: &Mounting,
    truth: &dyn CameraModel,
    true_mounting: &Mounting,
    ifov_rad: f64,
    step: u32,
) -> Result<FocalPlaneMap, EvalError> {
    if !(ifov_rad.is_finite() && ifov_rad > 0.0) {
        return Err(EvalError::BadIfov(ifov_rad));
    }
    let d = *truth.detector();
    let de = est.detector();
    if (de.width, de.height) != (d.width, d.height) {
        return Err(EvalError::DetectorMismatch {
            est: (de.width, de.height),
            truth: (d.width, d.height),
        });
    }
    let grid = d.grid(step);
    let mut samples: Vec<f64> = grid.iter().map(|p| p.0).collect();
    samples.sort_by(f64::total_cmp);
    samples.dedup();
    let lines_n = grid.len() / samples.len();
    let lines: Vec<f64> = (0..lines_n).map(|j| grid[j * samples.len()].1).collect();

    let mt_true = true_mounting.matrix();
    let mt_true_t = mt_true.transpose();
    let m_est_t = est_mounting.matrix().transpose();
    let mut error = Vec::with_capacity(grid.len());
    let mut dx = Vec::with_capacity(grid.len());
    let mut dy = Vec::with_capacity(grid.len());
    for &(s, l) in &grid {
        let w_true = mt_true_t * truth.line_of_sight(s, l);
        let w_est = m_est_t * est.line_of_sight(s, l);
        error.push(angle_between(&w_true, &w_est) * ARCSEC_PER_RAD);
        let diff = mt_true * (w_est - w_true);
        dx.push(diff.x * ARCSEC_PER_RAD);
        dy.push(diff.y * ARCSEC_PER_RAD);
    }
    let n = error.len() as f64;
    let ifov_arcsec = ifov_rad * ARCSEC_PER_RAD;
    let max = error.iter().copied().fold(0.0, f64::max);
    let rms = (error.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    let mean = error.iter().sum::<f64>() / n;
    Ok(FocalPlaneMap {
        samples,
        lines,
        error_arcsec: error,
        dx_arcsec: dx,
        dy_arcsec: dy,
        stats: MapStats {
            points: grid.len(),
            max_arcsec: max,
            rms_arcsec: rms,
            mean_arcsec: mean,
            max_px: max / ifov_arcsec,
            rms_px: rms / ifov_arcsec,
            mean_px: mean / ifov_arcsec,
            ifov_arcsec,
        },
    })
}

impl FocalPlaneMap {
    /// Error at grid node `(i, j)` (sample index, line index), arcsec.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.error_arcsec[j * self.samples.len() + i]
    }

    /// CSV with header `s,l,error_arcsec,error_px,dx_arcsec,dy_arcsec`, one row per grid
    /// node, lines outer.
    pub fn write_csv<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        writeln!(w, "s,l,error_arcsec,error_px,dx_arcsec,dy_arcsec")?;
        let ifov = self.stats.ifov_arcsec;
        for (j, &l) in self.lines.iter().enumerate() {
            for (i, &s) in self.samples.iter().enumerate() {
                let k = j * self.samples.len() + i;
                writeln!(
                    w,
                    "{s},{l},{:.9e},{:.9e},{:.9e},{:.9e}",
                    self.error_arcsec[k],
                    self.error_arcsec[k] / ifov,
                    self.dx_arcsec[k],
                    self.dy_arcsec[k]
                )?;
            }
        }
        Ok(())
    }

    pub fn write_csv_file(&self, path: &Path) -> Result<(), EvalError> {
        let err = |source| EvalError::Write {
            path: path.display().to_string(),
            source,
        };
        let f = navcal_io::atomic::AtomicFile::create(path).map_err(err)?;
        let mut w = std::io::BufWriter::new(f);
        self.write_csv(&mut w).map_err(err)?;
        w.into_inner()
            .map_err(|e| err(e.into_error()))?
            .commit()
            .map_err(err)
    }
}

/// One point of the accuracy-versus-images curve (docs/spec.md §6), arcsec.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccuracyPoint {
    pub images: usize,
    pub map_max_arcsec: f64,
    pub map_rms_arcsec: f64,
    pub map_mean_arcsec: f64,
    pub check_mean_arcsec: f64,
    pub check_rms_arcsec: f64,
    pub check_max_arcsec: f64,
}

impl AccuracyPoint {
    pub fn new(images: usize, map: &MapStats, check: &CheckStats) -> Self {
        Self {
            images,
            map_max_arcsec: map.max_arcsec,
            map_rms_arcsec: map.rms_arcsec,
            map_mean_arcsec: map.mean_arcsec,
            check_mean_arcsec: check.mean_arcsec,
            check_rms_arcsec: check.rms_arcsec,
            check_max_arcsec: check.max_arcsec,
        }
    }
}

/// Image counts of the accuracy curve: 1, 2, 5, 10, 20, 50, … up to `n`, ending with `n`.
pub fn accuracy_image_counts(n: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut decade: usize = 1;
    'outer: loop {
        for m in [1, 2, 5] {
            let Some(c) = decade.checked_mul(m) else {
                break 'outer;
            };
            if c > n {
                break 'outer;
            }
            out.push(c);
        }
        match decade.checked_mul(10) {
            Some(d) => decade = d,
            None => break,
        }
    }
    if n > 0 && out.last() != Some(&n) {
        out.push(n);
    }
    out
}

/// CSV of an accuracy curve: header then one row per point.
pub fn write_accuracy_csv<W: Write>(points: &[AccuracyPoint], mut w: W) -> std::io::Result<()> {
    writeln!(
        w,
        "images,map_max_arcsec,map_rms_arcsec,map_mean_arcsec,check_mean_arcsec,check_rms_arcsec,check_max_arcsec"
    )?;
    for p in points {
        writeln!(
            w,
            "{},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}",
            p.images,
            p.map_max_arcsec,
            p.map_rms_arcsec,
            p.map_mean_arcsec,
            p.check_mean_arcsec,
            p.check_rms_arcsec,
            p.check_max_arcsec
        )?;
    }
    Ok(())
}
