//! The C ABI of the core (`include/navcal_onboard.h`, docs/onboard.md "C API"): the caller
//! owns the state's memory (a buffer of [`navcal_onboard_state_size`] bytes, 8-aligned, e.g.
//! a static array), chooses the configuration (degree 1..=5, 0..=2 orbit harmonics) at
//! `init`, and drives the passes. Every function checks its pointers and the state's tag
//! and returns a status; none can unwind or abort.

use core::ffi::c_void;
use core::mem::{align_of, size_of};

use crate::engine::{Calibrator, Config, StageHealth, Star, Step};
use crate::status::Status;

/// Marks an initialised state ("navcalOB").
const MAGIC: u64 = 0x6e61_7663_616c_4f42;

/// The most polynomial terms per axis (degree 5) and harmonic coefficients (2 per angle).
pub const MAX_TERMS: usize = 21;
pub const MAX_ORBIT: usize = 12;

/// What [`navcal_onboard_get_result`] writes (C: `navcal_onboard_result`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavcalResult {
    pub degree: u32,
    pub harmonics: u32,
    /// Terms per axis: the first `terms` entries of `ax`, `ay` are meaningful.
    pub terms: u32,
    /// 1 while a pass or stage is still to run, 0 when the calibration has finished.
    pub running: u32,
    /// Pitch, roll, yaw, rad (ADCS → camera `M = Ry(p)·Rx(r)·Rz(y)ᵀ`).
    pub mounting_rad: [f64; 3],
    /// Harmonic coefficients, rad: `pitch.cos1, pitch.sin1, [pitch.cos2, pitch.sin2,] roll…`.
    pub orbit_rad: [f64; MAX_ORBIT],
    /// Polynomial coefficients on the scaled coordinates, rad.
    pub ax: [f64; MAX_TERMS],
    pub ay: [f64; MAX_TERMS],
}

/// Where a calibration starts (C: `navcal_onboard_start`): the configuration's degree and
/// harmonics, and the start values (the first `terms` of `ax`, `ay` and `6·harmonics` of
/// `orbit_rad` are read).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavcalStart {
    pub degree: u32,
    pub harmonics: u32,
    pub mounting_rad: [f64; 3],
    pub orbit_rad: [f64; MAX_ORBIT],
    pub ax: [f64; MAX_TERMS],
    pub ay: [f64; MAX_TERMS],
}

/// The state buffer: the tag, then the configuration's calibrator.
#[repr(C)]
struct Slot<C> {
    magic: u64,
    degree: u32,
    harmonics: u32,
    cal: C,
}

/// The head every slot starts with (read before the configuration is known).
#[repr(C)]
struct Head {
    magic: u64,
    degree: u32,
    harmonics: u32,
}

/// The calls a configuration answers, monomorphised per configuration.
trait Engine {
    fn begin_pass(&mut self) -> Status;
    fn add_star(&mut self, s: &Star) -> Status;
    fn end_pass(&mut self) -> Status;
    fn result(&self, degree: u32, harmonics: u32) -> NavcalResult;
    fn health(&self, step: Step) -> StageHealth;
}

impl<const NT: usize, const N2: usize, const NE: usize> Engine for Calibrator<NT, N2, NE> {
    fn begin_pass(&mut self) -> Status {
        Calibrator::begin_pass(self)
    }
    fn add_star(&mut self, s: &Star) -> Status {
        Calibrator::add_star(self, s)
    }
    fn end_pass(&mut self) -> Status {
        Calibrator::end_pass(self)
    }
    fn result(&self, degree: u32, harmonics: u32) -> NavcalResult {
        let mut out = NavcalResult {
            degree,
            harmonics,
            terms: NT as u32,
            running: u32::from(self.step().is_some()),
            mounting_rad: [0.0; 3],
            orbit_rad: [0.0; MAX_ORBIT],
            ax: [0.0; MAX_TERMS],
            ay: [0.0; MAX_TERMS],
        };
        let ext = self.external();
        for (dst, v) in out.mounting_rad.iter_mut().zip(ext.iter()) {
            *dst = *v;
        }
        for (dst, v) in out.orbit_rad.iter_mut().zip(ext.iter().skip(3)) {
            *dst = *v;
        }
        let (ax, ay) = self.coefficients();
        for (dst, v) in out.ax.iter_mut().zip(ax.iter()) {
            *dst = *v;
        }
        for (dst, v) in out.ay.iter_mut().zip(ay.iter()) {
            *dst = *v;
        }
        out
    }
    fn health(&self, step: Step) -> StageHealth {
        *Calibrator::health(self, step)
    }
}

