//! The PSF-fit centroider (docs/spec.md §14.3, docs/images.md "Centroid accuracy"): a 2-D
//! pixel-integrated Gaussian `m(s, l) = b + F·E(s; s0, σ)·E(l; l0, σ)` (position, flux,
//! width, background) fitted to a stamp of pixels by navcal's own Levenberg–Marquardt.
//!
//! The fit is an ordinary [`Problem`] of `navcal-estimator`: one observation per pixel, one
//! residual row `(m − v)/σ_pix`; the estimator stays camera- and image-agnostic. The
//! evaluator computes the separable axis terms once per column and row of the stamp at
//! each `x`, so a pixel's row costs a product, not two erf calls.
//!
//! σ_s, σ_l come from the covariance at the solution: the inverse normal matrix of the
//! whitened rows times the a posteriori variance factor (χ²/dof), so a noise map that is
//! too optimistic still gives honest σ. With a detector gain the fit is run twice: the
//! second time each pixel's σ includes the photon noise of the first fit's model (not of
//! the data, which would bias bright pixels low).

use navcal_estimator::{
    EvalError, Evaluator, LevenbergMarquardt, Mask, Parameter, Problem, SliceSource, Solver,
    StreamingLinearization,
};

use super::psf::{axis, AxisTerm};

/// One pixel of a stamp: its position, value (ADU, background not removed) and noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampPixel {
    pub s: i64,
    pub l: i64,
    pub value: f64,
    /// σ of the sky and read noise at this pixel (the noise map), ADU.
    pub noise: f64,
    /// σ the fit whitens with (the noise, plus the photon noise of the source on a refit).
    pub sigma: f64,
}

/// Parameters of the PSF model, in this order in the estimator's vector.
pub const PARAMS: [&str; 5] = ["s", "l", "flux", "background", "width"];

/// The least-squares problem of one stamp.
pub struct PsfProblem {
    params: Vec<Parameter>,
    s_min: i64,
    l_min: i64,
    cols: usize,
    rows: usize,
}

impl PsfProblem {
    /// The problem over `pixels` (non-empty), with parameter scales for the stopping rule
    /// from the start `x0 = [s, l, flux, background, width]` and the noise level.
    pub fn new(pixels: &[StampPixel], x0: &[f64; 5], noise: f64) -> Self {
        let s_min = pixels.iter().map(|p| p.s).min().unwrap_or(0);
        let s_max = pixels.iter().map(|p| p.s).max().unwrap_or(0);
        let l_min = pixels.iter().map(|p| p.l).min().unwrap_or(0);
        let l_max = pixels.iter().map(|p| p.l).max().unwrap_or(0);
        let params = vec![
            Parameter::new("s", "px", 1.0, "position"),
            Parameter::new("l", "px", 1.0, "position"),
            Parameter::new("flux", "ADU", x0[2].abs().max(1.0), "photometry"),
            Parameter::new("background", "ADU", noise.max(1e-6), "photometry"),
            Parameter::new("width", "px", 1.0, "shape"),
        ];
        Self {
            params,
            s_min,
            l_min,
            cols: (s_max - s_min + 1) as usize,
            rows: (l_max - l_min + 1) as usize,
        }
    }
}

/// The problem at one `x`: the axis terms of every column and row of the stamp.
pub struct PsfAt {
    flux: f64,
    background: f64,
    s_min: i64,
    l_min: i64,
    ax: Vec<AxisTerm>,
    ay: Vec<AxisTerm>,
}

impl Problem for PsfProblem {
    type Obs = StampPixel;
    type Evaluator<'a> = PsfAt;

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        1
    }

    fn prepare(&self, x: &[f64]) -> Result<PsfAt, EvalError> {
        let width = x[4];
        if !(width > 0.0 && width.is_finite()) {
            return Err(EvalError(format!("PSF width {width} px is not positive")));
        }
        let ax = (0..self.cols)
            .map(|i| axis((self.s_min + i as i64) as f64, x[0], width))
            .collect();
        let ay = (0..self.rows)
            .map(|i| axis((self.l_min + i as i64) as f64, x[1], width))
            .collect();
        Ok(PsfAt {
            flux: x[2],
            background: x[3],
            s_min: self.s_min,
            l_min: self.l_min,
            ax,
            ay,
        })
    }
}

