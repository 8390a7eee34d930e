//! The pointing-angle polynomial (docs/spec.md §3.3, the paper's eq. 11): `tx = Σ ax_k m_k`,
//! `ty = Σ ay_k m_k` over the monomials `m_k` of the centred pixel coordinates.
//!
//! Term order generalises eq. 11 to total degrees 1..=5: ascending total degree; degree 0
//! and 1 are `1, x, y`; within degree `d ≥ 2` first the mixed terms with decreasing power
//! of x (`x^{d−1}y, …, xy^{d−1}`), then `x^d`, then `y^d`. Degree 3 is exactly
//! `(1, x, y, xy, x², y², x²y, xy², x³, y³)`. Because every degree's list extends the
//! previous one, all degrees share one exponent table ([`EXPONENTS`]).
//!
//! Coefficients are stored on scaled coordinates `u = x/hx`, `v = y/hy` (`(hx, hy)` the
//! detector half-size), so the monomials stay in [−1, 1] and the normal matrix of the
//! internal solve is well conditioned; [`PointingPolynomial::raw_coefficients`] and
//! [`PointingPolynomial::from_raw`] convert to and from the paper's raw centred-pixel
//! convention of table 3.

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use super::registry::ModelKind;
use super::{CameraModel, DisplayUnit, LinearDesign, ModelError};
use crate::frames::Detector;
use navcal_estimator::Parameter;

/// Highest supported total degree.
pub const MAX_DEGREE: u32 = 5;

/// The supported total degrees (`--degree`, `polynomial-N`).
pub const DEGREES: std::ops::RangeInclusive<u32> = 1..=MAX_DEGREE;

/// Exponents `(i, j)` of `x^i y^j` in term order, for the highest degree; degree `d` uses
/// the first [`n_terms`]`(d)` entries.
pub const EXPONENTS: [(u32, u32); 21] = [
    (0, 0),
    (1, 0),
    (0, 1),
    // degree 2
    (1, 1),
    (2, 0),
    (0, 2),
    // degree 3
    (2, 1),
    (1, 2),
    (3, 0),
    (0, 3),
    // degree 4
    (3, 1),
    (2, 2),
    (1, 3),
    (4, 0),
    (0, 4),
    // degree 5
    (4, 1),
    (3, 2),
    (2, 3),
    (1, 4),
    (5, 0),
    (0, 5),
];

/// Number of terms of a polynomial of total degree `degree` (per axis).
pub const fn n_terms(degree: u32) -> usize {
    ((degree as usize + 1) * (degree as usize + 2)) / 2
}

/// Exponents `(i, j)` of `x^i y^j` of each term of a degree-`degree` polynomial, in term
/// order. Empty for an unsupported degree.
pub fn exponents(degree: u32) -> Vec<(u32, u32)> {
    if !(1..=MAX_DEGREE).contains(&degree) {
        return Vec::new();
    }
    EXPONENTS[..n_terms(degree)].to_vec()
}

fn check_degree(degree: u32) -> Result<(), ModelError> {
    if DEGREES.contains(&degree) {
        Ok(())
    } else {
        Err(ModelError::Degree {
            kind: "polynomial",
            got: Some(degree),
            range: format!("{}..={}", DEGREES.start(), DEGREES.end()),
        })
    }
}

fn check_detector(d: &Detector) -> Result<(), ModelError> {
    // The scaling divides by (W−1)/2 and (H−1)/2.
    if d.width < 2 || d.height < 2 {
        return Err(ModelError::Invalid(format!(
            "polynomial: detector {}x{} must be at least 2x2",
            d.width, d.height
        )));
    }
    if !(d.pixel_pitch_mm.is_finite() && d.pixel_pitch_mm > 0.0) {
        return Err(ModelError::Invalid(format!(
            "polynomial: pixel_pitch_mm = {} must be finite and > 0",
            d.pixel_pitch_mm
        )));
    }
    Ok(())
}