/// Calls `$body` with `$t` the calibrator type of `(degree, harmonics)`, or evaluates
/// `$none` for an unsupported pair.
macro_rules! with_config {
    ($degree:expr, $harmonics:expr, $t:ident => $body:expr, $none:expr) => {
        match ($degree, $harmonics) {
            (1, 0) => {
                type $t = Calibrator<3, 6, 3>;
                $body
            }
            (2, 0) => {
                type $t = Calibrator<6, 12, 3>;
                $body
            }
            (3, 0) => {
                type $t = Calibrator<10, 20, 3>;
                $body
            }
            (4, 0) => {
                type $t = Calibrator<15, 30, 3>;
                $body
            }
            (5, 0) => {
                type $t = Calibrator<21, 42, 3>;
                $body
            }
            (1, 1) => {
                type $t = Calibrator<3, 6, 9>;
                $body
            }
            (2, 1) => {
                type $t = Calibrator<6, 12, 9>;
                $body
            }
            (3, 1) => {
                type $t = Calibrator<10, 20, 9>;
                $body
            }
            (4, 1) => {
                type $t = Calibrator<15, 30, 9>;
                $body
            }
            (5, 1) => {
                type $t = Calibrator<21, 42, 9>;
                $body
            }
            (1, 2) => {
                type $t = Calibrator<3, 6, 15>;
                $body
            }
            (2, 2) => {
                type $t = Calibrator<6, 12, 15>;
                $body
            }
            (3, 2) => {
                type $t = Calibrator<10, 20, 15>;
                $body
            }
            (4, 2) => {
                type $t = Calibrator<15, 30, 15>;
                $body
            }
            (5, 2) => {
                type $t = Calibrator<21, 42, 15>;
                $body
            }
            _ => $none,
        }
    };
}

/// Bytes of the state of `(degree, harmonics)`, 0 for an unsupported pair.
#[no_mangle]
pub extern "C" fn navcal_onboard_state_size(degree: u32, harmonics: u32) -> usize {
    with_config!(degree, harmonics, T => size_of::<Slot<T>>(), 0)
}

/// The checked head of an initialised state buffer.
///
/// # Safety
/// `state` is null or points to at least `size_of::<Head>()` readable bytes.
unsafe fn head(state: *const c_void) -> Result<(u32, u32), Status> {
    if state.is_null() {
        return Err(Status::NullPointer);
    }
    if !(state as usize).is_multiple_of(align_of::<u64>()) {
        return Err(Status::BadAlignment);
    }
    // SAFETY: non-null and aligned; the caller gives a buffer at least a head long.
    let h = unsafe { &*(state as *const Head) };
    if h.magic != MAGIC {
        return Err(Status::BadState);
    }
    Ok((h.degree, h.harmonics))
}

/// Runs `f` on the calibrator of an initialised state.
///
/// # Safety
/// `state` is null or a buffer [`navcal_onboard_init`] initialised and nothing else aliases.
unsafe fn with_engine(state: *mut c_void, f: impl FnOnce(&mut dyn Engine) -> Status) -> Status {
    // SAFETY: forwarded from the caller.
    let (degree, harmonics) = match unsafe { head(state) } {
        Ok(dh) => dh,
        Err(s) => return s,
    };
    with_config!(
        degree,
        harmonics,
        T => {
            // SAFETY: the tag says `init` wrote a `Slot<T>` here.
            let slot = unsafe { &mut *(state as *mut Slot<T>) };
            f(&mut slot.cal)
        },
        Status::BadState
    )
}

/// Initialise `state` (`size` bytes, 8-aligned) for the calibration `cfg` from `start`.
///
/// # Safety
/// Each pointer is null or valid for its read (and `state` for `size` bytes of writes).
#[no_mangle]
pub unsafe extern "C" fn navcal_onboard_init(
    state: *mut c_void,
    size: usize,
    cfg: *const Config,
    start: *const NavcalStart,
) -> i32 {
    if state.is_null() || cfg.is_null() || start.is_null() {
        return Status::NullPointer as i32;
    }
    if !(state as usize).is_multiple_of(align_of::<u64>()) {
        return Status::BadAlignment as i32;
    }
    // SAFETY: non-null, valid for reads (the caller).
    let (cfg, start) = unsafe { (*cfg, *start) };
    let status = with_config!(
        start.degree,
        start.harmonics,
        T => {
            if size < size_of::<Slot<T>>() {
                Status::BufferTooSmall
            } else {
                // SAFETY: aligned and at least a `Slot<T>` long (checked above).
                unsafe { init_slot::<T>(state, &cfg, &start) }
            }
        },
        Status::BadConfig
    );
    status as i32
}

