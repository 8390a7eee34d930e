//! navcal-onboard: the paper's stepwise calibration (docs/spec.md §4-§5, eqs. 14-25) as an
//! allocation-free, `no_std` core that a flight computer can link (docs/onboard.md). A fixed
//! state, its size known at compile time from the polynomial degree and the number of orbit
//! harmonics ([`engine::Calibrator`]), fed one star at a time over passes; every fallible
//! call returns a [`Status`]; a C ABI ([`ffi`], `include/navcal_onboard.h`).
//!
//! No allocator, no std, no panics: indexing goes through `get` (a miss is NaN or a status,
//! never a panic) and the lints below refuse the constructs that can panic. The staticlib's
//! panic handler calls an undefined symbol, so a panic path the optimiser could not remove
//! would show in `nm -u` (scripts/test.sh checks it).

#![cfg_attr(not(test), no_std)]
#![cfg_attr(
    not(test),
    deny(
        clippy::indexing_slicing,
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::todo,
        clippy::unimplemented,
        clippy::unreachable,
        clippy::integer_division,
        clippy::modulo_arithmetic
    )
)]

#[cfg(feature = "host")]
extern crate std;

pub mod engine;
pub mod ffi;
/// Ground code (never in the staticlib): std, and indexing into host vectors.
#[cfg(feature = "host")]
#[allow(clippy::indexing_slicing)]
pub mod host;
pub mod linalg;
pub mod polynomial;
pub mod rotation;
pub mod status;

pub use engine::{
    Calibrator, Config, Degree1, Degree2, Degree3, Degree3Orbit1, Degree3Orbit2, Degree4, Degree5,
    StageHealth, Star, Step, MAX_HARMONICS, MAX_ITERATIONS, STAGES_EXTERNAL, STAGES_INTERNAL,
    STAGES_STEPWISE,
};
pub use status::Status;

/// Only the staticlib has no std to provide a panic handler. No call of the core can panic
/// (see the lints above); the handler names an undefined symbol so that a panic path left
/// in the optimised library fails the `nm -u` check instead of linking silently.
#[cfg(all(feature = "panic-handler", not(test)))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    extern "C" {
        fn navcal_onboard_panic_is_reachable() -> !;
    }
    // SAFETY: the symbol does not exist; this call is only ever linked if a panic path
    // survived optimisation, which the staticlib's symbol check reports.
    unsafe { navcal_onboard_panic_is_reachable() }
}
