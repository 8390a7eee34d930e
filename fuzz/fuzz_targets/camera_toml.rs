#![no_main]
//! `camera_toml`: see navcal_fuzz_targets::camera_toml and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::camera_toml(data);
});
