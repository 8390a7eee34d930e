//! A navcal camera model as OpenCV's pinhole camera with Brown–Conrady distortion: the camera
//! matrix `K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]` and the coefficients
//! `(k1, k2, p1, p2, k3)`, written as OpenCV's `FileStorage` YAML or JSON with the
//! `camera_matrix` and `distortion_coefficients` nodes `cv::calibrateCamera`'s samples write.
//!
//! Conventions. OpenCV's pixel `(u, v)` has integer pixel centres from 0, u along columns, as
//! navcal's `(s, l)` (docs/spec.md §2). OpenCV's camera frame is navcal's turned 180° about the
//! boresight (navcal's image is inverted: `u_C ∝ (−tx, −ty, 1)`), so OpenCV's normalised
//! coordinates `(x', y') = (X/Z, Y/Z)` of a pixel are exactly navcal's tangents `(tx, ty)`:
//! `cv2.undistortPoints` of a navcal pixel gives its tangents. OpenCV distorts ideal → pixel
//! (`x'' = x'(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x'y' + p2 (r² + 2x'²)`, …), where navcal's strict
//! model corrects measured → ideal with its p1, p2 swapped (§3.2), so no coefficient carries over:
//! the OpenCV model is fitted by Gauss-Newton to navcal's tangents over the detector, its
//! residual in pixels measured both ways (OpenCV's forward projection, and the undistortion
//! of each pixel, by Newton's method), and a model OpenCV cannot represent to the tolerance is
//! an error stating the residual, unless the caller allows it.

use std::path::Path;

use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use navcal_models::CameraModel;

use crate::error::InteropError;
use crate::lsq;
use crate::sample::{check_grid, fit_grid};

/// OpenCV's camera: `fx, fy, cx, cy` (px) and `k1, k2, p1, p2, k3`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct OpenCvCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
    /// Rotation γ (rad) of OpenCV's camera frame about the boresight relative to navcal's:
    /// a navcal direction is `Rz(γ)` times the OpenCV one. A detector turned on its mount
    /// (the strict model's κ) needs it; OpenCV's camera matrix has no rotation, so it is
    /// written as the `rectification_matrix` `cv2.undistortPoints` takes as `R`.
    pub rotation_rad: f64,
}

/// Fit residuals over the check grid, px.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct OpenCvReport {
    /// OpenCV's projection of navcal's tangents against the pixel.
    pub max_px: f64,
    pub rms_px: f64,
    /// OpenCV's undistortion of each pixel against navcal's tangents, times the focal length.
    pub undistort_max_px: f64,
    pub undistort_rms_px: f64,
    pub check_points: usize,
}

impl OpenCvCamera {
    fn params(&self) -> [f64; 10] {
        [
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.k1,
            self.k2,
            self.p1,
            self.p2,
            self.k3,
            self.rotation_rad,
        ]
    }

    fn with_params(&self, p: &[f64]) -> Self {
        Self {
            fx: p[0],
            fy: p[1],
            cx: p[2],
            cy: p[3],
            k1: p[4],
            k2: p[5],
            p1: p[6],
            p2: p[7],
            k3: p[8],
            rotation_rad: p[9],
            ..*self
        }
    }

    /// Distorted normalised coordinates of ideal ones (OpenCV's model).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// `∂(xd, yd)/∂(x, y)` of [`Self::distort`].
    fn distort_jacobian(&self, x: f64, y: f64) -> Matrix2<f64> {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let (p1, p2) = (self.p1, self.p2);
        let cross = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
        Matrix2::new(
            radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x,
            cross,
            cross,
            radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x,
        )
    }

    /// OpenCV's ideal normalised coordinates of navcal tangents (the frame turned by −γ).
    pub fn from_tangents(&self, tx: f64, ty: f64) -> (f64, f64) {
        let (sg, cg) = self.rotation_rad.sin_cos();
        (cg * tx + sg * ty, -sg * tx + cg * ty)
    }

    /// navcal tangents of OpenCV's ideal normalised coordinates (`R` applied).
    pub fn to_tangents(&self, x: f64, y: f64) -> (f64, f64) {
        let (sg, cg) = self.rotation_rad.sin_cos();
        (cg * x - sg * y, sg * x + cg * y)
    }

    /// The pixel of ideal normalised coordinates (`cv2.projectPoints` without pose).
    pub fn project(&self, x: f64, y: f64) -> (f64, f64) {
        let (xd, yd) = self.distort(x, y);
        (self.fx * xd + self.cx, self.fy * yd + self.cy)
    }

