//! `convert`: a CSV observation file to Arrow IPC or Parquet (docs/spec.md §8.2), the format
//! by the output's name or `--to`, checked against each other and the input's content.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use navcal_io::camera_file::CameraFile;

use crate::calibrate::{bad_rows_policy, report_skipped};

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  navcal convert obs.csv obs.arrow                        # streaming, constant memory
  navcal convert obs.csv obs.arrow --camera camera.toml   # also check centroids against the detector
  navcal calibrate --camera camera.toml --obs obs.arrow --out calib.json
  navcal convert obs.csv obs.parquet                      # Parquet (by the name, or --to parquet)
The Arrow IPC file has the CSV's columns (docs/spec.md §8): image UInt64; q0..q3, s, l, ra_deg, dec_deg
Float64; optional vx_kms, vy_kms, vz_kms Float64; carried star_id UInt64 and mag Float64.")]
pub struct ConvertArgs {
    /// Observation CSV (docs/spec.md §8).
    pub input: PathBuf,
    /// Arrow IPC or Parquet file to write (by its extension, or --to).
    pub output: PathBuf,
    /// Camera description whose detector the centroids are checked against (default: no
    /// detector bound; `calibrate` checks them when it reads the Arrow file).
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Leave bad rows out of the Arrow file instead of stopping at the first, each listed on
    /// stderr as FILE:LINE:COLUMN: reason (as `calibrate --skip-bad-rows`).
    #[arg(long)]
    pub skip_bad_rows: bool,
    /// The format to write: arrow (IPC) or parquet; default: by the output's extension,
    /// `.parquet` or `.arrow` (also `.feather`, `.ipc`); any other is an error without --to.
    #[arg(long, value_parser = ["arrow", "parquet"])]
    pub to: Option<String>,
}

pub fn convert(a: ConvertArgs) -> Result<()> {
    convert_files(&a)?;
    use navcal_io::observations::arrow::{is_arrow_file, is_parquet_file, BatchFormat};
    // By content: a binary input read as CSV would be refused for "missing columns".
    for (is, kind) in [
        (is_parquet_file as fn(&std::path::Path) -> bool, "a Parquet"),
        (is_arrow_file, "an Arrow IPC"),
    ] {
        if is(&a.input) {
            bail!(
                "{} is {kind} file: convert reads a CSV observation file (docs/spec.md §8.1) and writes Arrow IPC or Parquet; `calibrate --obs` reads all three as they are",
                a.input.display()
            );
        }
    }
    let extension = a
        .output
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let named = match extension.as_deref() {
        Some("parquet") => Some("parquet"),
        Some("arrow" | "feather" | "ipc") => Some("arrow"),
        _ => None,
    };
    if let (Some(to), Some(by_name)) = (a.to.as_deref(), named) {
        if to != by_name {
            bail!(
                "{}: --to {to} would write {} under a name that says {by_name}: name the file for the format, or drop --to",
                a.output.display(),
                if to == "parquet" { "Parquet" } else { "Arrow IPC" }
            );
        }
    }
    let parquet = match (a.to.as_deref(), extension.as_deref()) {
        (Some(to), _) => to == "parquet",
        (None, Some("parquet")) => true,
        (None, Some("arrow" | "feather" | "ipc")) => false,
        (None, other) => bail!(
            "{}: cannot tell the format to write from {}: name the file .arrow (Arrow IPC) or \
.parquet, or give --to arrow|parquet",
            a.output.display(),
            match other {
                Some(e) => format!("the extension `.{e}`"),
                None => "a name without an extension".into(),
            }
        ),
    };
    let format = if parquet {
        BatchFormat::Parquet
    } else {
        BatchFormat::ArrowIpc
    };
    let detector = match &a.camera {
        Some(p) => CameraFile::read(p)?.detector,
        None => navcal_models::frames::Detector {
            width: u32::MAX,
            height: u32::MAX,
            pixel_pitch_mm: 1.0,
        },
    };
    let (rows, skipped) = navcal_io::observations::arrow::convert_csv_to(
        &a.input,
        &a.output,
        detector,
        bad_rows_policy(a.skip_bad_rows),
        format,
    )?;
    report_skipped(&a.input, &skipped);
    eprintln!(
        "navcal: wrote {rows} rows from {} to {}",
        a.input.display(),
        a.output.display()
    );
    Ok(())
}

/// The files `convert` reads and writes.
fn convert_files(a: &ConvertArgs) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .input("INPUT", &a.input)
        .input_opt("--camera", a.camera.as_ref())
        .output("OUTPUT", &a.output)
        .check()?;
    Ok(())
}
