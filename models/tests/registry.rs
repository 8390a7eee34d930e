//! The registry of camera model kinds: what it lists, how names and degrees parse, and that
//! every kind's serde forms (typetag JSON, the camera file's flat fields) round-trip.

use navcal_models::camera::polynomial::DEGREES;
use navcal_models::camera::registry::{self, Field, FieldError};
use navcal_models::frames::paper_detector;
use navcal_models::{CameraModel, ModelChoice, ModelError, Pinhole, StrictCamera};

/// A model of every registered kind (every degree of kinds with degrees), started from the
/// paper's true strict camera by the kind's own rule.
fn one_of_each() -> Vec<Box<dyn CameraModel>> {
    let truth = StrictCamera::paper_truth();
    let mut out = Vec::new();
    for k in registry::kinds() {
        match &k.degrees {
            Some(r) => {
                for d in r.clone() {
                    out.push(k.start(&truth, Some(d)).unwrap());
                }
            }
            None => out.push(k.start(&truth, None).unwrap()),
        }
    }
    out
}

fn bits(m: &dyn CameraModel) -> Vec<u64> {
    m.values().iter().map(|v| v.to_bits()).collect()
}

#[test]
fn registry_lists_exactly_the_built_in_kinds() {
    let names: Vec<&str> = registry::kinds().iter().map(|k| k.name).collect();
    assert_eq!(names, ["pinhole", "polynomial", "strict"]);
    assert_eq!(registry::names(), "pinhole, polynomial, strict");
    let poly = registry::kind("polynomial").unwrap();
    assert_eq!(poly.degrees, Some(DEGREES));
    assert_eq!(DEGREES, 1..=5);
    assert!(!poly.camera_file);
    for name in ["pinhole", "strict"] {
        let k = registry::kind(name).unwrap();
        assert_eq!(k.degrees, None);
        assert!(k.camera_file);
    }
    // The camera-file keys are the structs' own fields, in declaration order.
    assert_eq!(
        registry::kind("pinhole").unwrap().fields(),
        ["focal_mm", "x0_px", "y0_px"]
    );
    assert_eq!(
        registry::kind("strict").unwrap().fields(),
        [
            "focal_mm",
            "x0_px",
            "y0_px",
            "phi_deg",
            "omega_deg",
            "kappa_deg",
            "scale",
            "k1",
            "p1",
            "p2"
        ]
    );
}

#[test]
fn every_kind_round_trips_through_typetag_json() {
    let models = one_of_each();
    // pinhole, polynomial 1..=5, strict.
    assert_eq!(models.len(), 7);
    for m in &models {
        let json = serde_json::to_string(m.as_ref()).unwrap();
        let back: Box<dyn CameraModel> = serde_json::from_str(&json).unwrap();
        assert_eq!(back.kind(), m.kind(), "{json}");
        assert_eq!(bits(back.as_ref()), bits(m.as_ref()), "{json}");
        assert_eq!(serde_json::to_string(back.as_ref()).unwrap(), json);
    }
}

#[test]
fn kinds_with_a_file_form_round_trip_through_their_fields() {
    let mut checked = 0;
    for m in one_of_each() {
        let k = registry::kind(m.kind()).unwrap();
        if !k.camera_file {
            assert!(registry::to_fields(m.as_ref()).is_err(), "{}", m.kind());
            continue;
        }
        let fields = registry::to_fields(m.as_ref()).unwrap();
        let names: Vec<&str> = fields.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, k.fields());
        let flat = fields
            .iter()
            .map(|(n, x)| (n.to_string(), Field::Number(*x)))
            .collect();
        let back = registry::from_fields(m.kind(), *m.detector(), flat).unwrap();
        assert_eq!(bits(back.as_ref()), bits(m.as_ref()), "{}", m.kind());
        checked += 1;
    }
    assert_eq!(checked, 2);
}

#[test]
fn flat_fields_report_unknown_missing_and_invalid_keys() {
    let d = paper_detector();
    let num = |pairs: &[(&str, f64)]| -> Vec<(String, Field)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), Field::Number(*v)))
            .collect()
    };
    let ok = [("focal_mm", 2100.0), ("x0_px", 0.0), ("y0_px", 0.0)];
    let e =
        registry::from_fields("pinhole", d, num(&[("k1", 1e-8), ok[0], ok[1], ok[2]])).unwrap_err();
    assert_eq!(
        e,
        FieldError::UnknownField {
            field: "k1".into(),
            expected: vec!["focal_mm", "x0_px", "y0_px"]
        }
    );
    let e = registry::from_fields("pinhole", d, num(&ok[..2])).unwrap_err();
    assert_eq!(e, FieldError::MissingField("y0_px"));
    let e =
        registry::from_fields("pinhole", d, num(&[("focal_mm", -1.0), ok[1], ok[2]])).unwrap_err();
    assert!(e.to_string().contains("`focal_mm` must be > 0"), "{e}");
    let mut text = num(&ok);
    text[1].1 = Field::Text("zero".into());
    let e = registry::from_fields("pinhole", d, text).unwrap_err();
    assert!(e.to_string().starts_with("`x0_px`: invalid type"), "{e}");
    assert_eq!(
        registry::from_fields("polynomial", d, Vec::new()).unwrap_err(),
        FieldError::NoFileForm("polynomial")
    );
    let e = registry::from_fields("fisheye", d, Vec::new()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "unknown camera model `fisheye` (registered: \"pinhole\", \"strict\")"
    );
}

