#![no_main]
//! `scenario_toml`: see navcal_fuzz_targets::scenario_toml and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::scenario_toml(data);
});