/// Scaled monomials of degree `degree` at scaled coordinates `(u, v)`, written into
/// `out[..n_terms(degree)]`. The cubic (the paper's model, the hot path of the internal
/// fold) is written out; other degrees go through the power tables.
#[inline]
pub fn monomials_scaled(degree: u32, u: f64, v: f64, out: &mut [f64]) {
    if degree == 3 {
        let (uu, vv, uv) = (u * u, v * v, u * v);
        out[..10].copy_from_slice(&[1.0, u, v, uv, uu, vv, uu * v, u * vv, uu * u, vv * v]);
        return;
    }
    let n = n_terms(degree);
    let pu = powers(u);
    let pv = powers(v);
    for (o, &(i, j)) in out[..n].iter_mut().zip(&EXPONENTS[..n]) {
        *o = pu[i as usize] * pv[j as usize];
    }
}

#[inline]
fn powers(u: f64) -> [f64; MAX_DEGREE as usize + 1] {
    let u2 = u * u;
    let u3 = u2 * u;
    [1.0, u, u2, u3, u2 * u2, u3 * u2]
}

/// Pointing-angle polynomial of total degree 1..=5.
///
/// Build it with [`PointingPolynomial::new`], [`PointingPolynomial::from_scaled`] or
/// [`PointingPolynomial::from_raw`] (deserialisation validates the same way); the fields
/// are public for the solvers, which must keep `degree` in 1..=5 and `n_terms(degree)`
/// coefficients per axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PointingPolynomialFile")]
pub struct PointingPolynomial {
    pub detector: Detector,
    pub degree: u32,
    /// Coefficients of tx on the scaled monomials (x/hx, y/hy), in term order.
    pub ax: Vec<f64>,
    /// Coefficients of ty on the scaled monomials.
    pub ay: Vec<f64>,
}

/// What a file holds; validated (degree, coefficient counts) into a polynomial.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PointingPolynomialFile {
    detector: Detector,
    degree: u32,
    ax: Vec<f64>,
    ay: Vec<f64>,
}

impl TryFrom<PointingPolynomialFile> for PointingPolynomial {
    type Error = ModelError;

    fn try_from(f: PointingPolynomialFile) -> Result<Self, ModelError> {
        Self::from_scaled(f.detector, f.degree, f.ax, f.ay)
    }
}

impl PointingPolynomial {
    /// A polynomial of the given degree with all coefficients zero.
    pub fn new(detector: Detector, degree: u32) -> Result<Self, ModelError> {
        check_degree(degree)?;
        check_detector(&detector)?;
        let n = n_terms(degree);
        Ok(Self {
            detector,
            degree,
            ax: vec![0.0; n],
            ay: vec![0.0; n],
        })
    }

    /// From coefficients on scaled coordinates (the stored convention).
    pub fn from_scaled(
        detector: Detector,
        degree: u32,
        ax: Vec<f64>,
        ay: Vec<f64>,
    ) -> Result<Self, ModelError> {
        check_degree(degree)?;
        check_detector(&detector)?;
        let n = n_terms(degree);
        for (name, c) in [("ax", &ax), ("ay", &ay)] {
            if c.len() != n {
                return Err(ModelError::Invalid(format!(
                    "polynomial of degree {degree} needs {n} {name} coefficients, got {}",
                    c.len()
                )));
            }
            if let Some(k) = c.iter().position(|v| !v.is_finite()) {
                return Err(ModelError::Invalid(format!(
                    "polynomial: {name}{k} = {} is not finite",
                    c[k]
                )));
            }
        }
        Ok(Self {
            detector,
            degree,
            ax,
            ay,
        })
    }