#[test]
fn unknown_model_names_list_the_registered_ones() {
    let e = registry::kind("fisheye").unwrap_err();
    assert_eq!(
        e.to_string(),
        "unknown camera model `fisheye` (registered: pinhole, polynomial, strict)"
    );
    let e = ModelChoice::parse("fisheye").unwrap_err();
    assert_eq!(
        e.to_string(),
        "unknown camera model `fisheye` (registered: pinhole, polynomial-N, strict)"
    );
    assert!(ModelChoice::from_cli("fisheye", 3).is_err());
    // Tagged JSON of an unregistered kind is rejected too.
    assert!(serde_json::from_str::<Box<dyn CameraModel>>(r#"{"model":"fisheye"}"#).is_err());
}

#[test]
fn degrees_outside_the_range_name_the_range() {
    for d in [0, 6, 9] {
        let e = ModelChoice::new("polynomial", Some(d)).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("model `polynomial`: degree {d} is outside 1..=5")
        );
        assert!(ModelChoice::parse(&format!("polynomial-{d}")).is_err());
        assert!(ModelChoice::from_cli("polynomial", d).is_err());
    }
    let e = ModelChoice::new("polynomial", None).unwrap_err();
    assert_eq!(e.to_string(), "model `polynomial`: needs a degree in 1..=5");
    assert!(ModelChoice::parse("polynomial-x").is_err());
    let e = ModelChoice::new("strict", Some(3)).unwrap_err();
    assert!(e.to_string().contains("takes no degree"), "{e}");
    // A started polynomial checks its degree as well.
    let e = ModelChoice::polynomial(7)
        .start(&StrictCamera::paper_truth())
        .unwrap_err();
    assert!(matches!(e, ModelError::Degree { got: Some(7), .. }), "{e}");
}

#[test]
fn choices_parse_every_existing_spelling() {
    let p3 = ModelChoice::parse("polynomial-3").unwrap();
    assert_eq!(p3, ModelChoice::polynomial(3));
    assert_eq!(p3, ModelChoice::from_cli("polynomial", 3).unwrap());
    assert_eq!((p3.name(), p3.degree()), ("polynomial", Some(3)));
    assert_eq!(p3.to_string(), "polynomial-3");
    for name in ["strict", "pinhole"] {
        let c = ModelChoice::parse(name).unwrap();
        assert_eq!(c.to_string(), name);
        // `--degree` always has a value; kinds without degrees ignore it.
        assert_eq!(ModelChoice::from_cli(name, 3).unwrap(), c);
        assert_eq!(c.degree(), None);
    }
    // Experiment configs' table form.
    let c: ModelChoice = toml::from_str::<toml::Value>("kind = \"polynomial\"\ndegree = 4")
        .unwrap()
        .try_into()
        .unwrap();
    assert_eq!(c, ModelChoice::polynomial(4));
    assert_eq!(
        serde_json::to_string(&c).unwrap(),
        r#"{"kind":"polynomial","degree":4}"#
    );
    let s: ModelChoice = serde_json::from_str(r#"{"kind":"strict"}"#).unwrap();
    assert_eq!(s.to_string(), "strict");
}

#[test]
fn starting_rules_convert_between_kinds() {
    let truth = StrictCamera::paper_truth();
    let pin = ModelChoice::parse("pinhole")
        .unwrap()
        .start(&truth)
        .unwrap();
    assert_eq!(pin.values(), vec![truth.x0_px, truth.y0_px, truth.focal_mm]);
    let strict = ModelChoice::parse("strict")
        .unwrap()
        .start(pin.as_ref())
        .unwrap();
    let expected = StrictCamera::new(truth.detector, truth.focal_mm, truth.x0_px, truth.y0_px);
    assert_eq!(bits(strict.as_ref()), bits(&expected));
    // A polynomial fitted to a pinhole reproduces it to rounding (a pinhole is linear).
    let poly = ModelChoice::polynomial(3).start(pin.as_ref()).unwrap();
    for (s, l) in [(0.0, 0.0), (255.5, 100.0), (511.0, 511.0)] {
        let (a, b) = (poly.tangents(s, l), pin.tangents(s, l));
        assert!((a - b).norm() < 1e-15, "{s},{l}: {a} vs {b}");
    }
    // Same degree: kept as is.
    let again = ModelChoice::polynomial(3).start(poly.as_ref()).unwrap();
    assert_eq!(bits(again.as_ref()), bits(poly.as_ref()));
    // A polynomial has no focal length or principal point to start a pinhole from.
    let e = ModelChoice::parse("pinhole")
        .unwrap()
        .start(poly.as_ref())
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "cannot start a pinhole model from a polynomial model"
    );
    let _ = Pinhole::new(paper_detector(), 1.0, 0.0, 0.0);
}
