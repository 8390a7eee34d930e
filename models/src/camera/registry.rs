//! The registry of camera model kinds: the one place that knows which models exist.
//!
//! Each model registers one [`ModelKind`] beside its `CameraModel` impl with
//! [`register_camera_model!`](crate::register_camera_model) (an `inventory` submission, so the
//! line works from any crate, a test crate included). Everything that names a model reads
//! this list: `--model`/`--degree` and compare configs ([`ModelChoice`]), the starting model of
//! a calibration ([`ModelKind::start`]), and the camera file's `[internal]` table
//! ([`from_fields`], [`to_fields`]), which goes through the model's own serde form (the typetag
//! tag `model`) so a model's file keys are its struct's field names and nothing else.

use std::fmt;
use std::ops::RangeInclusive;

use serde::de::{self, IntoDeserializer};
use serde::{Deserialize, Serialize};

use super::{CameraModel, ModelError};
use crate::frames::Detector;

#[doc(hidden)]
pub use inventory;

/// Starting-model constructor of a kind: this kind's model built from any other model
/// (`degree` already checked against [`ModelKind::degrees`]).
pub type StartFn = fn(&dyn CameraModel, Option<u32>) -> Result<Box<dyn CameraModel>, ModelError>;

/// What the rest of navcal needs to know about a camera model kind.
#[derive(Debug)]
pub struct ModelKind {
    /// The typetag name (`"model": NAME` in JSON, `model = NAME` in a camera file), the
    /// `--model` value and the compare-config name.
    pub name: &'static str,
    /// One line for help texts.
    pub about: &'static str,
    /// The supported degrees, for kinds that take one (`--degree`, `NAME-N` in configs).
    pub degrees: Option<RangeInclusive<u32>>,
    /// Whether the model can be an `[internal]` table of a camera file (every field but the
    /// detector a number).
    pub camera_file: bool,
    /// Builds this kind's starting model from another model.
    pub start: StartFn,
    /// Parameters `calibrate` holds at their start values unless `--free` names them: the
    /// ones stepwise data cannot determine (docs/spec.md §3.2).
    pub default_fixed: &'static [&'static str],
}

inventory::collect!(ModelKind);

/// Registers a [`ModelKind`]: `register_camera_model!(ModelKind { name: "...", ... });`.
#[macro_export]
macro_rules! register_camera_model {
    ($kind:expr) => {
        $crate::camera::registry::inventory::submit! { $kind }
    };
}

/// Every registered kind, sorted by name.
pub fn kinds() -> Vec<&'static ModelKind> {
    let mut v: Vec<&'static ModelKind> = inventory::iter::<ModelKind>.into_iter().collect();
    v.sort_by_key(|k| k.name);
    v
}

/// The registered names, comma-separated (for error messages and help).
pub fn names() -> String {
    kinds()
        .iter()
        .map(|k| k.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The kind called `name`.
pub fn kind(name: &str) -> Result<&'static ModelKind, ModelError> {
    kinds()
        .into_iter()
        .find(|k| k.name == name)
        .ok_or_else(|| ModelError::UnknownKind {
            name: name.to_string(),
            known: names(),
        })
}

impl ModelKind {
    /// Checks `degree` against [`ModelKind::degrees`]: required and in range for kinds
    /// with degrees, absent for the others.
    pub fn check_degree(&self, degree: Option<u32>) -> Result<(), ModelError> {
        match (&self.degrees, degree) {
            (Some(r), Some(d)) if r.contains(&d) => Ok(()),
            (None, None) => Ok(()),
            (Some(r), got) => Err(ModelError::Degree {
                kind: self.name,
                got,
                range: format!("{}..={}", r.start(), r.end()),
            }),
            (None, Some(d)) => Err(ModelError::Invalid(format!(
                "model `{}` takes no degree (got {d})",
                self.name
            ))),
        }
    }

    /// This kind's starting model from `from` (see [`ModelKind::start`] field).
    pub fn start(
        &self,
        from: &dyn CameraModel,
        degree: Option<u32>,
    ) -> Result<Box<dyn CameraModel>, ModelError> {
        self.check_degree(degree)?;
        (self.start)(from, degree)
    }

    /// The model's own fields besides `detector`, in declaration order: the keys of its
    /// camera-file form. Read from its serde form (the field list serde reports for an
    /// unknown key), so they cannot drift from the struct.
    pub fn fields(&self) -> Vec<&'static str> {
        let probe = vec![("\u{0}".to_string(), Field::Bool(true))];
        match deserialize_kind(self.name, None, probe) {
            Err(FieldError::UnknownField { expected, .. }) => expected,
            _ => Vec::new(),
        }
    }
}

/// The model to estimate: a registered kind and, for kinds with degrees, the degree
/// (`--model polynomial --degree 3`, `polynomial-3` in compare configs,
/// `{ kind = "polynomial", degree = 3 }` in experiment configs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelChoice {
    name: &'static str,
    degree: Option<u32>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelChoiceForm {
    kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    degree: Option<u32>,
}