impl PsfAt {
    #[inline]
    fn terms(&self, p: &StampPixel) -> (AxisTerm, AxisTerm) {
        (
            self.ax[(p.s - self.s_min) as usize],
            self.ay[(p.l - self.l_min) as usize],
        )
    }

    /// The model value at a pixel.
    pub fn model(&self, p: &StampPixel) -> f64 {
        let (tx, ty) = self.terms(p);
        self.background + self.flux * tx.e * ty.e
    }
}

impl Evaluator<StampPixel> for PsfAt {
    fn residuals(&mut self, p: &StampPixel, r: &mut [f64]) -> Result<(), EvalError> {
        r[0] = (self.model(p) - p.value) / p.sigma;
        Ok(())
    }

    fn jacobian(
        &mut self,
        p: &StampPixel,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        let (tx, ty) = self.terms(p);
        let w = 1.0 / p.sigma;
        r[0] = (self.background + self.flux * tx.e * ty.e - p.value) * w;
        jac[0] = self.flux * tx.d_centre * ty.e * w;
        jac[1] = self.flux * tx.e * ty.d_centre * w;
        jac[2] = tx.e * ty.e * w;
        jac[3] = w;
        jac[4] = self.flux * (tx.d_sigma * ty.e + tx.e * ty.d_sigma) * w;
        Ok(())
    }
}

/// The result of a PSF fit.
#[derive(Debug, Clone, PartialEq)]
pub struct PsfFit {
    pub s: f64,
    pub l: f64,
    pub flux: f64,
    pub background: f64,
    pub width: f64,
    pub sigma_s: f64,
    pub sigma_l: f64,
    pub sigma_flux: f64,
    /// χ² per degree of freedom at the solution.
    pub reduced_chi2: f64,
    pub iterations: usize,
}

/// Why a fit gave no answer (the star keeps its weighted centroid and is flagged).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitFailure {
    #[error("too few pixels ({0}) for a 5-parameter PSF fit")]
    TooFewPixels(usize),
    #[error("PSF fit did not converge: {0}")]
    NotConverged(String),
    #[error("PSF fit left the stamp or gave a non-physical width/flux")]
    Unphysical,
}

/// The solver every PSF fit uses: LM from a start one pixel or less from the answer.
fn solver() -> LevenbergMarquardt {
    LevenbergMarquardt {
        max_iterations: 60,
        step_tolerance: 1e-10,
        ..LevenbergMarquardt::default()
    }
}

fn solve_once(pixels: &[StampPixel], x0: &[f64; 5], noise: f64) -> Result<PsfFit, FitFailure> {
    let problem = PsfProblem::new(pixels, x0, noise);
    let mut lin = StreamingLinearization::new(&problem, SliceSource::new(pixels));
    let summary = solver()
        .solve(&mut lin, x0, &Mask::all(5))
        .map_err(|e| FitFailure::NotConverged(e.to_string()))?;
    if !summary.termination.is_converged() {
        return Err(FitFailure::NotConverged(summary.termination.to_string()));
    }
    let d = summary
        .diagnostics
        .as_ref()
        .ok_or_else(|| FitFailure::NotConverged("no normals at the solution".into()))?;
    let x = &summary.x;
    let dof = (pixels.len() as f64 - 5.0).max(1.0);
    Ok(PsfFit {
        s: x[0],
        l: x[1],
        flux: x[2],
        background: x[3],
        width: x[4],
        sigma_s: d.std_dev[0],
        sigma_l: d.std_dev[1],
        sigma_flux: d.std_dev[2],
        reduced_chi2: summary.final_cost / dof,
        iterations: summary.iterations,
    })
}

