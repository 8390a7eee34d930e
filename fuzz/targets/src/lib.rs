//! navcal-fuzz-targets: one entry point per file parser navcal has (docs/fuzzing.md), each
//! taking the raw bytes of a file and calling the library's public reader the CLI uses, then
//! the first steps the CLI takes with what it read. The cargo-fuzz binaries in `fuzz/`
//! call these functions, and so does this crate's replay test (`tests/replay.rs`), on stable
//! Rust, over the regression corpus (`fuzz/regressions/<target>/`) and a slice of each seed
//! corpus (`fuzz/seeds/<target>/`).
//!
//! A target must never panic, abort, or run long on any input: a bad file is an `Err` of the
//! reader, which the target drops. Readers that take only a path get the bytes through a
//! scratch file ([`scratch`]) on tmpfs (`/dev/shm`) when there is one.
//!
//! May depend on every library crate; nothing depends on it.

mod checkpoint;
mod images;
mod observations;
mod scratch;
mod small;
mod stars;

pub use checkpoint::checkpoint;
pub use images::{bmp, fits, jpeg, png, png_crc, tiff};
pub use observations::{obs_arrow, obs_csv, obs_parquet};
pub use small::{
    attitude_corrections, calibration_json, camera_toml, experiment_configs, pixels_csv,
    scenario_toml, truth_json,
};
pub use stars::{
    attitude_csv, catalog_csv, catalog_gaia, catalog_hip2, catalog_tycho2, lis_db, lis_db_sealed,
    stars_csv,
};

/// What a target made of a file: read (`Ok`), or refused by its reader with this message.
pub type Outcome = Result<(), String>;

/// A fuzz target: the bytes of one file.
pub type Target = fn(&[u8]) -> Outcome;

/// Every target by name: the name of its cargo-fuzz binary and of its corpus folders.
pub const TARGETS: &[(&str, Target)] = &[
    ("fits", fits),
    ("png", png),
    ("png_crc", png_crc),
    ("tiff", tiff),
    ("jpeg", jpeg),
    ("bmp", bmp),
    ("obs_csv", obs_csv),
    ("obs_arrow", obs_arrow),
    ("obs_parquet", obs_parquet),
    ("camera_toml", camera_toml),
    ("calibration_json", calibration_json),
    ("pixels_csv", pixels_csv),
    ("attitude_csv", attitude_csv),
    ("attitude_corrections", attitude_corrections),
    ("stars_csv", stars_csv),
    ("catalog_hip2", catalog_hip2),
    ("catalog_tycho2", catalog_tycho2),
    ("catalog_gaia", catalog_gaia),
    ("catalog_csv", catalog_csv),
    ("lis_db", lis_db),
    ("lis_db_sealed", lis_db_sealed),
    ("scenario_toml", scenario_toml),
    ("experiment_configs", experiment_configs),
    ("truth_json", truth_json),
    ("checkpoint", checkpoint),
];

/// The target called `name`.
pub fn target(name: &str) -> Option<Target> {
    TARGETS.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
}
