//! The extraction options as one schema (docs/spec.md §14.3, §9): clap declares the flags of
//! `navcal extract` and `navcal calibrate --images` (names, help, defaults), serde the JSON
//! keys `navcal.extract` sends, so an option is one field here for every front end; the
//! settings the extractor runs with are [`ExtractRequest::options`].

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{Centroider, ExtractOptions};
use navcal_io::options::{declared_defaults, option_docs, OptionDoc};

/// The deblending threshold (σ of the filtered noise between two peaks): not a flag.
pub const DEBLEND_SIGMA: f64 = 3.0;

/// The extraction flags (one definition: the same names and defaults for the CLI, Python
/// and Rust callers).
#[derive(clap::Args, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[command(next_help_heading = "Extraction")]
#[serde(deny_unknown_fields, default)]
pub struct ExtractRequest {
    /// Detection threshold in σ of the matched-filtered noise.
    #[arg(long, default_value_t = 5.0)]
    pub threshold_sigma: f64,
    /// Minimum footprint (filtered pixels above the threshold) of a star (1 or more).
    // Ranged here, not only in `validate`, so `--min-area 0` and `--min-area -1` get one
    // message naming one range.
    #[arg(long, default_value_t = 5, value_parser = clap::builder::RangedI64ValueParser::<usize>::new().range(1..))]
    pub min_area: usize,
    /// PSF σ in pixels: the matched filter, the sharpness test and the fit's start.
    #[arg(long, default_value_t = 1.0)]
    pub psf_sigma_px: f64,
    /// `psf` (Gaussian PSF fit by Levenberg–Marquardt) or `weighted` (intensity-weighted).
    #[arg(long, default_value = "psf", value_parser = parse_centroider)]
    #[serde(serialize_with = "centroider_name", deserialize_with = "centroider_of")]
    pub centroider: Centroider,
    /// Raw pixel value at and above which a pixel is saturated (left out of the fit, star
    /// flagged).
    #[arg(long)]
    pub saturation: Option<f64>,
    /// Detector gain, e⁻/ADU: adds each star's photon noise to its pixels' σ.
    #[arg(long)]
    pub gain: Option<f64>,
    /// Read noise, ADU RMS: with the quantisation floor (1/√12 of integer data's step), the
    /// least per-pixel noise σ of the noise map.
    #[arg(long)]
    pub read_noise: Option<f64>,
    /// Background tile size, px (8 or more).
    #[arg(long, default_value_t = 64, value_parser = clap::builder::RangedI64ValueParser::<usize>::new().range(8..))]
    pub background_tile: usize,
}

fn parse_centroider(s: &str) -> Result<Centroider, String> {
    s.parse()
}

fn centroider_name<S: Serializer>(c: &Centroider, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(match c {
        Centroider::Psf => "psf",
        Centroider::Weighted => "weighted",
    })
}

fn centroider_of<'de, D: Deserializer<'de>>(d: D) -> Result<Centroider, D::Error> {
    let name = String::deserialize(d)?;
    name.parse().map_err(serde::de::Error::custom)
}

impl Default for ExtractRequest {
    /// The flags' defaults, read from the clap declaration above.
    fn default() -> Self {
        declared_defaults()
    }
}

impl ExtractRequest {
    /// The settings the extractor runs with.
    pub fn options(&self) -> ExtractOptions {
        ExtractOptions {
            threshold_sigma: self.threshold_sigma,
            min_area: self.min_area,
            psf_sigma_px: self.psf_sigma_px,
            centroider: self.centroider,
            saturation: self.saturation,
            gain: self.gain,
            read_noise: self.read_noise,
            tile: self.background_tile,
            deblend_sigma: DEBLEND_SIGMA,
        }
    }

    /// The options from their JSON object (omitted keys take the flags' defaults); an
    /// unknown key is the error, naming the valid ones.
    pub fn from_json(text: &str) -> Result<Self, String> {
        navcal_io::options::from_json(text, "extraction options")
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
    fn the_schema_is_the_extractors_defaults_and_reads_its_own_json() {
        let d = ExtractRequest::default();
        assert_eq!(d.options(), ExtractOptions::default());
        let names: Vec<String> = ExtractRequest::docs().into_iter().map(|o| o.name).collect();
        assert_eq!(
            names,
            [
                "threshold_sigma",
                "min_area",
                "psf_sigma_px",
                "centroider",
                "saturation",
                "gain",
                "read_noise",
                "background_tile"
            ]
        );
        let r =
            ExtractRequest::from_json(r#"{"centroider": "weighted", "read_noise": 2.5}"#).unwrap();
        assert_eq!(
            (r.centroider, r.read_noise),
            (Centroider::Weighted, Some(2.5))
        );
        let back = serde_json::to_string(&r).unwrap();
        assert_eq!(ExtractRequest::from_json(&back).unwrap(), r);
        let e = ExtractRequest::from_json(r#"{"treshold_sigma": 4}"#).unwrap_err();
        assert!(
            e.contains("treshold_sigma") && e.contains("background_tile"),
            "{e}"
        );
        let e = ExtractRequest::from_json(r#"{"centroider": "moments"}"#).unwrap_err();
        assert!(e.contains("moments"), "{e}");
    }
}