/// Fit the PSF to `pixels` from `x0 = [s, l, flux, background, width]`. `gain` (e⁻/ADU),
/// when known, adds the source's photon noise to each pixel's σ for a second pass.
pub fn fit_psf(
    pixels: &mut [StampPixel],
    x0: [f64; 5],
    gain: Option<f64>,
) -> Result<PsfFit, FitFailure> {
    if pixels.len() < 8 {
        return Err(FitFailure::TooFewPixels(pixels.len()));
    }
    let noise = pixels.iter().map(|p| p.noise).sum::<f64>() / pixels.len() as f64;
    for p in pixels.iter_mut() {
        p.sigma = p.noise.max(1e-9);
    }
    let mut fit = solve_once(pixels, &x0, noise)?;
    if let Some(g) = gain.filter(|g| *g > 0.0) {
        let problem = PsfProblem::new(pixels, &x0, noise);
        let at = problem
            .prepare(&[fit.s, fit.l, fit.flux, fit.background, fit.width])
            .map_err(|_| FitFailure::Unphysical)?;
        for p in pixels.iter_mut() {
            let source = (at.model(p) - fit.background).max(0.0);
            p.sigma = (p.noise * p.noise + source / g).sqrt().max(1e-9);
        }
        let x1 = [fit.s, fit.l, fit.flux, fit.background, fit.width];
        fit = solve_once(pixels, &x1, noise)?;
    }
    let (s_lo, s_hi, l_lo, l_hi) = pixels.iter().fold(
        (i64::MAX, i64::MIN, i64::MAX, i64::MIN),
        |(a, b, c, d), p| (a.min(p.s), b.max(p.s), c.min(p.l), d.max(p.l)),
    );
    let inside = fit.s >= s_lo as f64 - 0.5
        && fit.s <= s_hi as f64 + 0.5
        && fit.l >= l_lo as f64 - 0.5
        && fit.l <= l_hi as f64 + 0.5;
    if !inside
        || fit.flux <= 0.0
        || fit.width.is_nan()
        || fit.width <= 0.05
        || !fit.sigma_s.is_finite()
    {
        return Err(FitFailure::Unphysical);
    }
    Ok(fit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::psf::pixel_fraction;
    use approx::assert_relative_eq;

    fn stamp(s0: f64, l0: f64, flux: f64, bg: f64, width: f64) -> Vec<StampPixel> {
        let mut px = Vec::new();
        for l in 20..=30 {
            for s in 40..=50 {
                let v = bg + flux * pixel_fraction(s as f64, l as f64, s0, l0, width);
                px.push(StampPixel {
                    s,
                    l,
                    value: v,
                    noise: 3.0,
                    sigma: 3.0,
                });
            }
        }
        px
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let px = stamp(45.3, 24.8, 5000.0, 100.0, 1.2);
        let x = [45.1, 25.05, 4500.0, 98.0, 1.1];
        let problem = PsfProblem::new(&px, &x, 3.0);
        for p in px.iter().step_by(7) {
            let mut r = [0.0];
            let mut jac = [0.0; 5];
            problem.jacobian(&x, p, &mut r, &mut jac).unwrap();
            for k in 0..5 {
                let h = 1e-6 * x[k].abs().max(1.0);
                let (mut xp, mut xm) = (x, x);
                xp[k] += h;
                xm[k] -= h;
                let (mut rp, mut rm) = ([0.0], [0.0]);
                problem.residuals(&xp, p, &mut rp).unwrap();
                problem.residuals(&xm, p, &mut rm).unwrap();
                let fd = (rp[0] - rm[0]) / (2.0 * h);
                assert!(
                    (jac[k] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "param {}: analytic {} vs differences {fd}",
                    PARAMS[k],
                    jac[k]
                );
            }
        }
    }

    #[test]
    fn noiseless_star_is_recovered_to_a_micro_pixel() {
        let mut px = stamp(45.3172, 24.8461, 5000.0, 100.0, 1.2);
        let fit = fit_psf(&mut px, [45.0, 25.0, 4000.0, 90.0, 1.0], None).unwrap();
        assert!((fit.s - 45.3172).abs() < 1e-6, "s {}", fit.s);
        assert!((fit.l - 24.8461).abs() < 1e-6, "l {}", fit.l);
        assert_relative_eq!(fit.flux, 5000.0, max_relative = 1e-6);
        assert_relative_eq!(fit.width, 1.2, max_relative = 1e-6);
        assert_relative_eq!(fit.background, 100.0, max_relative = 1e-6);
    }

    #[test]
    fn a_zero_width_start_is_a_failure_value_not_a_panic() {
        let mut px = stamp(45.3, 24.8, 5000.0, 100.0, 1.2);
        assert!(fit_psf(&mut px, [45.0, 25.0, 4000.0, 90.0, 0.0], None).is_err());
        assert_eq!(
            fit_psf(&mut px[..5], [45.0, 25.0, 4000.0, 90.0, 1.0], None),
            Err(FitFailure::TooFewPixels(5))
        );
    }
}
