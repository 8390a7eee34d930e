//! The status every fallible call of the core returns (docs/onboard.md "Failure statuses"):
//! one `i32`-sized code, 0 and positive for progress, negative for a failure. The C header
//! mirrors these values (`NAVCAL_ONBOARD_*`).

/// What a call did.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The call succeeded.
    Ok = 0,
    /// `end_pass`: another pass over the stored stars is needed.
    Continue = 1,
    /// `end_pass`: the calibration is finished (see each stage's [`crate::StageHealth`]).
    Done = 2,
    /// A pointer argument was null.
    NullPointer = -1,
    /// The state buffer is not aligned to 8 bytes.
    BadAlignment = -2,
    /// The state buffer is smaller than the configuration needs.
    BufferTooSmall = -3,
    /// A configuration value is out of range (degree, σ, tolerances, detector, stages).
    BadConfig = -4,
    /// A call out of order (a star outside a pass, a pass after the end, a state not
    /// initialised or of another configuration).
    BadState = -5,
    /// A star with a non-finite or degenerate field (zero quaternion or direction, no time
    /// for an orbit dependence); it is skipped and counted.
    BadStar = -6,
    /// A star is not in front of the camera at the current angles (`u3 ≤ 1e-6`); it is
    /// skipped and counted.
    BehindCamera = -7,
    /// Fewer residual rows than free parameters in a stage's first pass.
    TooFewStars = -8,
    /// A normal matrix is not positive definite or its scaled pivots spread by more than
    /// 1e14: the data do not determine the free parameters.
    Singular = -9,
    /// The cost of a pass is not finite.
    NotFinite = -10,
    /// A star was rejected by the σ gate (skipped and counted; not an error).
    Rejected = -11,
}

impl Status {
    /// Whether the status is a failure of the whole calibration (not a skipped star).
    pub fn is_fatal(self) -> bool {
        matches!(
            self,
            Status::TooFewStars | Status::Singular | Status::NotFinite
        )
    }
}
