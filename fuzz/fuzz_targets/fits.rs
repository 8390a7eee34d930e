#![no_main]
//! `fits`: see navcal_fuzz_targets::fits and docs/fuzzing.md.

#[path = "../guards.rs"]
mod guards;
#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    if guards::fits_header_not_ascii(data) {
        return;
    }
    let _ = navcal_fuzz_targets::fits(data);
});
