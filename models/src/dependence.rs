//! Parameters that change with temperature and time (docs/spec.md §15): any parameter `p`
//! of a calibration problem may be given a dependence
//! `p(t, T) = p₀ + Σₖ cₖ bₖ(t, T)` whose basis is a polynomial in `(T − T₀)`
//! (GIANT's temperature model of the focal length is degree 1 of it), a polynomial in
//! `(t − t₀)` (drift), a Fourier series `cos kθ, sin kθ` in the orbit phase
//! `θ = 2π (t − t₀)/P`, or their sum. The coefficients are more parameters of the same
//! vector, named after their base (`f.temp1`, `pitch.cos1`) and in their base's group, so a
//! scheme that frees the base frees its terms; their Jacobian columns are the base's times
//! the basis value, `∂r/∂cₖ = ∂r/∂p · bₖ(t, T)`. This module owns the configuration, the
//! basis and its evaluation; the problem (`problems::mod`) evaluates the model at each
//! observation's effective parameters.

use std::collections::BTreeMap;
use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::camera::{DisplayUnit, ModelError};
use navcal_estimator::Parameter;

/// A polynomial in `(T − T₀)`, degrees 1..=`degree` (the constant is the base parameter).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemperaturePolynomial {
    /// Reference temperature T₀, °C.
    pub t0_c: f64,
    pub degree: u32,
}

/// A polynomial in `(t − t₀)`, degrees 1..=`degree`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimePolynomial {
    /// Reference time t₀, s.
    #[serde(default)]
    pub t0_s: f64,
    pub degree: u32,
}

/// A Fourier series in the orbit phase `θ = 2π (t − t₀)/period`, harmonics 1..=`harmonics`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitSeries {
    pub period_s: f64,
    pub harmonics: u32,
    /// Time of phase 0, s.
    #[serde(default)]
    pub t0_s: f64,
}

/// The dependence of one parameter (or of the three mounting angles): a sum of the kinds
/// given. The camera file's form: `f = { temperature = { t0_c = 20.0, degree = 1 } }`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Basis {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<TemperaturePolynomial>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<TimePolynomial>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orbit: Option<OrbitSeries>,
}

/// Highest degree or harmonic accepted (beyond it the basis is numerically useless).
pub const MAX_ORDER: u32 = 8;

impl Basis {
    /// The basis functions, in the order their coefficients take in the vector.
    fn functions(&self) -> Vec<BasisFn> {
        let mut out = Vec::new();
        if let Some(p) = self.temperature {
            out.extend((1..=p.degree).map(|k| BasisFn::Temp { t0: p.t0_c, k }));
        }
        if let Some(p) = self.time {
            out.extend((1..=p.degree).map(|k| BasisFn::Time { t0: p.t0_s, k }));
        }
        if let Some(o) = self.orbit {
            for k in 1..=o.harmonics {
                out.push(BasisFn::Cos {
                    period: o.period_s,
                    t0: o.t0_s,
                    k,
                });
                out.push(BasisFn::Sin {
                    period: o.period_s,
                    t0: o.t0_s,
                    k,
                });
            }
        }
        out
    }

    /// Checks the numbers; `key` names the parameter in the message.
    pub fn validate(&self, key: &str) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Invalid(format!("dependence of `{key}`: {m}")));
        if self.temperature.is_none() && self.time.is_none() && self.orbit.is_none() {
            return bad("give at least one of `temperature`, `time`, `orbit`".into());
        }
        let order = |name: &str, n: u32| {
            if (1..=MAX_ORDER).contains(&n) {
                Ok(())
            } else {
                Err(ModelError::Invalid(format!(
                    "dependence of `{key}`: `{name}` must be in 1..={MAX_ORDER}, got {n}"
                )))
            }
        };
        if let Some(p) = self.temperature {
            order("degree", p.degree)?;
            if !p.t0_c.is_finite() {
                return bad(format!("`t0_c` must be finite, got {}", p.t0_c));
            }
        }
        if let Some(p) = self.time {
            order("degree", p.degree)?;
            if !p.t0_s.is_finite() {
                return bad(format!("`t0_s` must be finite, got {}", p.t0_s));
            }
        }
        if let Some(o) = self.orbit {
            order("harmonics", o.harmonics)?;
            if !(o.period_s.is_finite() && o.period_s > 0.0) {
                return bad(format!("`period_s` must be > 0, got {}", o.period_s));
            }
            if !o.t0_s.is_finite() {
                return bad(format!("`t0_s` must be finite, got {}", o.t0_s));
            }
        }
        Ok(())
    }
}

