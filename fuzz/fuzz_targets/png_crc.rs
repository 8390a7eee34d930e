#![no_main]
//! `png_crc`: see navcal_fuzz_targets::png_crc and docs/fuzzing.md.

#[path = "../guards.rs"]
mod guards;
#[path = "../hook.rs"]
mod hook;

libfuzzer_sys::fuzz_target!(init: hook::install(), |data: &[u8]| {
    if guards::png_header_too_large(data) {
        return;
    }
    let _ = navcal_fuzz_targets::png_crc(data);
});
