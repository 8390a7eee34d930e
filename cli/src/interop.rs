//! `navcal export` and `navcal import`: the flags of docs/spec.md §9 ("Other commands") mapped
//! onto navcal-interop's requests; a JSON report on stdout, one summary line on stderr.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use navcal_interop::export::{self, ExportRequest, Target};
use navcal_interop::import::{self, ImportRequest, Source};
use navcal_interop::spice::SpiceNames;

#[derive(Args, Debug)]
#[command(
    after_help = "Examples (calib.json from `navcal calibrate`; docs/interop.md loads each result in its own tool):
  navcal export --calib calib.json --to spice --out spice/
  navcal export --calib calib.json --to fits-wcs --attitude 0.5,0.5,0.5,0.5 --out image.wcs
  navcal export --calib calib.json --to opencv --out camera.yml --allow-residual"
)]
pub struct ExportArgs {
    /// Calibration result (JSON, docs/spec.md §8.4).
    #[arg(long)]
    pub calib: PathBuf,
    /// spice (a folder: FK `*.tf` and IK `*.ti`) | fits-wcs (a TAN-SIP header for one image) |
    /// opencv (FileStorage YAML, or JSON for a `.json` path)
    #[arg(long)]
    pub to: String,
    /// Output: a folder for spice, a file otherwise.
    #[arg(long)]
    pub out: PathBuf,
    /// fits-wcs: the image's attitude, scalar first, inertial → ADCS (as in observation files).
    #[arg(long, value_name = "Q0,Q1,Q2,Q3", allow_hyphen_values = true)]
    pub attitude: Option<String>,
    /// fits-wcs: the SIP order (default: the lowest of 2..7 within --max-error-px).
    #[arg(long)]
    pub sip_order: Option<u32>,
    /// Largest error allowed anywhere on the detector, px (default 0.01 for fits-wcs, 0.05 for opencv).
    #[arg(long, allow_negative_numbers = true)]
    pub max_error_px: Option<f64>,
    /// opencv: write the file even when the model is beyond --max-error-px (the residual is in it).
    #[arg(long)]
    pub allow_residual: bool,
    /// spice: the camera frame's name (also the kernels' file names, in lower case).
    #[arg(long, default_value = "NAVCAL_CAMERA")]
    pub frame_name: String,
    /// spice: the camera frame's and instrument's NAIF id.
    #[arg(long, default_value_t = -999100, allow_negative_numbers = true)]
    pub naif_id: i64,
    /// spice: the spacecraft (ADCS) frame the camera frame is fixed to; when given, it is the
    /// mission's own (not defined here); else NAVCAL_SPACECRAFT is defined as a placeholder.
    #[arg(long)]
    pub spacecraft_frame: Option<String>,
    /// spice: the spacecraft's NAIF id.
    #[arg(long, default_value_t = -999, allow_negative_numbers = true)]
    pub spacecraft_id: i64,
}

