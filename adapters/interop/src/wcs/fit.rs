//! A navcal calibration and one image's attitude as a TAN-SIP WCS: the reference point is
//! where the camera's optical axis (+z of the camera frame, docs/spec.md §2) meets the
//! detector, so the gnomonic plane of the WCS is the camera's tangent plane rotated, and a
//! navcal polynomial of degree d is exactly a SIP of order d; the strict model is fitted.
//!
//! The forward polynomials are fitted by linear least squares over [`crate::sample::fit_grid`]
//! (the linear part becomes CD, the rest CD⁻¹ times it A and B), the inverse AP, BP likewise
//! on the forward map's output; both are checked on the denser [`crate::sample::check_grid`]
//! against navcal's own inertial line of sight (eq. 13). The lowest order that meets the
//! tolerance is written; none meeting it is an error stating the residual.

use nalgebra::{DMatrix, DVector, Matrix2, Vector3};
use navcal_io::calib_file::Calibration;
use navcal_models::frames::Attitude;

use super::{crval_of, exponents, gnomonic, Sip, TanSip};
use crate::error::InteropError;
use crate::lsq;
use crate::sample::{angle, check_grid, fit_grid};

/// Highest SIP order tried.
pub const MAX_ORDER: u32 = 7;

/// What to fit.
#[derive(Clone, Copy, Debug)]
pub struct SipOptions {
    /// The forward order; `None`: the lowest of 2..=[`MAX_ORDER`] that meets the tolerance.
    pub order: Option<u32>,
    /// Largest error allowed anywhere on the detector, px (forward and inverse).
    pub max_error_px: f64,
}

impl Default for SipOptions {
    fn default() -> Self {
        Self {
            order: None,
            max_error_px: 0.01,
        }
    }
}

/// How well the WCS reproduces navcal's model over the check grid, px.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SipReport {
    pub order: u32,
    pub inverse_order: u32,
    pub max_px: f64,
    pub rms_px: f64,
    pub inverse_max_px: f64,
    pub inverse_rms_px: f64,
    pub check_points: usize,
}

/// Camera → inertial rotation `A(q)ᵀ Mᵀ` of a calibration at an attitude.
fn camera_to_inertial(calib: &Calibration, attitude: &Attitude) -> nalgebra::Matrix3<f64> {
    attitude.matrix().transpose() * calib.mounting().matrix().transpose()
}

/// Fits the TAN-SIP WCS of `calib` for an image taken at `attitude`.
pub fn fit(
    calib: &Calibration,
    attitude: &Attitude,
    opts: SipOptions,
) -> Result<(TanSip, SipReport), InteropError> {
    let model = calib.internal.as_ref();
    let det = *model.detector();
    let r = camera_to_inertial(calib, attitude);
    // The optical axis's pixel; a model whose axis does not project (far off the detector)
    // uses the detector centre instead (then a polynomial needs a higher order).
    let (sc, lc) = model
        .project(&Vector3::z())
        .map(|p| (p.x, p.y))
        .unwrap_or_else(|_| det.uncentred(0.0, 0.0));
    let c = r * model.line_of_sight(sc, lc);
    let mut wcs = TanSip {
        size: Some((det.width, det.height)),
        crpix: [sc + 1.0, lc + 1.0],
        crval_deg: crval_of(&c),
        cd: Matrix2::identity(),
        sip: None,
        inverse: None,
    };
    let frame = wcs.frame();
    let project = |s: f64, l: f64| {
        gnomonic(&frame, &(r * model.line_of_sight(s, l))).ok_or_else(|| {
            InteropError::Usage(format!(
                "pixel ({s}, {l}) looks more than 90° from the reference direction: no gnomonic WCS"
            ))
        })
    };
    let mut uv = Vec::new();
    let mut xi = Vec::new();
    for (s, l) in fit_grid(&det) {
        uv.push(wcs.offsets(s, l));
        xi.push(project(s, l)?);
    }
    let scale = det.width.max(det.height) as f64 / 2.0;
    let focal = model.focal_px();
    let orders: Vec<u32> = match opts.order {
        Some(o) if (2..=MAX_ORDER).contains(&o) => vec![o],
        Some(o) => {
            return Err(InteropError::Usage(format!(
                "SIP order {o} is outside 2..={MAX_ORDER}"
            )))
        }
        None => (2..=MAX_ORDER).collect(),
    };
    let check = check_grid(&det);
    let truth: Vec<Vector3<f64>> = check
        .iter()
        .map(|&(s, l)| calib.line_of_sight_inertial(s, l, attitude))
        .collect();
    let mut best: Option<(f64, f64, u32)> = None;
    for &order in &orders {
        let (cd, a, b) = fit_forward(&uv, &xi, order, scale)?;
        wcs.cd = cd;
        wcs.sip = Some([a, b]);
        let (rms, max) = lsq::rms_max(
            check
                .iter()
                .zip(&truth)
                .map(|(&(s, l), t)| angle(&wcs.pixel_to_world(s, l), t) * focal),
        );
        if max <= opts.max_error_px {
            let (inv, inverse_order, irms, imax) =
                fit_inverse(&wcs, &det, scale, order, opts.max_error_px)?;
            wcs.inverse = Some(inv);
            let report = SipReport {
                order,
                inverse_order,
                max_px: max,
                rms_px: rms,
                inverse_max_px: imax,
                inverse_rms_px: irms,
                check_points: check.len(),
            };
            return Ok((wcs, report));
        }
        if best.is_none_or(|(m, _, _)| max < m) {
            best = Some((max, rms, order));
        }
    }
    let (max_px, rms_px, order) = best.unwrap_or((f64::INFINITY, f64::INFINITY, 0));
    Err(InteropError::NotRepresentable {
        format: "a FITS TAN-SIP WCS",
        max_px,
        rms_px,
        tolerance_px: opts.max_error_px,
        hint: format!("best at SIP order {order} of 2..={MAX_ORDER}; allow a larger error with --max-error-px"),
    })
}

