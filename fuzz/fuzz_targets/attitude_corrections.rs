#![no_main]
//! `attitude_corrections`: see navcal_fuzz_targets::attitude_corrections and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::attitude_corrections(data);
});