pub fn export_cmd(a: ExportArgs) -> Result<()> {
    export_files(&a)?;
    let target: Target = a.to.parse()?;
    let defaults = SpiceNames::default();
    let req = ExportRequest {
        calib: a.calib,
        target,
        out: a.out,
        attitude: a
            .attitude
            .as_deref()
            .map(export::parse_quaternion)
            .transpose()?,
        sip_order: a.sip_order,
        max_error_px: a.max_error_px,
        allow_residual: a.allow_residual,
        spice: SpiceNames {
            camera_frame: a.frame_name,
            camera_id: a.naif_id,
            define_spacecraft_frame: a.spacecraft_frame.is_none(),
            spacecraft_frame: a.spacecraft_frame.unwrap_or(defaults.spacecraft_frame),
            spacecraft_id: a.spacecraft_id,
        },
    };
    let report = export::export(&req)?;
    eprintln!("navcal: {}", export::summary(&report));
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

#[derive(Args, Debug)]
pub struct ImportArgs {
    #[command(subcommand)]
    pub what: ImportCommand,
}

/// Shared flags of the imports.
#[derive(Args, Debug, Default)]
pub struct DetectorArgs {
    /// Camera file (TOML): the detector and pixel pitch (and, for wcs, the mounting).
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Detector width, px (without --camera; 1 or more).
    #[arg(long, value_parser = detector_size())]
    pub width: Option<u32>,
    /// Detector height, px (without --camera; 1 or more).
    #[arg(long, value_parser = detector_size())]
    pub height: Option<u32>,
    /// Pixel pitch, mm (without --camera).
    #[arg(long, allow_negative_numbers = true)]
    pub pixel_pitch_mm: Option<f64>,
}

/// A detector size's parser: `0` and `-1` both get "1 or more" (a signed parse, so a
/// negative number reaches the range and is not an "invalid digit").
fn detector_size() -> clap::builder::RangedI64ValueParser<u32> {
    clap::builder::RangedI64ValueParser::new().range(1..=i64::from(u32::MAX))
}

#[derive(Subcommand, Debug)]
pub enum ImportCommand {
    /// A FITS WCS (TAN or TAN-SIP header, e.g. astrometry.net's `.wcs`) as a calibration: a
    /// navcal polynomial fitted to it.
    #[command(
        after_help = "Example (a real astrometry.net solution of a 1280 x 960 px, 4.65 um camera):
  navcal import wcs adapters/interop/tests/data/astrometry_net/test01.wcs --pixel-pitch-mm 0.00465 --max-error-px 0.05 --out wcs-calib.json"
    )]
    Wcs {
        /// The WCS file.
        file: PathBuf,
        /// Calibration to write (JSON).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        detector: DetectorArgs,
        /// The image's attitude (default: the body attitude the WCS implies through
        /// --camera's mounting; without a mounting, the camera frame itself).
        #[arg(long, value_name = "Q0,Q1,Q2,Q3", allow_hyphen_values = true)]
        attitude: Option<String>,
        /// Polynomial degree 1..5 (default: the lowest within --max-error-px).
        #[arg(long)]
        degree: Option<u32>,
        /// Largest error allowed against the WCS, px (default 0.01).
        #[arg(long, allow_negative_numbers = true)]
        max_error_px: Option<f64>,
    },
    /// astrometry.net match lists (`.corr`) as observations, each image's attitude from its `.wcs`.
    #[command(after_help = "Example:
  navcal import corr adapters/interop/tests/data/astrometry_net/test01.corr --out corr-obs.csv")]
    Corr {
        /// The `.corr` files (one image each, numbered in order from 0).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Observations to write (CSV, docs/spec.md §8.1).
        #[arg(long)]
        out: PathBuf,
        /// The `.wcs` of each `.corr`, in the same order (default: beside it, same name).
        #[arg(long)]
        wcs: Vec<PathBuf>,
        #[command(flatten)]
        detector: DetectorArgs,
    },
    /// tetra3 / cedar-solve solutions (JSON of `solve_from_image(..., return_matches=True)`) as observations.
    Tetra3 {
        /// Solution files (an object, or a list of them: one image each).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Observations to write (CSV).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        detector: DetectorArgs,
    },
    /// SPICE frames and instrument kernels as a starting camera (camera TOML for a pinhole or
    /// strict model, else calibration JSON).
    #[command(
        after_help = "Example (after `navcal export --calib calib.json --to spice --out spice/`):
  navcal import spice spice/navcal_camera.tf spice/navcal_camera.ti --out spice-calib.json"
    )]
    Spice {
        /// The kernels (text FK and IK).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// `.toml` (camera file) or `.json` (calibration).
        #[arg(long)]
        out: PathBuf,
        /// The instrument (default: the one the IK describes).
        #[arg(long, allow_negative_numbers = true)]
        instrument_id: Option<i64>,
        /// The spacecraft frame the mounting is relative to (default: where the TK chain ends).
        #[arg(long)]
        spacecraft_frame: Option<String>,
    },
}

fn detector_fields(req: &mut ImportRequest, d: DetectorArgs) {
    req.camera = d.camera;
    req.width = d.width;
    req.height = d.height;
    req.pixel_pitch_mm = d.pixel_pitch_mm;
}

pub fn import_cmd(a: ImportArgs) -> Result<()> {
    let mut req = ImportRequest::default();
    let source = match a.what {
        ImportCommand::Wcs {
            file,
            out,
            detector,
            attitude,
            degree,
            max_error_px,
        } => {
            req.inputs = vec![file];
            req.out = out;
            detector_fields(&mut req, detector);
            req.attitude = attitude
                .as_deref()
                .map(export::parse_quaternion)
                .transpose()?;
            req.degree = degree;
            req.max_error_px = max_error_px;
            Source::Wcs
        }
        ImportCommand::Corr {
            files,
            out,
            wcs,
            detector,
        } => {
            req.inputs = files;
            req.out = out;
            req.wcs = wcs;
            detector_fields(&mut req, detector);
            Source::Corr
        }
        ImportCommand::Tetra3 {
            files,
            out,
            detector,
        } => {
            req.inputs = files;
            req.out = out;
            detector_fields(&mut req, detector);
            Source::Tetra3
        }
        ImportCommand::Spice {
            files,
            out,
            instrument_id,
            spacecraft_frame,
        } => {
            req.inputs = files;
            req.out = out;
            req.instrument_id = instrument_id;
            req.spacecraft_frame = spacecraft_frame;
            Source::Spice
        }
    };
    import_files(&req)?;
    let report = import::import(source, &req)?;
    for n in &report.notes {
        eprintln!("navcal: note: {n}");
    }
    eprintln!("navcal: {}", import::summary(&report));
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

/// The files `export` reads and writes.
fn export_files(a: &ExportArgs) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .input("--calib", &a.calib)
        .output("--out", &a.out)
        .check()?;
    Ok(())
}

/// `navcal import`: the files it reads (the solutions or kernels, each `.corr`'s `.wcs`, the
/// camera file) against the one it writes.
fn import_files(req: &navcal_interop::import::ImportRequest) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .inputs("FILES", &req.inputs)
        .inputs("--wcs", &req.wcs)
        .input_opt("--camera", req.camera.as_ref())
        .output("--out", &req.out)
        .check()?;
    Ok(())
}