    /// Ideal normalised coordinates of a pixel, by Newton's method on [`Self::project`]
    /// (what `cv2.undistortPoints` approximates by fixed-point iterations).
    pub fn undistort(&self, s: f64, l: f64) -> (f64, f64) {
        let mut p = Vector2::new((s - self.cx) / self.fx, (l - self.cy) / self.fy);
        for _ in 0..50 {
            let (ps, pl) = self.project(p.x, p.y);
            let j = self.distort_jacobian(p.x, p.y);
            let j = Matrix2::new(
                self.fx * j[(0, 0)],
                self.fx * j[(0, 1)],
                self.fy * j[(1, 0)],
                self.fy * j[(1, 1)],
            );
            let Some(ji) = j.try_inverse() else { break };
            let d = ji * Vector2::new(s - ps, l - pl);
            p += d;
            if d.norm() < 1e-16 {
                break;
            }
        }
        (p.x, p.y)
    }

    /// Residual rows (pixel predicted − pixel) and their Jacobian at the fit points.
    fn linearise(&self, pts: &[(f64, f64, f64, f64)]) -> (DMatrix<f64>, DVector<f64>) {
        let mut j = DMatrix::zeros(2 * pts.len(), 10);
        let mut r = DVector::zeros(2 * pts.len());
        for (i, &(s, l, tx, ty)) in pts.iter().enumerate() {
            let (x, y) = self.from_tangents(tx, ty);
            let r2 = x * x + y * y;
            let (xd, yd) = self.distort(x, y);
            r[2 * i] = self.fx * xd + self.cx - s;
            r[2 * i + 1] = self.fy * yd + self.cy - l;
            let (fx, fy) = (self.fx, self.fy);
            // ∂(x, y)/∂γ = (y, −x), through the distortion.
            let dd = self.distort_jacobian(x, y) * Vector2::new(y, -x);
            let rows = [
                [
                    xd,
                    0.0,
                    1.0,
                    0.0,
                    fx * x * r2,
                    fx * x * r2 * r2,
                    fx * 2.0 * x * y,
                    fx * (r2 + 2.0 * x * x),
                    fx * x * r2 * r2 * r2,
                    fx * dd.x,
                ],
                [
                    0.0,
                    yd,
                    0.0,
                    1.0,
                    fy * y * r2,
                    fy * y * r2 * r2,
                    fy * (r2 + 2.0 * y * y),
                    fy * 2.0 * x * y,
                    fy * y * r2 * r2 * r2,
                    fy * dd.y,
                ],
            ];
            for (k, row) in rows.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    j[(2 * i + k, c)] = *v;
                }
            }
        }
        (j, r)
    }

    /// The `FileStorage` text: YAML (`%YAML:1.0`) or JSON, as `json` says.
    pub fn file_storage(&self, json: bool, report: &OpenCvReport, source: &str) -> String {
        let k = [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0];
        let d = [self.k1, self.k2, self.p1, self.p2, self.k3];
        let (sg, cg) = self.rotation_rad.sin_cos();
        let rot = [cg, -sg, 0.0, sg, cg, 0.0, 0.0, 0.0, 1.0];
        let num = |v: f64| format!("{v:.16e}");
        let list = |v: &[f64]| v.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", ");
        if json {
            let m = |rows: usize, cols: usize, v: &[f64]| {
                format!("{{\n        \"type_id\": \"opencv-matrix\",\n        \"rows\": {rows},\n        \"cols\": {cols},\n        \"dt\": \"d\",\n        \"data\": [ {} ]\n    }}", list(v))
            };
            format!(
                "{{\n    \"image_width\": {},\n    \"image_height\": {},\n    \"camera_matrix\": {},\n    \"distortion_coefficients\": {},\n    \"rectification_matrix\": {},\n    \"navcal_source\": \"{}\",\n    \"navcal_fit_max_px\": {},\n    \"navcal_fit_rms_px\": {},\n    \"navcal_undistort_max_px\": {}\n}}\n",
                self.width, self.height, m(3, 3, &k), m(1, 5, &d), m(3, 3, &rot), source.replace('"', "'"),
                num(report.max_px), num(report.rms_px), num(report.undistort_max_px)
            )
        } else {
            let m = |rows: usize, cols: usize, v: &[f64]| {
                format!(
                    "!!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]",
                    list(v)
                )
            };
            format!(
                "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\ncamera_matrix: {}\ndistortion_coefficients: {}\nrectification_matrix: {}\nnavcal_source: \"{}\"\nnavcal_fit_max_px: {}\nnavcal_fit_rms_px: {}\nnavcal_undistort_max_px: {}\n",
                self.width, self.height, m(3, 3, &k), m(1, 5, &d), m(3, 3, &rot), source.replace('"', "'"),
                num(report.max_px), num(report.rms_px), num(report.undistort_max_px)
            )
        }
    }

    /// Writes the `FileStorage` file atomically: JSON for a `.json` path, YAML otherwise.
    pub fn write(
        &self,
        path: &Path,
        report: &OpenCvReport,
        source: &str,
    ) -> Result<(), InteropError> {
        let json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        navcal_io::atomic::write_atomic(path, self.file_storage(json, report, source)).map_err(
            |source| InteropError::Write {
                path: path.to_path_buf(),
                source,
            },
        )
    }
}