/// Design matrix of monomials `(u/h)^p (v/h)^q` for `exps`.
fn design(points: &[(f64, f64)], exps: &[(u32, u32)], h: f64) -> DMatrix<f64> {
    DMatrix::from_fn(points.len(), exps.len(), |r, k| {
        let (u, v) = points[r];
        let (p, q) = exps[k];
        (u / h).powi(p as i32) * (v / h).powi(q as i32)
    })
}

fn solve_axes(
    a: &DMatrix<f64>,
    targets: &[(f64, f64)],
    exps: &[(u32, u32)],
    h: f64,
) -> Result<[Vec<f64>; 2], InteropError> {
    let col =
        |f: fn(&(f64, f64)) -> f64| DVector::from_iterator(targets.len(), targets.iter().map(f));
    let singular = || {
        InteropError::Usage(
            "the SIP fit is rank deficient (detector too small for the order)".into(),
        )
    };
    let x = lsq::solve(a, &col(|t| t.0)).ok_or_else(singular)?;
    let y = lsq::solve(a, &col(|t| t.1)).ok_or_else(singular)?;
    // Back from scaled to raw offsets: the coefficient of u^p v^q is divided by h^(p+q).
    let raw = |c: &DVector<f64>| -> Vec<f64> {
        c.iter()
            .zip(exps)
            .map(|(v, &(p, q))| v / h.powi((p + q) as i32))
            .collect()
    };
    Ok([raw(&x), raw(&y)])
}

/// CD (the linear part) and A, B (CD⁻¹ times the non-linear part) of order `order`.
fn fit_forward(
    uv: &[(f64, f64)],
    xi: &[(f64, f64)],
    order: u32,
    h: f64,
) -> Result<(Matrix2<f64>, Sip, Sip), InteropError> {
    let exps = exponents(1, order);
    let [cx, cy] = solve_axes(&design(uv, &exps, h), xi, &exps, h)?;
    // exps starts (1,0), (0,1).
    let cd = Matrix2::new(cx[0], cx[1], cy[0], cy[1]);
    let inv = cd
        .try_inverse()
        .ok_or_else(|| InteropError::Usage("fitted CD matrix is singular".into()))?;
    let mut a = Vec::new();
    let mut b = Vec::new();
    for (k, &e) in exps.iter().enumerate().skip(2) {
        let d = inv * nalgebra::Vector2::new(cx[k], cy[k]);
        a.push((e, d.x));
        b.push((e, d.y));
    }
    Ok((cd, Sip { order, terms: a }, Sip { order, terms: b }))
}

/// AP, BP of the lowest order from `order` up that inverts the forward SIP of `wcs` to the
/// tolerance; returns them, their order, RMS and maximum error (px).
fn fit_inverse(
    wcs: &TanSip,
    det: &navcal_models::frames::Detector,
    h: f64,
    order: u32,
    tol: f64,
) -> Result<([Sip; 2], u32, f64, f64), InteropError> {
    type Points = Vec<(f64, f64)>;
    let sample = |pts: Points| -> (Points, Points) {
        pts.iter()
            .map(|&(s, l)| {
                let (u, v) = wcs.offsets(s, l);
                let f = wcs.focal(u, v);
                (f, (u - f.0, v - f.1))
            })
            .unzip()
    };
    let (fuv, duv) = sample(fit_grid(det));
    let (cuv, cd) = sample(check_grid(det));
    let mut best = None;
    for inv_order in order..=MAX_ORDER {
        let exps = exponents(0, inv_order);
        let [ax, ay] = solve_axes(&design(&fuv, &exps, h), &duv, &exps, h)?;
        let ap = Sip {
            order: inv_order,
            terms: exps.iter().copied().zip(ax).collect(),
        };
        let bp = Sip {
            order: inv_order,
            terms: exps.iter().copied().zip(ay).collect(),
        };
        let (rms, max) = lsq::rms_max(
            cuv.iter()
                .zip(&cd)
                .map(|(&(uu, vv), &(du, dv))| (ap.eval(uu, vv) - du).hypot(bp.eval(uu, vv) - dv)),
        );
        if max <= tol || inv_order == MAX_ORDER {
            best = Some(([ap, bp], inv_order, rms, max));
            if max <= tol {
                break;
            }
        }
    }
    let (inv, o, rms, max) = best.expect("the loop runs at least once");
    if max > tol {
        return Err(InteropError::NotRepresentable {
            format: "the inverse SIP polynomials (AP, BP)",
            max_px: max,
            rms_px: rms,
            tolerance_px: tol,
            hint: format!("best at order {o}; allow a larger error with --max-error-px"),
        });
    }
    Ok((inv, o, rms, max))
}
