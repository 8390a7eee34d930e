//! The observation file's column names and the bounds its readers enforce (docs/spec.md
//! §8.1): numbers the readers check and the error messages quote, so a leaf beneath both
//! (`error` names them, `fields` and `observations` apply them).

/// Longest accepted line: a longer one is an error, not an unbounded buffer.
pub const MAX_LINE: usize = 1 << 26;

/// The required columns, in the order the writer emits them.
pub const REQUIRED_COLUMNS: [&str; 9] = [
    "image", "q0", "q1", "q2", "q3", "s", "l", "ra_deg", "dec_deg",
];

/// The optional velocity columns (all three or none).
pub const VELOCITY_COLUMNS: [&str; 3] = ["vx_kms", "vy_kms", "vz_kms"];

/// Largest accepted deviation of a quaternion norm from 1; smaller ones are normalised.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Largest rotation (arcsec) between the attitudes of two rows of one image, compared
/// normalised and up to sign (docs/spec.md §8): far below any ADCS accuracy, far above the
/// rounding of a quaternion written with 9 or more significant digits.
pub const SAME_ATTITUDE_TOLERANCE_ARCSEC: f64 = 0.01;
