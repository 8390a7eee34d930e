//! The identification options as one schema (docs/spec.md §14.4, §9): clap declares the flags
//! of `navcal identify` and `navcal calibrate --images` (names, help, defaults), serde the
//! JSON keys `navcal.identify` sends, so an option is one field here for every front end; the
//! settings the identification runs with are [`IdentifyRequest::options`], checked there.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{check_options, IdentifyError, IdentifyOptions, PriorMode};
use navcal_io::options::{declared_defaults, option_docs, OptionDoc};

/// The identification flags (one definition: the same names and defaults for the CLI,
/// Python and Rust callers).
#[derive(clap::Args, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[command(next_help_heading = "Identification")]
#[serde(deny_unknown_fields, default)]
pub struct IdentifyRequest {
    /// common | per-image | auto
    #[arg(long, default_value = "auto", value_parser = |s: &str| s.parse::<PriorMode>())]
    #[serde(serialize_with = "prior_name", deserialize_with = "prior_of")]
    pub prior: PriorMode,
    /// Faintest catalog magnitude predicted (in [-2, 25]).
    #[arg(long, default_value_t = 12.0, allow_negative_numbers = true)]
    pub mag_limit: f64,
    /// Observation epoch, Julian years (catalog proper motion; in [1800, 2300]).
    #[arg(long, default_value_t = 2016.0, allow_negative_numbers = true)]
    pub epoch: f64,
    /// Largest prior error searched, degrees.
    #[arg(long, default_value_t = 0.6, allow_negative_numbers = true)]
    pub max_prior_error_deg: f64,
    /// Match tolerance, px (above 0, at most 100).
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    pub tolerance_px: f64,
    /// Matched stars an image needs to be identified on its own (3 or more).
    #[arg(long, default_value_t = 4, value_parser = clap::builder::RangedI64ValueParser::<usize>::new().range(3..))]
    pub min_stars: usize,
    /// Largest |catalog − measured| magnitude after the batch zero point.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub max_mag_diff: f64,
    /// Detections below this SNR are not used.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub min_snr: f64,
}

fn prior_name<S: Serializer>(m: &PriorMode, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(m.name())
}

fn prior_of<'de, D: Deserializer<'de>>(d: D) -> Result<PriorMode, D::Error> {
    let name = String::deserialize(d)?;
    name.parse().map_err(serde::de::Error::custom)
}

impl Default for IdentifyRequest {
    /// The flags' defaults, read from the clap declaration above.
    fn default() -> Self {
        declared_defaults()
    }
}

impl IdentifyRequest {
    /// The settings the identification runs with (not yet checked: [`Self::checked`]).
    pub fn options(&self) -> IdentifyOptions {
        IdentifyOptions {
            mode: self.prior,
            mag_limit: self.mag_limit,
            epoch_jyear: self.epoch,
            max_prior_error_deg: self.max_prior_error_deg,
            tolerance_px: self.tolerance_px,
            min_stars: self.min_stars,
            max_mag_diff: self.max_mag_diff,
            min_snr: self.min_snr,
            ..IdentifyOptions::default()
        }
    }

    /// The settings, checked as the identification checks them, so a bad flag is reported
    /// before any file is read.
    pub fn checked(&self) -> Result<IdentifyOptions, IdentifyError> {
        let o = self.options();
        check_options(&o)?;
        Ok(o)
    }

    /// The options from their JSON object (omitted keys take the flags' defaults); an
    /// unknown key is the error, naming the valid ones.
    pub fn from_json(text: &str) -> Result<Self, String> {
        navcal_io::options::from_json(text, "identification options")
    }

    /// The options, in declaration order, with their flags, defaults and help.
    pub fn docs() -> Vec<OptionDoc> {
        option_docs(&Self::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schema_is_the_identifications_defaults_and_reads_its_own_json() {
        let d = IdentifyRequest::default();
        assert_eq!(d.options(), IdentifyOptions::default());
        let names: Vec<String> = IdentifyRequest::docs()
            .into_iter()
            .map(|o| o.name)
            .collect();
        assert_eq!(
            names,
            [
                "prior",
                "mag_limit",
                "epoch",
                "max_prior_error_deg",
                "tolerance_px",
                "min_stars",
                "max_mag_diff",
                "min_snr"
            ]
        );
        let r = IdentifyRequest::from_json(r#"{"prior": "per-image", "mag_limit": 8}"#).unwrap();
        assert_eq!((r.prior, r.mag_limit), (PriorMode::PerImage, 8.0));
        let back = serde_json::to_string(&r).unwrap();
        assert_eq!(IdentifyRequest::from_json(&back).unwrap(), r);
        let e = IdentifyRequest::from_json(r#"{"tolerance": 4}"#).unwrap_err();
        assert!(e.contains("tolerance") && e.contains("tolerance_px"), "{e}");
    }

    #[test]
    fn out_of_range_options_are_refused_naming_the_range() {
        for (json, words) in [
            (r#"{"epoch": -5000}"#, "[1800, 2300]"),
            (r#"{"mag_limit": 99}"#, "[-2, 25]"),
            (r#"{"min_stars": 2}"#, "at least 3"),
        ] {
            let e = IdentifyRequest::from_json(json)
                .unwrap()
                .checked()
                .unwrap_err()
                .to_string();
            assert!(e.contains(words), "{json}: {e}");
        }
        assert!(IdentifyRequest::default().checked().is_ok());
    }
}