    /// From coefficients in the paper's convention (table 3): `a_k` multiplies `x^i y^j`
    /// with `x, y` centred pixel coordinates.
    pub fn from_raw(
        detector: Detector,
        degree: u32,
        ax_raw: &[f64],
        ay_raw: &[f64],
    ) -> Result<Self, ModelError> {
        check_degree(degree)?;
        check_detector(&detector)?;
        let f = raw_to_scaled_factors(&detector, degree);
        if ax_raw.len() != f.len() || ay_raw.len() != f.len() {
            return Err(ModelError::Invalid(format!(
                "polynomial of degree {degree} needs {} raw coefficients per axis, got {} and {}",
                f.len(),
                ax_raw.len(),
                ay_raw.len()
            )));
        }
        let scale = |c: &[f64]| c.iter().zip(&f).map(|(a, g)| a * g).collect();
        Self::from_scaled(detector, degree, scale(ax_raw), scale(ay_raw))
    }

    /// Coefficients `(ax, ay)` in the paper's convention (centred pixel units, table 3).
    pub fn raw_coefficients(&self) -> (Vec<f64>, Vec<f64>) {
        let f = raw_to_scaled_factors(&self.detector, self.degree);
        let unscale = |c: &[f64]| c.iter().zip(&f).map(|(a, g)| a / g).collect();
        (unscale(&self.ax), unscale(&self.ay))
    }

    /// Number of terms per axis.
    pub fn n_terms(&self) -> usize {
        n_terms(self.degree)
    }

    /// Scaled coordinates `(u, v) = (x/hx, y/hy)` of pixel `(s, l)`.
    #[inline]
    pub fn scaled(&self, s: f64, l: f64) -> (f64, f64) {
        let (x, y) = self.detector.centred(s, l);
        let (hx, hy) = self.detector.half_size();
        (x / hx, y / hy)
    }

    /// Scaled monomials at pixel `(s, l)` into `out[..n_terms]` (the rows of the internal
    /// solve: both axes share them).
    #[inline]
    pub fn monomials(&self, s: f64, l: f64, out: &mut [f64]) {
        let (u, v) = self.scaled(s, l);
        monomials_scaled(self.degree, u, v, out);
    }
}

/// `hx^i hy^j` per term: scaled coefficient = raw coefficient × factor.
fn raw_to_scaled_factors(d: &Detector, degree: u32) -> Vec<f64> {
    let (hx, hy) = d.half_size();
    EXPONENTS[..n_terms(degree)]
        .iter()
        .map(|&(i, j)| hx.powi(i as i32) * hy.powi(j as i32))
        .collect()
}

crate::register_camera_model!(ModelKind {
    name: "polynomial",
    about: "pointing-angle polynomial of total degree N: --degree N, `polynomial-N` in configs",
    degrees: Some(DEGREES),
    camera_file: false,
    start: start_polynomial,
    default_fixed: &[],
});

/// A polynomial of the same degree is kept; any other model is fitted over the detector
/// (8 px grid), which is how a ground calibration becomes the polynomial's start.
fn start_polynomial(
    from: &dyn CameraModel,
    degree: Option<u32>,
) -> Result<Box<dyn CameraModel>, ModelError> {
    let degree = degree.ok_or(ModelError::Degree {
        kind: "polynomial",
        got: None,
        range: format!("{}..={}", DEGREES.start(), DEGREES.end()),
    })?;
    if from.kind() == "polynomial" && from.values().len() == 2 * n_terms(degree) {
        return Ok(from.clone_box());
    }
    Ok(Box::new(super::fit_polynomial(from, degree, 8)?))
}

impl LinearDesign for PointingPolynomial {
    fn design_len(&self) -> usize {
        self.n_terms()
    }

    fn design_row(&self, s: f64, l: f64, row: &mut [f64]) {
        self.monomials(s, l, row);
    }
}

