//! Recognising which of navcal's files a text is (docs/spec.md §8), from its first bytes.
//!
//! A file handed to the wrong flag — a simulation's `truth.json` as `--calib`, a camera TOML
//! as `--from`, an observation CSV as `--pixels` — would otherwise fail deep inside the
//! parser ("missing field `format`", "expected value"), which names the symptom and not the
//! mistake. Readers call [`FileKind::sniff`] only on their error path, so a valid file costs
//! nothing and an invalid file of the right kind keeps its precise message.

use std::path::Path;

use crate::error::{FileError, FileErrorKind};
use crate::fields::header_names;

/// The kinds of file navcal reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    /// A calibration result (docs/spec.md §8.4).
    Calibration,
    /// A simulation's truth file (`truth.json`, docs/spec.md §8.6).
    SimulationTruth,
    /// A camera description (docs/spec.md §8.3).
    CameraToml,
    /// A simulation scenario (`scenario.toml`, docs/spec.md §8.6).
    Scenario,
    /// An observation CSV (docs/spec.md §8.1).
    ObservationCsv,
    /// A pixels CSV for `navcal los` (docs/spec.md §8.5).
    PixelsCsv,
}

impl FileKind {
    /// The kind of `text`, when it is recognisably one of navcal's files.
    pub fn sniff(text: &str) -> Option<Self> {
        let body = text.trim_start_matches('\u{feff}').trim_start();
        if body.starts_with('{') {
            // The top-level keys that only one kind of JSON file has.
            let has = |key: &str| body.contains(&format!("\"{key}\""));
            return if has("format") && body.contains("\"navcal-calibration\"") {
                Some(Self::Calibration)
            } else if has("true_camera") || has("true_mounting") {
                Some(Self::SimulationTruth)
            } else {
                None
            };
        }
        let first = body.lines().next().unwrap_or("");
        let names = header_names(first.as_bytes());
        let named = |n: &str| names.iter().any(|x| x == n);
        if named("image") && named("ra_deg") && named("s") {
            return Some(Self::ObservationCsv);
        }
        if names.len() >= 2 && names[0] == "s" && names[1] == "l" {
            return Some(Self::PixelsCsv);
        }
        let tables: Vec<&str> = body
            .lines()
            .map(str::trim)
            .filter(|l| l.starts_with('['))
            .collect();
        let table = |t: &str| tables.iter().any(|l| l.starts_with(t));
        if table("[detector]") && table("[internal]") {
            return Some(Self::CameraToml);
        }
        if table("[ground") || table("[truth") || table("[simulation") {
            return Some(Self::Scenario);
        }
        None
    }

    /// How the kind is named in messages ("a simulation truth file").
    pub fn describe(self) -> &'static str {
        match self {
            Self::Calibration => "a calibration result (docs/spec.md §8.4)",
            Self::SimulationTruth => {
                "a simulation truth file (docs/spec.md §8.6; `navcal evaluate --truth` reads it)"
            }
            Self::CameraToml => "a camera description (docs/spec.md §8.3; `--camera` reads it)",
            Self::Scenario => {
                "a simulation scenario (docs/spec.md §8.6; `navcal simulate` reads it)"
            }
            Self::ObservationCsv => "an observation file (docs/spec.md §8.1; `--obs` reads it)",
            Self::PixelsCsv => "a pixels file (docs/spec.md §8.5; `navcal los --pixels` reads it)",
        }
    }

    /// The kind's short name ("a calibration result"), for "not …".
    pub fn name(self) -> &'static str {
        match self {
            Self::Calibration => "a calibration result",
            Self::SimulationTruth => "a simulation truth file",
            Self::CameraToml => "a camera description",
            Self::Scenario => "a simulation scenario",
            Self::ObservationCsv => "an observation file",
            Self::PixelsCsv => "a pixels file",
        }
    }

    /// "this is X, not Y" when `text` is recognisably another kind than `wanted`.
    pub fn mismatch(text: &str, wanted: Self) -> Option<String> {
        match Self::sniff(text) {
            Some(k) if k != wanted => {
                Some(format!("this is {}, not {}", k.describe(), wanted.name()))
            }
            _ => None,
        }
    }
}

/// A reader's error `e` for `text` (from `origin`), replaced by "this is X, not Y" when
/// `text` is recognisably another kind of file than `wanted`.
pub fn explain(e: FileError, text: &str, origin: &Path, wanted: FileKind) -> FileError {
    match FileKind::mismatch(text, wanted) {
        Some(m) => FileError::new(origin, FileErrorKind::Invalid(m)),
        None => e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_is_recognised_from_its_first_bytes() {
        let cases = [
            (
                "{\n  \"format\": \"navcal-calibration\",\n  \"version\": 1\n}",
                Some(FileKind::Calibration),
            ),
            (
                "{\n  \"true_camera\": {\"detector\": {}}\n}",
                Some(FileKind::SimulationTruth),
            ),
            (
                "# c\n[detector]\nwidth = 512\n\n[external]\npitch_deg = 1\n\n[internal]\nmodel = \"pinhole\"\n",
                Some(FileKind::CameraToml),
            ),
            (
                "image,q0,q1,q2,q3,s,l,ra_deg,dec_deg\n1,1,0,0,0,1,2,3,4\n",
                Some(FileKind::ObservationCsv),
            ),
            ("s,l\n1,2\n", Some(FileKind::PixelsCsv)),
            ("s,l,q0,q1,q2,q3\n", Some(FileKind::PixelsCsv)),
            ("\u{feff}s,l\n", Some(FileKind::PixelsCsv)),
            ("x,y\n1,2\n", None),
            ("{\"something\": 1}", None),
        ];
        for (text, kind) in cases {
            assert_eq!(FileKind::sniff(text), kind, "{text:?}");
        }
        assert_eq!(
            FileKind::mismatch("s,l\n", FileKind::ObservationCsv).as_deref(),
            Some(
                "this is a pixels file (docs/spec.md §8.5; `navcal los --pixels` reads it), \
                 not an observation file"
            )
        );
        assert_eq!(FileKind::mismatch("s,l\n", FileKind::PixelsCsv), None);
    }
}
