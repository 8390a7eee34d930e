#![no_main]
//! `lis_db_sealed`: see navcal_fuzz_targets::lis_db_sealed and docs/fuzzing.md.

#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    let _ = navcal_fuzz_targets::lis_db_sealed(data);
});