// By hand: a derive would tie `'de` to the `&'static str` name.
impl<'de> Deserialize<'de> for ModelChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let f = ModelChoiceForm::deserialize(d)?;
        Self::new(&f.kind, f.degree).map_err(de::Error::custom)
    }
}

impl Serialize for ModelChoice {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        ModelChoiceForm {
            kind: self.name.to_string(),
            degree: self.degree,
        }
        .serialize(s)
    }
}

impl ModelChoice {
    /// Kind `name` with `degree` (required exactly for kinds with degrees).
    pub fn new(name: &str, degree: Option<u32>) -> Result<Self, ModelError> {
        let k = kind(name)?;
        k.check_degree(degree)?;
        Ok(Self {
            name: k.name,
            degree,
        })
    }

    /// The paper's model family, the pointing polynomial of total degree `degree`; the
    /// degree is checked when the model is started ([`ModelChoice::start`]).
    pub fn polynomial(degree: u32) -> Self {
        Self {
            name: "polynomial",
            degree: Some(degree),
        }
    }

    /// The command line's pair: `degree` applies only to kinds that take one (`--degree`
    /// has a default, so it is always given).
    pub fn from_cli(name: &str, degree: u32) -> Result<Self, ModelError> {
        let k = kind(name)?;
        Self::new(name, k.degrees.as_ref().map(|_| degree))
    }

    /// A label `NAME` or `NAME-N` (the form [`fmt::Display`] prints).
    pub fn parse(label: &str) -> Result<Self, ModelError> {
        if let Ok(k) = kind(label) {
            return Self::new(k.name, None);
        }
        if let Some((name, d)) = label.rsplit_once('-') {
            if let Ok(k) = kind(name) {
                let degree = d.parse::<u32>().map_err(|_| ModelError::Degree {
                    kind: k.name,
                    got: None,
                    range: k
                        .degrees
                        .as_ref()
                        .map_or("none".into(), |r| format!("{}..={}", r.start(), r.end())),
                })?;
                return Self::new(k.name, Some(degree));
            }
        }
        Err(ModelError::UnknownKind {
            name: label.to_string(),
            known: kinds()
                .iter()
                .map(|k| match k.degrees {
                    Some(_) => format!("{}-N", k.name),
                    None => k.name.to_string(),
                })
                .collect::<Vec<_>>()
                .join(", "),
        })
    }

    pub fn name(&self) -> &'static str {
        self.name
    }

    pub fn degree(&self) -> Option<u32> {
        self.degree
    }

    pub fn kind(&self) -> &'static ModelKind {
        kind(self.name).expect("a ModelChoice names a registered kind")
    }

    /// The starting model of this choice from `from`.
    pub fn start(&self, from: &dyn CameraModel) -> Result<Box<dyn CameraModel>, ModelError> {
        self.kind().start(from, self.degree)
    }
}

impl fmt::Display for ModelChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.degree {
            Some(d) => write!(f, "{}-{d}", self.name),
            None => f.write_str(self.name),
        }
    }
}

/// Focal length (mm) and principal point (px) of a model whose parameters include `f`,
/// `x0` and `y0` (pinhole, strict, and any model that names them the same way): how the
/// physical kinds start from one another.
pub fn focal_and_principal_point(m: &dyn CameraModel) -> Option<(f64, f64, f64)> {
    let values = m.values();
    let params = m.parameters();
    let get = |n: &str| params.iter().position(|p| p.name == n).map(|i| values[i]);
    Some((get("f")?, get("x0")?, get("y0")?))
}

/// The error of a starting conversion that has no rule.
pub fn no_conversion(to: &'static str, from: &dyn CameraModel) -> ModelError {
    ModelError::NoConversion {
        to,
        from: from.kind(),
    }
}

// ---------------------------------------------------------------------------------------
// The flat-field form (camera files).

/// A value of a flat model table, as a file holds it.
#[derive(Clone, Debug, PartialEq)]
pub enum Field {
    Number(f64),
    Integer(i64),
    Text(String),
    Bool(bool),
    /// Anything nested (arrays, tables), in JSON form.
    Json(serde_json::Value),
}

/// Why a flat table is not a model, with the key involved where there is one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    #[error("unknown camera model `{name}` (registered: {known})")]
    UnknownKind { name: String, known: String },
    #[error("model `{0}` has no camera-file form")]
    NoFileForm(&'static str),
    #[error("unknown field `{field}`, expected one of {}", quoted(expected))]
    UnknownField {
        field: String,
        expected: Vec<&'static str>,
    },
    #[error("missing field `{0}`")]
    MissingField(&'static str),
    /// A value the model rejects (its serde type or its validation); the message names the
    /// key in backquotes.
    #[error("{0}")]
    Invalid(String),
}

fn quoted(v: &[&str]) -> String {
    v.iter()
        .map(|s| format!("`{s}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

thread_local! {
    /// The structured errors raised during the current [`deserialize_kind`]: typetag hands
    /// the model's deserializer an erased error, so what comes back out is only the
    /// message of the error raised inside; this recovers the structure behind it.
    static RAISED: std::cell::RefCell<Vec<FieldError>> = const { std::cell::RefCell::new(Vec::new()) };
}

fn raised(e: FieldError) -> FieldError {
    RAISED.with(|r| r.borrow_mut().push(e.clone()));
    e
}

impl de::Error for FieldError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Self::Invalid(msg.to_string())
    }

    fn unknown_field(field: &str, expected: &'static [&'static str]) -> Self {
        raised(Self::UnknownField {
            field: field.to_string(),
            expected: expected
                .iter()
                .copied()
                .filter(|f| *f != "detector")
                .collect(),
        })
    }

    fn missing_field(field: &'static str) -> Self {
        raised(Self::MissingField(field))
    }

    fn unknown_variant(variant: &str, expected: &'static [&'static str]) -> Self {
        raised(Self::UnknownKind {
            name: variant.to_string(),
            known: expected.join(", "),
        })
    }
}

