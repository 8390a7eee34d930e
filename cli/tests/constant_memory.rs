//! Peak memory of `navcal calibrate` is flat in the number of rows (docs/spec.md §5, the
//! streaming solve in constant memory; issue 24): the peak RSS on a file of
//! [`LARGE`] rows is at most [`MAX_RATIO`] times the one on [`SMALL`] rows, for CSV, Arrow
//! IPC and Parquet input, plain, with the per-image attitude term and with a robust loss.
//!
//! The peak is measured, not timed: each calibration runs as a child of
//! `navcal bench --measure-child`, a small process that reads the child's `ru_maxrss` from
//! `wait4` (Linux hands a parent's peak RSS to a child across fork and exec, so this test's
//! own process, which has written the files, must not be the parent). The data come from the
//! bench's seeded generator (`navcal bench --generate`, 10 stars an image, image ids
//! increasing), converted by `navcal convert`. The growth this guards against was ~34 bytes a
//! row (one hash-map entry per image in the validation): ~10 MB at [`LARGE`] rows over a
//! ~10 MB peak.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Rows of the small and the large file.
const SMALL: u64 = 10_000;
const LARGE: u64 = 300_000;
/// Largest accepted peak(LARGE) / peak(SMALL) (issue 24's target from 10⁴ rows up).
const MAX_RATIO: f64 = 1.2;

/// The binary under test; `NAVCAL_MEMORY_TEST_BIN` names another (an older build, to see
/// the test fail where memory grows).
fn binary() -> PathBuf {
    std::env::var_os("NAVCAL_MEMORY_TEST_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_navcal")))
}

fn navcal(args: &[&OsStr]) -> String {
    let out = Command::new(binary())
        .args(args)
        .output()
        .expect("navcal runs");
    assert!(
        out.status.success(),
        "navcal {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// One data set: the observation CSV, its Arrow and Parquet conversions, the camera.
struct Data {
    dir: PathBuf,
    camera: PathBuf,
}

impl Data {
    fn write(root: &Path, rows: u64) -> Self {
        let dir = root.join(format!("n{rows}"));
        let n = rows.to_string();
        navcal(&[
            "bench".as_ref(),
            "--generate".as_ref(),
            dir.as_os_str(),
            "--rows".as_ref(),
            n.as_ref(),
        ]);
        let camera = dir.join("camera.toml");
        for out in ["obs.arrow", "obs.parquet"] {
            navcal(&[
                "convert".as_ref(),
                dir.join("obs.csv").as_os_str(),
                dir.join(out).as_os_str(),
                "--camera".as_ref(),
                camera.as_os_str(),
            ]);
        }
        Self { dir, camera }
    }

    /// Peak RSS (bytes) of `navcal calibrate` on `obs` (a file name in the data set's folder)
    /// with `flags`.
    fn peak_rss(&self, obs: &str, flags: &[&str]) -> u64 {
        let out = self.dir.join("calib.json");
        let mut args: Vec<&OsStr> = ["bench", "--measure-child", "calibrate", "--camera"]
            .iter()
            .map(OsStr::new)
            .collect();
        let obs = self.dir.join(obs);
        args.extend([
            self.camera.as_os_str(),
            "--obs".as_ref(),
            obs.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--scratch-dir".as_ref(),
            self.dir.as_os_str(),
        ]);
        args.extend(flags.iter().map(OsStr::new));
        let stdout = navcal(&args);
        // `wall_s cpu_s max_rss_bytes`, the last line of the measuring process.
        let line = stdout.lines().last().unwrap_or_default();
        let rss = line.split_whitespace().nth(2).and_then(|v| v.parse().ok());
        rss.unwrap_or_else(|| panic!("no usage line in {stdout:?}"))
    }
}

/// Calibrates the small and the large data set from each of `files`, plain, with the
/// attitude term and with a robust loss; fails naming every case whose peak grows.
fn check_flat(files: &[&str]) {
    let root = tempfile::tempdir().unwrap();
    let small = Data::write(root.path(), SMALL);
    let large = Data::write(root.path(), LARGE);
    let mut report = Vec::new();
    let mut failed = Vec::new();
    for obs in files {
        for flags in [
            &[][..],
            &["--attitude-sigma-arcsec", "3600"][..],
            &["--robust", "cauchy"][..],
        ] {
            let (a, b) = (small.peak_rss(obs, flags), large.peak_rss(obs, flags));
            let ratio = b as f64 / a as f64;
            let line = format!(
                "{obs} {flags:?}: peak RSS {:.1} MB at {SMALL} rows, {:.1} MB at {LARGE}: {ratio:.3}x",
                a as f64 / 1e6,
                b as f64 / 1e6
            );
            if ratio > MAX_RATIO {
                failed.push(line.clone());
            }
            report.push(line);
        }
    }
    eprintln!("{}", report.join("\n"));
    assert!(
        failed.is_empty(),
        "peak memory grows with the rows (more than {MAX_RATIO}x from {SMALL} to {LARGE}):\n{}",
        failed.join("\n")
    );
}

#[test]
fn peak_memory_of_calibrate_is_flat_in_the_rows_csv_and_arrow() {
    check_flat(&["obs.csv", "obs.arrow"]);
}

/// Parquet as `navcal convert` writes it (row groups of 64 Ki rows, no dictionaries): before
/// that change 18.3 MB at 10⁴ rows and 23.3 MB at 3·10⁵ (1.28x) — the reader held the one
/// row group's chunks and each column's dictionary page.
#[test]
fn peak_memory_of_calibrate_is_flat_in_the_rows_parquet() {
    check_flat(&["obs.parquet"]);
}
