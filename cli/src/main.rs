//! `navcal`: the command line. It parses, wires and prints; every piece of work lives in
//! the library crates. docs/spec.md §9 fixes `calibrate` and `los`; the rest is navcal's own.
//! Errors go through one reporting layer (anyhow) that prints the whole cause chain as one
//! paragraph on stderr and exits non-zero.

mod bench;
mod calibrate;
mod camera;
mod compare;
mod convert;
mod extract;
mod identify;
mod interop;
mod lis_db;
mod progress;
mod render;
mod report;
mod run_files;
mod sim;
mod study;
mod track;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "navcal",
    version,
    about = "On-orbit geometric calibration of optical navigation cameras and star trackers",
    long_about = "navcal estimates a camera's mounting angles (external) and its pixel-to-line-of-sight \
mapping (internal) from identified stars, with streaming normal equations (constant memory), \
and evaluates the result. See README.md and docs/."
)]
struct Cli {
    /// No progress bars or spinners on stderr (they are drawn only on a terminal anyway).
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Calibrate a camera from an observation file (docs/spec.md §9).
    Calibrate(Box<calibrate::CalibrateArgs>),
    /// Print each pixel's unit line of sight from a calibration (docs/spec.md §9).
    Los(calibrate::LosArgs),
    /// Write a calibration as SPICE kernels, a FITS WCS with SIP, or OpenCV's camera model (docs/interop.md).
    Export(interop::ExportArgs),
    /// Read another tool's solution: FITS WCS, astrometry.net .corr, tetra3 JSON, SPICE kernels (docs/interop.md).
    Import(interop::ImportArgs),
    /// Simulate observations of a scenario (docs/spec.md §7): obs.csv, check.csv, camera.toml, truth.json.
    Simulate(sim::SimulateArgs),
    /// Evaluate a calibration against a simulation's truth (docs/spec.md §6).
    Evaluate(sim::EvaluateArgs),
    /// Simulate → calibrate → evaluate from one config file.
    Run(sim::RunArgs),
    /// Run an experiment and write its report: the paper's E1, E2, E3 (`paper`), the images
    /// front half (`images`) or the time-varying camera (`thermal`).
    Experiment(sim::ExperimentArgs),
    /// Joint versus stepwise: schemes × models × solvers over Monte Carlo runs, with diagnostics.
    Compare(compare::CompareArgs),
    /// Statistical studies: `mc` (E2 Monte Carlo against the Cramér-Rao bound), `robust` (misidentified stars).
    Study(study::StudyArgs),
    /// Performance measurements: fold throughput, end-to-end calibrate, peak memory, threads.
    Bench(bench::BenchArgs),
    /// Extract stars from images: background, detection, centroids (docs/spec.md §14.3).
    Extract(extract::ExtractArgs),
    /// Render a scenario's sky as star images (docs/spec.md §14.2): images, attitude.csv, stars_truth.csv.
    Render(render::RenderArgs),
    /// Convert an observation CSV to Arrow IPC or Parquet, the binary formats `calibrate` also
    /// reads.
    Convert(convert::ConvertArgs),
    /// Identify detected stars against a catalog from a prior attitude and mounting (docs/spec.md §14.4).
    Identify(identify::IdentifyArgs),
    /// Lost-in-space pattern databases: `build` from a catalog, `info` (docs/spec.md §14.5).
    LisDb(lis_db::LisDbArgs),
    /// Track the calibration image batch by image batch with a forgetting filter (docs/spec.md §15).
    Track(track::TrackArgs),
}

/// Writing to a closed pipe (`navcal los … | head`) ends the process quietly, as it ends every
/// Unix tool: Rust's runtime ignores SIGPIPE, which turns the write into an EPIPE error and
/// `println!` into a panic ("internal error"), so the default action is restored first.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called once at the start of main, before any thread exists; SIG_DFL is a
    // valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    default_sigpipe();
    // A panic is a bug; still, report it as one paragraph and a non-zero exit, no backtrace.
    // A panic the Arrow reader catches inside its decoder is a corrupt file, reported as an
    // error by the reader itself.
    std::panic::set_hook(Box::new(|info| {
        if !navcal_io::observations::arrow::decoding_file_bytes() {
            eprintln!("navcal: internal error (please report): {info}");
        }
    }));
    let cli = negatives_are_values(Cli::command())
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m))
        .unwrap_or_else(|e| parse_error(e));
    progress::set_quiet(cli.quiet);
    let result = match cli.command {
        Command::Calibrate(a) => calibrate::calibrate(*a),
        Command::Los(a) => calibrate::los(a),
        Command::Export(a) => interop::export_cmd(a),
        Command::Import(a) => interop::import_cmd(a),
        Command::Simulate(a) => sim::simulate_cmd(a),
        Command::Evaluate(a) => sim::evaluate_cmd(a),
        Command::Run(a) => sim::run_cmd(a),
        Command::Experiment(a) => sim::experiment_cmd(a),
        Command::Compare(a) => compare::compare_cmd(a),
        Command::Study(a) => study::study_cmd(a),
        Command::Bench(a) => bench::bench_cmd(a),
        Command::Convert(a) => convert::convert(a),
        Command::Extract(a) => extract::extract_cmd(a),
        Command::Render(a) => render::render_cmd(a),
        Command::Identify(a) => identify::identify_cmd(a),
        Command::LisDb(a) => lis_db::lis_db_cmd(a),
        Command::Track(a) => track::track_cmd(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("navcal: error: {}", paragraph(&e));
            ExitCode::from(exit_status(&e))
        }
    }
}