/// A configuration's start in place, as [`navcal_onboard_init`] calls it.
trait FromStart: Sized {
    const EMPTY: Self;
    fn reset_from(&mut self, cfg: &Config, start: &NavcalStart) -> Result<(), Status>;
}

impl<const NT: usize, const N2: usize, const NE: usize> FromStart for Calibrator<NT, N2, NE> {
    const EMPTY: Self = Calibrator::EMPTY;

    fn reset_from(&mut self, cfg: &Config, start: &NavcalStart) -> Result<(), Status> {
        let mut a = [0.0; NT];
        let mut b = [0.0; NT];
        for (d, v) in a.iter_mut().zip(start.ax.iter()) {
            *d = *v;
        }
        for (d, v) in b.iter_mut().zip(start.ay.iter()) {
            *d = *v;
        }
        let orbit = start
            .orbit_rad
            .get(..NE.saturating_sub(3))
            .ok_or(Status::BadConfig)?;
        self.reset(*cfg, start.mounting_rad, &a, &b, orbit)
    }
}

/// The state is placed in the buffer as the empty constant and started there, so `init`
/// needs no stack copy of it; the tag is written last, only when the start is valid.
///
/// # Safety
/// `state` is aligned and at least `size_of::<Slot<T>>()` bytes of writable memory.
unsafe fn init_slot<T: FromStart>(state: *mut c_void, cfg: &Config, start: &NavcalStart) -> Status {
    let slot = state as *mut Slot<T>;
    // SAFETY: aligned and big enough for a `Slot<T>` (the caller).
    unsafe {
        core::ptr::write(
            slot,
            Slot {
                magic: 0,
                degree: start.degree,
                harmonics: start.harmonics,
                cal: T::EMPTY,
            },
        )
    };
    // SAFETY: just written, and nothing else refers to it.
    let slot = unsafe { &mut *slot };
    match slot.cal.reset_from(cfg, start) {
        Ok(()) => {
            slot.magic = MAGIC;
            Status::Ok
        }
        Err(s) => s,
    }
}

/// Start a pass over the stored stars.
///
/// # Safety
/// `state` is null or a state [`navcal_onboard_init`] initialised.
#[no_mangle]
pub unsafe extern "C" fn navcal_onboard_begin_pass(state: *mut c_void) -> i32 {
    // SAFETY: forwarded from the caller.
    unsafe { with_engine(state, |e| e.begin_pass()) as i32 }
}

/// Fold one star into the pass under way.
///
/// # Safety
/// `state` as [`navcal_onboard_begin_pass`]; `star` null or valid for a read.
#[no_mangle]
pub unsafe extern "C" fn navcal_onboard_add_star(state: *mut c_void, star: *const Star) -> i32 {
    if star.is_null() {
        return Status::NullPointer as i32;
    }
    // SAFETY: non-null, valid for a read (the caller).
    let star = unsafe { *star };
    // SAFETY: forwarded from the caller.
    unsafe { with_engine(state, |e| e.add_star(&star)) as i32 }
}

/// End the pass: `NAVCAL_ONBOARD_CONTINUE` (replay the stars again), `NAVCAL_ONBOARD_DONE`,
/// or a failure.
///
/// # Safety
/// As [`navcal_onboard_begin_pass`].
#[no_mangle]
pub unsafe extern "C" fn navcal_onboard_end_pass(state: *mut c_void) -> i32 {
    // SAFETY: forwarded from the caller.
    unsafe { with_engine(state, |e| e.end_pass()) as i32 }
}

/// The current iterate (the result once `end_pass` said done).
///
/// # Safety
/// `state` as [`navcal_onboard_begin_pass`]; `out` null or valid for a write.
#[no_mangle]
pub unsafe extern "C" fn navcal_onboard_get_result(
    state: *mut c_void,
    out: *mut NavcalResult,
) -> i32 {
    if out.is_null() {
        return Status::NullPointer as i32;
    }
    // SAFETY: forwarded from the caller.
    let (degree, harmonics) = match unsafe { head(state) } {
        Ok(dh) => dh,
        Err(s) => return s as i32,
    };
    // SAFETY: forwarded from the caller; `out` is non-null and writable.
    unsafe {
        with_engine(state, |e| {
            *out = e.result(degree, harmonics);
            Status::Ok
        }) as i32
    }
}