/// The dependences of a camera's parameters, keyed by parameter name (`f`, `x0`, `pitch`),
/// by its file field (`focal_mm`, `x0_px`, `pitch_deg`), or `mounting` for all three
/// mounting angles. Empty: every parameter is a constant.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Dependence {
    pub terms: BTreeMap<String, Basis>,
}

impl Dependence {
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Whether any term depends on time (a time polynomial or an orbit series) and on
    /// temperature: which of `t`, `temp_c` an evaluation needs (`los --t` is refused for a
    /// calibration that has no use for it).
    pub fn uses(&self) -> Conditions {
        let time = self
            .terms
            .values()
            .any(|b| b.time.is_some() || b.orbit.is_some());
        let temp = self.terms.values().any(|b| b.temperature.is_some());
        Conditions {
            t: time.then_some(0.0),
            temp_c: temp.then_some(0.0),
        }
    }
}

/// One basis function.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BasisFn {
    /// `(T − t0)^k`.
    Temp { t0: f64, k: u32 },
    /// `(t − t0)^k`.
    Time { t0: f64, k: u32 },
    /// `cos(k·2π(t − t0)/period)`.
    Cos { period: f64, t0: f64, k: u32 },
    /// `sin(k·2π(t − t0)/period)`.
    Sin { period: f64, t0: f64, k: u32 },
}

/// What a dependence is evaluated at: an observation's time (s) and temperature (°C).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Conditions {
    pub t: Option<f64>,
    pub temp_c: Option<f64>,
}

impl BasisFn {
    /// The suffix of the coefficient's name (`temp1`, `time2`, `cos1`, `sin3`).
    pub fn suffix(&self) -> String {
        match self {
            Self::Temp { k, .. } => format!("temp{k}"),
            Self::Time { k, .. } => format!("time{k}"),
            Self::Cos { k, .. } => format!("cos{k}"),
            Self::Sin { k, .. } => format!("sin{k}"),
        }
    }

    /// The value at `at`, or what is missing.
    #[inline]
    pub fn value(&self, at: Conditions) -> Result<f64, &'static str> {
        let t = || at.t.ok_or("t");
        Ok(match *self {
            Self::Temp { t0, k } => (at.temp_c.ok_or("temp_c")? - t0).powi(k as i32),
            Self::Time { t0, k } => (t()? - t0).powi(k as i32),
            Self::Cos { period, t0, k } => (k as f64 * TAU * (t()? - t0) / period).cos(),
            Self::Sin { period, t0, k } => (k as f64 * TAU * (t()? - t0) / period).sin(),
        })
    }

    /// Typical magnitude of the basis (10 K, one orbit-ish 5400 s; 1 for Fourier), for the
    /// coefficient's scale.
    fn typical(&self) -> f64 {
        match *self {
            Self::Temp { k, .. } => 10f64.powi(k as i32),
            Self::Time { k, .. } => 5400f64.powi(k as i32),
            _ => 1.0,
        }
    }

    /// The unit of a coefficient of a base in `unit`.
    fn unit(&self, unit: &str) -> String {
        match *self {
            Self::Temp { k: 1, .. } => format!("{unit}/K"),
            Self::Temp { k, .. } => format!("{unit}/K^{k}"),
            Self::Time { k: 1, .. } => format!("{unit}/s"),
            Self::Time { k, .. } => format!("{unit}/s^{k}"),
            _ => unit.to_string(),
        }
    }
}

/// One coefficient: which base parameter it adds to, through which function.
#[derive(Clone, Debug, PartialEq)]
pub struct Coefficient {
    /// Index of the base parameter in the problem's vector.
    pub base: usize,
    pub function: BasisFn,
}

/// A [`Dependence`] resolved against a parameter vector of `n_base` entries: the
/// coefficients that follow it in the vector.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ResolvedDependence {
    n_base: usize,
    coefficients: Vec<Coefficient>,
    /// Which base parameters have a dependence.
    touched: Vec<bool>,
    /// The base parameters' names, for messages.
    names: Vec<String>,
}

