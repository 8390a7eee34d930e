//! Temporary guards of the fuzz binaries (never of the library, nor of the replay test): each
//! skips the inputs of a crash already found, recorded in fuzz/regressions/ and
//! /work/wt/FINDINGS.md and being fixed on another branch, so a campaign can go on past it.
//! Remove a guard when its fix is merged (docs/fuzzing.md lists them).
#![allow(dead_code)]

/// The PNG allocation bomb: a header declaring more than 2²⁴ pixels.
pub fn png_header_too_large(data: &[u8]) -> bool {
    if data.len() < 24 || &data[12..16] != b"IHDR" {
        return false;
    }
    let w = u32::from_be_bytes(data[16..20].try_into().unwrap()) as u64;
    let h = u32::from_be_bytes(data[20..24].try_into().unwrap()) as u64;
    w * h > 1 << 24
}

/// The FITS panic on a non-ASCII header byte (a card is sliced at byte 8).
pub fn fits_header_not_ascii(data: &[u8]) -> bool {
    for card in data.chunks(80) {
        if !card.is_ascii() {
            return true;
        }
        if card.starts_with(b"END     ") || card == b"END" {
            return false;
        }
    }
    false
}

/// The grid allocation of a large detector: more than 2²² pixels.
pub fn camera_detector_too_large(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    match navcal_io::camera_file::CameraFile::parse(text, "camera.toml") {
        Ok(c) => u64::from(c.detector.width) * u64::from(c.detector.height) > 1 << 22,
        Err(_) => false,
    }
}
