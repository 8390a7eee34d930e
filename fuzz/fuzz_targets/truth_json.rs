#![no_main]
//! `truth_json`: see navcal_fuzz_targets::truth_json and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::truth_json(data);
});