#[typetag::serde(name = "polynomial")]
impl CameraModel for PointingPolynomial {
    fn kind(&self) -> &'static str {
        "polynomial"
    }

    fn detector(&self) -> &Detector {
        &self.detector
    }

    fn parameters(&self) -> Vec<Parameter> {
        // Every coefficient multiplies a dimensionless scaled monomial, so all are tangents
        // (rad); 1e-6 rad ≈ 0.1 px is a typical calibration change.
        let n = self.n_terms();
        let axis = |name: &'static str| {
            (0..n).map(move |k| Parameter::new(format!("{name}{k}"), "rad", 1e-6, "internal"))
        };
        axis("ax").chain(axis("ay")).collect()
    }

    fn display_units(&self) -> Vec<DisplayUnit> {
        // The calibration JSON holds the coefficients as they are, in arrays `ax`, `ay`.
        let n = self.n_terms();
        let axis = |name: &'static str| {
            (0..n).map(move |k| DisplayUnit::new(format!("{name}[{k}]"), "rad", 1.0))
        };
        axis("ax").chain(axis("ay")).collect()
    }

    fn values(&self) -> Vec<f64> {
        let mut v = self.ax.clone();
        v.extend_from_slice(&self.ay);
        v
    }

    fn set_values(&mut self, v: &[f64]) -> Result<(), ModelError> {
        let n = self.n_terms();
        if v.len() != 2 * n {
            return Err(ModelError::ParameterCount {
                kind: "polynomial",
                got: v.len(),
                want: 2 * n,
            });
        }
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(ModelError::Invalid(format!(
                "polynomial: parameter {k} = {} is not finite",
                v[k]
            )));
        }
        self.ax.copy_from_slice(&v[..n]);
        self.ay.copy_from_slice(&v[n..]);
        Ok(())
    }

    fn tangents(&self, s: f64, l: f64) -> Vector2<f64> {
        let mut m = [0.0; n_terms(MAX_DEGREE)];
        let n = self.n_terms();
        self.monomials(s, l, &mut m);
        let dot = |c: &[f64]| c.iter().zip(&m[..n]).map(|(a, b)| a * b).sum::<f64>();
        Vector2::new(dot(&self.ax), dot(&self.ay))
    }

    fn tangents_with_jacobian(&self, s: f64, l: f64, jac: &mut [f64]) -> Vector2<f64> {
        let n = self.n_terms();
        let (row_x, row_y) = jac[..4 * n].split_at_mut(2 * n);
        self.monomials(s, l, &mut row_x[..n]);
        row_x[n..].fill(0.0);
        row_y[..n].fill(0.0);
        row_y[n..].copy_from_slice(&row_x[..n]);
        let m = &row_x[..n];
        let dot = |c: &[f64]| c.iter().zip(m).map(|(a, b)| a * b).sum::<f64>();
        Vector2::new(dot(&self.ax), dot(&self.ay))
    }

    fn linear_design(&self) -> Option<&dyn LinearDesign> {
        Some(self)
    }

    fn pixel_jacobian(&self, s: f64, l: f64) -> Matrix2<f64> {
        let (u, v) = self.scaled(s, l);
        let (hx, hy) = self.detector.half_size();
        let pu = powers(u);
        let pv = powers(v);
        let n = self.n_terms();
        // ∂(u^i v^j)/∂s = i u^{i−1} v^j / hx, and likewise in l.
        let (mut dxs, mut dxl, mut dys, mut dyl) = (0.0, 0.0, 0.0, 0.0);
        for (k, &(i, j)) in EXPONENTS[..n].iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let du = if i > 0 {
                i as f64 * pu[i - 1] * pv[j]
            } else {
                0.0
            };
            let dv = if j > 0 {
                j as f64 * pu[i] * pv[j - 1]
            } else {
                0.0
            };
            dxs += self.ax[k] * du;
            dxl += self.ax[k] * dv;
            dys += self.ay[k] * du;
            dyl += self.ay[k] * dv;
        }
        Matrix2::new(dxs / hx, dxl / hy, dys / hx, dyl / hy)
    }
}
