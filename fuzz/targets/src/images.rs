//! Image files (docs/spec.md §14.1): each format's decoder from bytes, the camera's readout
//! orientation, and the star extraction `navcal extract` runs on what was read.

use navcal_images::extract::{extract, ExtractOptions};
use navcal_images::formats::{self, readout, Readout, SizeBound};
use navcal_images::Image;

use crate::Outcome;

/// Images up to this many pixels are also extracted: a larger one is valid, and its
/// extraction only slow (milliseconds per 10⁵ pixels), which is no hostile-input question.
const EXTRACT_PIXELS: usize = 1 << 18;

fn after_decode(decoded: Result<Image, formats::ImageErrorKind>) -> Outcome {
    let image = decoded.map_err(|e| e.to_string())?;
    let oriented = readout::apply(
        Readout {
            flip_s: true,
            flip_l: false,
            transpose: true,
        },
        image,
    );
    if oriented.width() * oriented.height() <= EXTRACT_PIXELS {
        let _ = extract(&oriented, &ExtractOptions::default());
    }
    Ok(())
}

/// A FITS image (navcal's own reader).
pub fn fits(data: &[u8]) -> Outcome {
    after_decode(formats::fits::decode(data))
}

/// A PNG image (image-rs's `image` crate, grey or colour).
pub fn png(data: &[u8]) -> Outcome {
    after_decode(formats::png::decode(data))
}

/// A PNG image whose chunk checksums are first made right, so that the fuzzer's changes reach
/// the decoder behind them (a changed byte in a chunk otherwise only fails its CRC).
pub fn png_crc(data: &[u8]) -> Outcome {
    after_decode(formats::png::decode(&with_chunk_crcs(data)))
}

/// `data` with the CRC of every whole chunk after the 8-byte signature recomputed.
fn with_chunk_crcs(data: &[u8]) -> Vec<u8> {
    let mut v = data.to_vec();
    let mut at = 8;
    while at + 12 <= v.len() {
        let len = u32::from_be_bytes(v[at..at + 4].try_into().unwrap()) as usize;
        let Some(end) = (at + 8).checked_add(len).filter(|e| e + 4 <= v.len()) else {
            break;
        };
        let crc = crc32fast::hash(&v[at + 4..end]);
        v[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        at = end + 4;
    }
    v
}

/// A TIFF image (image-rs's `image` crate).
pub fn tiff(data: &[u8]) -> Outcome {
    after_decode(formats::tiff::decode(data))
}

/// A JPEG image (image-rs's `image` crate, through zune-jpeg).
pub fn jpeg(data: &[u8]) -> Outcome {
    after_decode(formats::decode::jpeg(data, SizeBound::Limit))
}

/// A BMP image (image-rs's `image` crate).
pub fn bmp(data: &[u8]) -> Outcome {
    after_decode(formats::decode::bmp(data, SizeBound::Limit))
}