impl ResolvedDependence {
    /// Resolves `dep` against `params` (names) and `display` (their file fields). A key that
    /// names no parameter is an error listing the known ones.
    pub fn new(
        dep: &Dependence,
        params: &[Parameter],
        display: &[DisplayUnit],
    ) -> Result<Self, ModelError> {
        let n_base = params.len();
        let mut coefficients = Vec::new();
        let mut touched = vec![false; n_base];
        for (key, basis) in &dep.terms {
            basis.validate(key)?;
            let bases: Vec<usize> = if key == "mounting" {
                vec![0, 1, 2]
            } else {
                let i = params
                    .iter()
                    .zip(display)
                    .position(|(p, d)| p.name == *key || d.field == *key)
                    .ok_or_else(|| {
                        let known: Vec<String> = std::iter::once("mounting".to_string())
                            .chain(params.iter().map(|p| p.name.clone()))
                            .collect();
                        ModelError::Invalid(format!(
                            "dependence of `{key}`: not a parameter (known: {})",
                            known.join(", ")
                        ))
                    })?;
                vec![i]
            };
            for b in bases {
                if touched[b] {
                    return Err(ModelError::Invalid(format!(
                        "dependence of `{key}`: parameter `{}` already has one",
                        params[b].name
                    )));
                }
                touched[b] = true;
                coefficients.extend(
                    basis
                        .functions()
                        .into_iter()
                        .map(|function| Coefficient { base: b, function }),
                );
            }
        }
        // Vector order: by base parameter, then by the basis's own order.
        coefficients.sort_by_key(|c| c.base);
        Ok(Self {
            n_base,
            coefficients,
            touched,
            names: params.iter().map(|p| p.name.clone()).collect(),
        })
    }

    pub fn is_empty(&self) -> bool {
        self.coefficients.is_empty()
    }

    pub fn coefficients(&self) -> &[Coefficient] {
        &self.coefficients
    }

    /// Entries of the base vector.
    pub fn n_base(&self) -> usize {
        self.n_base
    }

    /// Whether base parameter `i` depends on the conditions.
    pub fn touches(&self, i: usize) -> bool {
        self.touched.get(i).copied().unwrap_or(false)
    }

    /// The coefficients' parameters: `base.suffix`, in the base's group and unit per basis.
    pub fn parameters(&self, params: &[Parameter]) -> Vec<Parameter> {
        self.coefficients
            .iter()
            .map(|c| {
                let p = &params[c.base];
                Parameter::new(
                    format!("{}.{}", p.name, c.function.suffix()),
                    c.function.unit(&p.unit),
                    p.scale / c.function.typical(),
                    p.group.clone(),
                )
            })
            .collect()
    }

    /// How each coefficient is shown: its base's field unit per basis unit.
    pub fn display_units(&self, display: &[DisplayUnit]) -> Vec<DisplayUnit> {
        self.coefficients
            .iter()
            .map(|c| {
                let d = &display[c.base];
                DisplayUnit::new(
                    format!("{}.{}", d.field, c.function.suffix()),
                    c.function.unit(&d.unit),
                    d.per_internal,
                )
            })
            .collect()
    }

    /// The basis values at `at` into `b` (one per coefficient); the error names the column
    /// that is missing and a parameter that needs it.
    #[inline]
    pub fn basis(&self, at: Conditions, b: &mut [f64]) -> Result<(), String> {
        for (slot, c) in b.iter_mut().zip(&self.coefficients) {
            *slot = c.function.value(at).map_err(|col| {
                format!(
                    "the row has no `{col}`, which the dependence of `{}` needs (docs/spec.md §15)",
                    self.names[c.base]
                )
            })?;
        }
        Ok(())
    }

    /// The effective base vector at `at`: `x[..n_base] + Σ cₖ bₖ`, with the basis values
    /// left in `b`.
    #[inline]
    pub fn effective(
        &self,
        x: &[f64],
        at: Conditions,
        b: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), String> {
        self.basis(at, b)?;
        out[..self.n_base].copy_from_slice(&x[..self.n_base]);
        for (k, c) in self.coefficients.iter().enumerate() {
            out[c.base] += x[self.n_base + k] * b[k];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_values_and_names() {
        let at = Conditions {
            t: Some(1350.0),
            temp_c: Some(25.0),
        };
        let f = BasisFn::Temp { t0: 20.0, k: 2 };
        assert_eq!((f.suffix().as_str(), f.value(at).unwrap()), ("temp2", 25.0));
        let c = BasisFn::Cos {
            period: 5400.0,
            t0: 0.0,
            k: 1,
        };
        assert!(c.value(at).unwrap().abs() < 1e-15); // a quarter orbit
        let s = BasisFn::Sin {
            period: 5400.0,
            t0: 0.0,
            k: 2,
        };
        assert!(s.value(at).unwrap().abs() < 1e-15); // half a turn of the 2nd harmonic
        let none = Conditions::default();
        assert_eq!(f.value(none), Err("temp_c"));
        assert_eq!(c.value(none), Err("t"));
    }
}