/// Builds a model of kind `name` on `detector` from its fields (the camera file's
/// `[internal]` table without `model`), through the model's own `Deserialize` and
/// validation.
pub fn from_fields(
    name: &str,
    detector: Detector,
    fields: Vec<(String, Field)>,
) -> Result<Box<dyn CameraModel>, FieldError> {
    let k = kind(name).map_err(|_| FieldError::UnknownKind {
        name: name.to_string(),
        known: file_kind_names(),
    })?;
    if !k.camera_file {
        return Err(FieldError::NoFileForm(k.name));
    }
    deserialize_kind(k.name, Some(detector), fields)
}

/// The names of the kinds with a camera-file form.
pub fn file_kind_names() -> String {
    kinds()
        .iter()
        .filter(|k| k.camera_file)
        .map(|k| format!("{:?}", k.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The fields of `model` in file order ([`ModelKind::fields`]), for kinds with a camera-file
/// form: the inverse of [`from_fields`].
pub fn to_fields(model: &dyn CameraModel) -> Result<Vec<(&'static str, f64)>, ModelError> {
    let k = kind(model.kind())?;
    if !k.camera_file {
        return Err(ModelError::Invalid(format!(
            "model `{}` has no camera-file form (those that have: {})",
            k.name,
            file_kind_names()
        )));
    }
    let value = serde_json::to_value(model).map_err(|e| ModelError::Invalid(e.to_string()))?;
    k.fields()
        .into_iter()
        .map(|key| {
            value
                .get(key)
                .and_then(|v| v.as_f64())
                .map(|x| (key, x))
                .ok_or_else(|| {
                    ModelError::Invalid(format!("the {} model has no number `{key}`", k.name))
                })
        })
        .collect()
}

fn deserialize_kind(
    name: &str,
    detector: Option<Detector>,
    fields: Vec<(String, Field)>,
) -> Result<Box<dyn CameraModel>, FieldError> {
    let mut map = vec![("model".to_string(), Field::Text(name.to_string()))];
    if let Some(d) = detector {
        let json = serde_json::to_value(d).map_err(|e| FieldError::Invalid(e.to_string()))?;
        map.push(("detector".to_string(), Field::Json(json)));
    }
    map.extend(fields);
    let entries = map
        .into_iter()
        .map(|(key, value)| (key.clone(), Keyed { key, value }));
    RAISED.with(|r| r.borrow_mut().clear());
    let result = <Box<dyn CameraModel>>::deserialize(de::value::MapDeserializer::new(entries));
    let raised = RAISED.with(|r| std::mem::take(&mut *r.borrow_mut()));
    result.map_err(|e| match e {
        FieldError::Invalid(msg) => raised
            .into_iter()
            .find(|r| r.to_string() == msg)
            .unwrap_or(FieldError::Invalid(msg)),
        other => other,
    })
}

/// A value with its key, so a value's own error (a string where a number belongs) names
/// the key serde does not report.
struct Keyed {
    key: String,
    value: Field,
}

impl<'de, E: de::Error> IntoDeserializer<'de, E> for Keyed {
    type Deserializer = FieldDeserializer<E>;

    fn into_deserializer(self) -> Self::Deserializer {
        FieldDeserializer {
            field: self,
            marker: std::marker::PhantomData,
        }
    }
}

/// Deserializer of one [`Field`], generic over the error so [`FieldError`] keeps serde's
/// structured unknown/missing-field reports.
#[doc(hidden)]
pub struct FieldDeserializer<E> {
    field: Keyed,
    marker: std::marker::PhantomData<E>,
}

impl<'de, E: de::Error> de::Deserializer<'de> for FieldDeserializer<E> {
    type Error = E;

    fn deserialize_any<V: de::Visitor<'de>>(self, visitor: V) -> Result<V::Value, E> {
        let Keyed { key, value } = self.field;
        match value {
            Field::Number(x) => visitor.visit_f64(x),
            Field::Integer(i) => visitor.visit_i64(i),
            Field::Text(s) => visitor.visit_string(s),
            Field::Bool(b) => visitor.visit_bool(b),
            Field::Json(v) => v.deserialize_any(visitor).map_err(E::custom),
        }
        .map_err(|e| E::custom(format_args!("`{key}`: {e}")))
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf option unit unit_struct newtype_struct seq tuple
        tuple_struct map struct enum identifier ignored_any
    }
}
