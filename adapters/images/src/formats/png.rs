//! PNG images (docs/spec.md §14.1): read through image-rs's `image` crate ([`super::decode`]:
//! grey or colour, 1- to 16-bit, palette, alpha), written as 8- or 16-bit greyscale by its
//! `png` crate (16-bit PNG samples are big-endian). The first row is l = 0.

use image::ImageFormat;
use png::{BitDepth, ColorType, Encoder};

use super::{to_u16, to_u8, ImageErrorKind, SampleType, SizeBound};
use crate::raster::Image;

/// The largest expansion of deflate (RFC 1951: a 258-byte match in a 2-bit code gives at
/// most 1032 bytes out per byte in).
const MAX_DEFLATE_RATIO: u64 = 1032;

/// Decodes a PNG (grey or colour, 8- or 16-bit, palette, alpha) of at most
/// [`super::MAX_PIXELS`] pixels.
pub fn decode(bytes: &[u8]) -> Result<Image, ImageErrorKind> {
    decode_bounded(bytes, SizeBound::Limit)
}

/// Bits per pixel of the samples as stored, from the IHDR (bit depth at byte 24, colour
/// type at byte 25); `None` when the header is not there (the decoder reports it).
fn stored_bits(bytes: &[u8]) -> Option<u64> {
    let (depth, colour) = (*bytes.get(24)?, *bytes.get(25)?);
    let channels = match colour {
        0 | 3 => 1, // grey, palette index
        2 => 3,     // RGB
        4 => 2,     // grey + alpha
        6 => 4,     // RGBA
        _ => return None,
    };
    Some(u64::from(depth) * channels)
}

/// Decodes a PNG whose IHDR size `bound` allows (through [`super::decode`]); the size is
/// checked before any pixel buffer is allocated, and so is the size the file's deflate
/// stream can hold at most: the stored samples (before expansion of palette or sub-byte
/// depths), at most [`MAX_DEFLATE_RATIO`] times the file's length.
pub fn decode_bounded(bytes: &[u8], bound: SizeBound) -> Result<Image, ImageErrorKind> {
    let most = (bytes.len() as u64).saturating_mul(MAX_DEFLATE_RATIO);
    let deflate = |w: u64, h: u64, _: u64| {
        let Some(bits) = stored_bits(bytes) else {
            return Ok(());
        };
        // Filter bytes left out: a lower bound for interlaced files too.
        let size = w.saturating_mul(bits).div_ceil(8).saturating_mul(h);
        if size > most {
            return Err(ImageErrorKind::Truncated(format!(
                "the header declares {w} x {h} pixels ({size} bytes), more than the file's {} bytes can hold (deflate expands at most {MAX_DEFLATE_RATIO}-fold)",
                bytes.len()
            )));
        }
        Ok(())
    };
    super::decode::decode(bytes, ImageFormat::Png, bound, deflate)
}

/// Encodes a greyscale PNG (`U8` or `U16`).
pub fn encode(image: &Image, sample: SampleType) -> Result<Vec<u8>, ImageErrorKind> {
    let (w, h) = (image.width() as u32, image.height() as u32);
    let (depth, data): (BitDepth, Vec<u8>) = match sample {
        SampleType::U8 => (
            BitDepth::Eight,
            image.pixels().iter().map(|&v| to_u8(v)).collect(),
        ),
        SampleType::U16 => (
            BitDepth::Sixteen,
            image
                .pixels()
                .iter()
                .flat_map(|&v| to_u16(v).to_be_bytes())
                .collect(),
        ),
        other => {
            return Err(ImageErrorKind::Unsupported(format!(
                "PNG output of {other:?} samples; navcal writes 8- and 16-bit greyscale PNG"
            )))
        }
    };
    let mut out = Vec::new();
    let err = |e: png::EncodingError| ImageErrorKind::Malformed(format!("PNG encoder: {e}"));
    {
        let mut enc = Encoder::new(&mut out, w, h);
        enc.set_color(ColorType::Grayscale);
        enc.set_depth(depth);
        let mut writer = enc.write_header().map_err(err)?;
        writer.write_image_data(&data).map_err(err)?;
        writer.finish().map_err(err)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A greyscale PNG whose IHDR declares `w` x `h` but holds a few bytes of data.
    fn declaring(w: u32, h: u32) -> Vec<u8> {
        let img = Image::new(2, 2, vec![1.0; 4]).unwrap();
        let mut bytes = encode(&img, SampleType::U8).unwrap();
        // IHDR data starts after the signature (8), length (4) and type (4).
        bytes[16..20].copy_from_slice(&w.to_be_bytes());
        bytes[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32(&bytes[12..29]);
        bytes[29..33].copy_from_slice(&crc.to_be_bytes());
        bytes
    }

    fn crc32(data: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in data {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }

    #[test]
    fn a_declared_size_beyond_the_bound_is_refused_before_allocation() {
        let bomb = declaring(200_000, 200_000);
        let e = decode(&bomb).unwrap_err().to_string();
        assert!(e.contains("200000 x 200000") && e.contains("limit"), "{e}");
        let bound = SizeBound::Detector {
            width: 64,
            height: 48,
        };
        let e = decode_bounded(&bomb, bound).unwrap_err().to_string();
        assert!(e.contains("the camera's detector is 64 x 48"), "{e}");
        // The true size passes the bound (then fails cleanly on its missing data); a size
        // the file's length cannot hold (deflate) is refused before allocation.
        let e = decode_bounded(&declaring(64, 48), bound)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not have enough data"), "{e}");
        let e = decode(&declaring(11_599_872, 64)).unwrap_err().to_string();
        assert!(e.contains("limit"), "{e}");
        let e = decode(&declaring(8192, 8192)).unwrap_err().to_string();
        assert!(e.contains("1032-fold"), "{e}");
        let good = encode(&Image::new(2, 2, vec![3.0; 4]).unwrap(), SampleType::U8).unwrap();
        let two = SizeBound::Detector {
            width: 2,
            height: 2,
        };
        assert_eq!(decode_bounded(&good, two).unwrap().pixels(), &[3.0; 4]);
    }
}