/// The health of stage 0 (external) or 1 (internal).
///
/// # Safety
/// `state` as [`navcal_onboard_begin_pass`]; `out` null or valid for a write.
#[no_mangle]
pub unsafe extern "C" fn navcal_onboard_get_health(
    state: *mut c_void,
    stage: u32,
    out: *mut StageHealth,
) -> i32 {
    if out.is_null() {
        return Status::NullPointer as i32;
    }
    let step = match stage {
        0 => Step::External,
        1 => Step::Internal,
        _ => return Status::BadConfig as i32,
    };
    // SAFETY: forwarded from the caller; `out` is non-null and writable.
    unsafe {
        with_engine(state, |e| {
            *out = e.health(step);
            Status::Ok
        }) as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = include_str!("../include/navcal_onboard.h");

    /// `#define NAME VALUE` of the header, the value without its `u` suffix or parentheses.
    fn define(name: &str) -> Option<i64> {
        HEADER.lines().find_map(|l| {
            let mut it = l.split_whitespace();
            (it.next() == Some("#define") && it.next() == Some(name)).then(|| {
                let v = it.next().unwrap().trim_matches(|c| c == '(' || c == ')');
                v.trim_end_matches('u').parse().unwrap()
            })
        })
    }

    #[test]
    fn the_header_states_the_statuses_stages_and_sizes_of_the_library() {
        let statuses = [
            ("OK", Status::Ok),
            ("CONTINUE", Status::Continue),
            ("DONE", Status::Done),
            ("NULL_POINTER", Status::NullPointer),
            ("BAD_ALIGNMENT", Status::BadAlignment),
            ("BUFFER_TOO_SMALL", Status::BufferTooSmall),
            ("BAD_CONFIG", Status::BadConfig),
            ("BAD_STATE", Status::BadState),
            ("BAD_STAR", Status::BadStar),
            ("BEHIND_CAMERA", Status::BehindCamera),
            ("TOO_FEW_STARS", Status::TooFewStars),
            ("SINGULAR", Status::Singular),
            ("NOT_FINITE", Status::NotFinite),
            ("REJECTED", Status::Rejected),
        ];
        for (name, s) in statuses {
            assert_eq!(
                define(&format!("NAVCAL_ONBOARD_{name}")),
                Some(s as i64),
                "{name}"
            );
        }
        use crate::engine::*;
        for (name, v) in [
            ("STAGES_EXTERNAL", STAGES_EXTERNAL),
            ("STAGES_INTERNAL", STAGES_INTERNAL),
            ("STAGES_STEPWISE", STAGES_STEPWISE),
            ("STAGE_NOT_RUN", STAGE_NOT_RUN),
            ("STAGE_RUNNING", STAGE_RUNNING),
            ("STAGE_CONVERGED_STEP", STAGE_CONVERGED_STEP),
            ("STAGE_CONVERGED_STALL", STAGE_CONVERGED_STALL),
            ("STAGE_ITERATION_CAP", STAGE_ITERATION_CAP),
            ("STAGE_FAILED", STAGE_FAILED),
        ] {
            assert_eq!(
                define(&format!("NAVCAL_ONBOARD_{name}")),
                Some(i64::from(v)),
                "{name}"
            );
        }
        assert_eq!(
            define("NAVCAL_ONBOARD_MAX_ITERATIONS"),
            Some(MAX_ITERATIONS as i64)
        );
        assert_eq!(define("NAVCAL_ONBOARD_MAX_TERMS"), Some(MAX_TERMS as i64));
        assert_eq!(define("NAVCAL_ONBOARD_MAX_ORBIT"), Some(MAX_ORBIT as i64));
        for d in 1..=5u32 {
            let want = navcal_onboard_state_size(d, 0) as i64;
            assert_eq!(
                define(&format!("NAVCAL_ONBOARD_STATE_BYTES_D{d}")),
                Some(want),
                "D{d}"
            );
        }
        // Every exported function is declared, with the parameter count of the Rust side.
        for (f, params) in [
            ("navcal_onboard_state_size(", 2),
            ("navcal_onboard_init(", 4),
            ("navcal_onboard_begin_pass(", 1),
            ("navcal_onboard_add_star(", 2),
            ("navcal_onboard_end_pass(", 1),
            ("navcal_onboard_get_result(", 2),
            ("navcal_onboard_get_health(", 3),
        ] {
            let at = HEADER.find(f).unwrap_or_else(|| panic!("{f} not declared"));
            let decl = &HEADER[at..at + HEADER[at..].find(')').unwrap()];
            assert_eq!(decl.matches(',').count() + 1, params, "{decl}");
        }
    }

    /// The state per configuration (docs/onboard.md quotes this table); the paper's
    /// stepwise cubic with the attitude term fits in 16 KiB.
    #[test]
    fn state_sizes_per_configuration() {
        println!("| degree | harmonics | state bytes |");
        for h in 0..=2u32 {
            for d in 1..=5u32 {
                println!("| {d} | {h} | {} |", navcal_onboard_state_size(d, h));
            }
        }
        assert!(navcal_onboard_state_size(3, 0) <= 16 * 1024);
        assert_eq!(navcal_onboard_state_size(6, 0), 0);
        assert_eq!(navcal_onboard_state_size(3, 3), 0);
        assert_eq!(
            navcal_onboard_state_size(3, 0),
            size_of::<crate::engine::Degree3>() + 16
        );
    }

    #[test]
    fn bad_pointers_and_buffers_are_statuses() {
        let cfg = Config::paper(1024, 1024);
        let m = [0.5, 0.3, 0.2];
        let start = |degree| NavcalStart {
            degree,
            harmonics: 0,
            mounting_rad: m,
            orbit_rad: [0.0; MAX_ORBIT],
            ax: [0.0; MAX_TERMS],
            ay: [0.0; MAX_TERMS],
        };
        let mut buf = vec![0u64; 4096];
        let p = buf.as_mut_ptr() as *mut c_void;
        unsafe {
            let init = |state: *mut c_void, size: usize, degree: u32| {
                navcal_onboard_init(state, size, &cfg, &start(degree))
            };
            assert_eq!(
                init(core::ptr::null_mut(), 1 << 15, 3),
                Status::NullPointer as i32
            );
            assert_eq!(init(p, 16, 3), Status::BufferTooSmall as i32);
            assert_eq!(
                init((p as *mut u8).add(1) as *mut c_void, 1 << 15, 3),
                Status::BadAlignment as i32
            );
            assert_eq!(init(p, 1 << 15, 7), Status::BadConfig as i32);
            // Not initialised: every call refuses the state.
            assert_eq!(navcal_onboard_begin_pass(p), Status::BadState as i32);
            assert_eq!(init(p, 1 << 15, 3), Status::Ok as i32);
            let star = Star {
                image: 0,
                q: [1.0, 0.0, 0.0, 0.0],
                v: [0.0, 0.0, 1.0],
                s: 1.0,
                l: 1.0,
                t: 0.0,
            };
            assert_eq!(navcal_onboard_add_star(p, &star), Status::BadState as i32);
            assert_eq!(navcal_onboard_end_pass(p), Status::BadState as i32);
            assert_eq!(navcal_onboard_begin_pass(p), Status::Ok as i32);
            assert_eq!(navcal_onboard_begin_pass(p), Status::BadState as i32);
            assert_eq!(
                navcal_onboard_add_star(p, core::ptr::null()),
                Status::NullPointer as i32
            );
            let bad = Star {
                s: f64::NAN,
                ..star
            };
            assert_eq!(navcal_onboard_add_star(p, &bad), Status::BadStar as i32);
            let mut h = core::mem::zeroed::<StageHealth>();
            assert_eq!(navcal_onboard_get_health(p, 0, &mut h), Status::Ok as i32);
            assert_eq!(h.stars_skipped, 1);
            assert_eq!(
                navcal_onboard_get_health(p, 2, &mut h),
                Status::BadConfig as i32
            );
            // Too few stars for three angles: a failure status, and the state stays usable.
            assert_eq!(navcal_onboard_end_pass(p), Status::TooFewStars as i32);
            assert_eq!(navcal_onboard_begin_pass(p), Status::BadState as i32);
            let mut r = core::mem::zeroed::<NavcalResult>();
            assert_eq!(navcal_onboard_get_result(p, &mut r), Status::Ok as i32);
            assert_eq!((r.degree, r.terms, r.running), (3, 10, 0));
            assert_eq!(r.mounting_rad, m);
            // A refused start over a used state leaves nothing to call.
            let bad = Config {
                sigma_t: f64::NAN,
                ..cfg
            };
            assert_eq!(
                navcal_onboard_init(p, 1 << 15, &bad, &start(3)),
                Status::BadConfig as i32
            );
            assert_eq!(
                navcal_onboard_get_result(p, &mut r),
                Status::BadState as i32
            );
        }
    }
}