/// Fits OpenCV's model to `model`; `max_error_px` is the tolerance both ways, and with
/// `allow_residual` a model beyond it is returned anyway (with its report).
pub fn fit(
    model: &dyn CameraModel,
    max_error_px: f64,
    allow_residual: bool,
) -> Result<(OpenCvCamera, OpenCvReport), InteropError> {
    let det = *model.detector();
    let pts: Vec<(f64, f64, f64, f64)> = fit_grid(&det)
        .into_iter()
        .map(|(s, l)| {
            let t = model.tangents(s, l);
            (s, l, t.x, t.y)
        })
        .collect();
    // Start: the pinhole of the centre's scale, then Gauss-Newton (the problem is nearly
    // linear: a handful of steps).
    let f = model.focal_px();
    let (cs, cl) = det.uncentred(0.0, 0.0);
    let t0 = model.tangents(cs, cl);
    let mut cam = OpenCvCamera {
        width: det.width,
        height: det.height,
        fx: f,
        fy: f,
        cx: cs - f * t0.x,
        cy: cl - f * t0.y,
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        k3: 0.0,
        rotation_rad: 0.0,
    };
    for _ in 0..30 {
        let (j, r) = cam.linearise(&pts);
        let step = lsq::solve(&j, &(-r))
            .ok_or_else(|| InteropError::Usage("the OpenCV fit is rank deficient".into()))?;
        let p: Vec<f64> = cam
            .params()
            .iter()
            .zip(step.iter())
            .map(|(a, d)| a + d)
            .collect();
        cam = cam.with_params(&p);
        if step.iter().take(4).all(|d| d.abs() < 1e-12) {
            break;
        }
    }
    let report = check(&cam, model);
    let worst = report.max_px.max(report.undistort_max_px);
    // A NaN residual is beyond any tolerance.
    let within = worst <= max_error_px;
    if !within && !allow_residual {
        return Err(InteropError::NotRepresentable {
            format: "OpenCV's (k1, k2, p1, p2, k3) model",
            max_px: worst,
            rms_px: report.rms_px.max(report.undistort_rms_px),
            tolerance_px: max_error_px,
            hint: format!(
                "the navcal `{}` model has terms OpenCV has no coefficient for; write it anyway with --allow-residual",
                model.kind()
            ),
        });
    }
    Ok((cam, report))
}

/// The residuals of `cam` against `model` over the check grid.
pub fn check(cam: &OpenCvCamera, model: &dyn CameraModel) -> OpenCvReport {
    let grid = check_grid(model.detector());
    let f = model.focal_px();
    let mut fwd = Vec::with_capacity(grid.len());
    let mut inv = Vec::with_capacity(grid.len());
    for &(s, l) in &grid {
        let t = model.tangents(s, l);
        let (x, y) = cam.from_tangents(t.x, t.y);
        let (ps, pl) = cam.project(x, y);
        fwd.push((ps - s).hypot(pl - l));
        let (ux, uy) = cam.undistort(s, l);
        let (tx, ty) = cam.to_tangents(ux, uy);
        inv.push((tx - t.x).hypot(ty - t.y) * f);
    }
    let (rms_px, max_px) = lsq::rms_max(fwd);
    let (undistort_rms_px, undistort_max_px) = lsq::rms_max(inv);
    OpenCvReport {
        max_px,
        rms_px,
        undistort_max_px,
        undistort_rms_px,
        check_points: grid.len(),
    }
}
