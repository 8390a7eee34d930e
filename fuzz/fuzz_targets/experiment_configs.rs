#![no_main]
//! `experiment_configs`: see navcal_fuzz_targets::experiment_configs and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::experiment_configs(data);
});
