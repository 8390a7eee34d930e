#![no_main]
//! `catalog_hip2`: see navcal_fuzz_targets::catalog_hip2 and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::catalog_hip2(data);
});