/// Every flag that takes a value takes a negative number too (`--threads -1`,
/// `--saturation -5`), so the value reaches the flag's range check instead of being read as
/// an unknown flag (docs/spec.md §9).
fn negatives_are_values(cmd: clap::Command) -> clap::Command {
    cmd.mut_args(|a| {
        if a.get_action().takes_values() {
            a.allow_negative_numbers(true)
        } else {
            a
        }
    })
    .mut_subcommands(negatives_are_values)
}

/// The output directory of a config-driven command (`run`, `compare`): `--out` when given,
/// else `out/COMMAND/CONFIG` with the config file's stem, relative to the current directory,
/// so two configs (or two commands) never write into, or overwrite, one folder.
pub(crate) fn default_out(
    out: &Option<std::path::PathBuf>,
    command: &str,
    config: &std::path::Path,
) -> std::path::PathBuf {
    out.clone().unwrap_or_else(|| {
        let stem = config
            .file_stem()
            .map_or("config".into(), |s| s.to_string_lossy());
        std::path::Path::new("out")
            .join(command)
            .join(stem.as_ref())
    })
}

/// A whole-number flag's parser that refuses values below `lo` with the bound in the message
/// (`--seeds 0: must be a whole number, 1 or more`); negative numbers reach it too.
pub(crate) fn at_least(lo: i64) -> clap::builder::RangedI64ValueParser<usize> {
    clap::builder::RangedI64ValueParser::new().range(lo..)
}

/// A parse error. A flag value that is not allowed is invalid input, status 1 (docs/spec.md
/// §10), whichever check found it (`--model fisheye` is refused by the parser, `--scheme
/// fisheye` by the request: both exit 1); a whole number outside its flag's range
/// (`--min-area -1`, `--degree 9`) is said in words naming that range. Usage errors (an
/// unknown or missing flag) are the parser's own, status 2.
fn parse_error(e: clap::Error) -> ! {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    if e.kind() == ErrorKind::ValueValidation {
        if let (Some(ContextValue::String(arg)), Some(ContextValue::String(value))) = (
            e.get(ContextKind::InvalidArg),
            e.get(ContextKind::InvalidValue),
        ) {
            if let Some(range) = whole_number_range(&e.to_string(), value) {
                let flag = arg.split_whitespace().next().unwrap_or(arg);
                eprintln!("navcal: error: {flag} {value}: must be a whole number{range}");
                std::process::exit(1);
            }
        }
    }
    // A flag given without its value (`--camera` at the end) is a usage error, status 2:
    // clap reports it as an invalid empty value.
    let no_value = matches!(
        e.get(ContextKind::InvalidValue),
        Some(ContextValue::String(v)) if v.is_empty()
    );
    if !no_value
        && matches!(
            e.kind(),
            ErrorKind::ValueValidation | ErrorKind::InvalidValue
        )
    {
        eprint!("{}", e.render());
        std::process::exit(1);
    }
    e.exit()
}

/// The range a whole number `value` fell outside, in words, from clap's message: a ranged
/// parser says `9 is not in 1..=5` (or `1..9223372036854775807` when open above), an
/// unsigned one without a range refuses a negative number as an "invalid digit" (0 or more).
fn whole_number_range(text: &str, value: &str) -> Option<String> {
    value.parse::<i64>().ok()?;
    if let Some(rest) = text.split("is not in ").nth(1) {
        let bounds = rest.split_whitespace().next()?;
        let (lo, hi) = match bounds.split_once("..=") {
            Some((lo, hi)) => (lo, hi),
            None => bounds.split_once("..")?,
        };
        let (lo, hi): (i64, i64) = (lo.parse().ok()?, hi.parse().ok()?);
        // An upper bound of a type's size (u32::MAX, i64::MAX) is no bound for a person.
        return Some(if hi >= i64::from(u32::MAX) {
            format!(", {lo} or more")
        } else {
            format!(" from {lo} to {hi}")
        });
    }
    (text.contains("invalid digit") && value.starts_with('-')).then(|| ", 0 or more".to_string())
}

/// The error and its causes as one paragraph, `a: b: c`. A message that already ends with
/// its cause's text (a library error quoting its `source`) does not repeat it.
fn paragraph(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.ends_with(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// The exit status of an error (docs/spec.md §10): 3 a solve stopped at its iteration cap,
/// 4 a solve failed numerically, 1 anything else (2 is clap's, for usage errors).
fn exit_status(e: &anyhow::Error) -> u8 {
    for cause in e.chain() {
        if cause.is::<calibrate::Unconverged>() {
            return 3;
        }
        if let Some(navcal_pipeline::PipelineError::SolveFailed { .. }) = cause.downcast_ref() {
            return 4;
        }
    }
    1
}
