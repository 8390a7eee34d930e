#![no_main]
//! `camera_toml`: see navcal_fuzz_targets::camera_toml and docs/fuzzing.md.

#[path = "../guards.rs"]
mod guards;
#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    if guards::camera_detector_too_large(data) {
        return;
    }
    let _ = navcal_fuzz_targets::camera_toml(data);
});
