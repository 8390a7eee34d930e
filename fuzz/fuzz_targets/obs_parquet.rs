#![no_main]
//! `obs_parquet`: see navcal_fuzz_targets::obs_parquet and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::obs_parquet(data);
});
