//! PNG images (docs/spec.md §14.1) through the image-rs `png` crate: 8- and 16-bit greyscale
//! (16-bit PNG samples are big-endian). The first row is l = 0. Colour, palette, alpha and
//! sub-byte greyscale images are refused.

use std::io::Cursor;

use png::{BitDepth, ColorType, Decoder, Encoder, Limits, Transformations};

use super::{to_u16, to_u8, ImageErrorKind, SampleType, SizeBound};
use crate::raster::Image;

/// The largest expansion of deflate (RFC 1951: a 258-byte match in a 2-bit code gives at
/// most 1032 bytes out per byte in).
const MAX_DEFLATE_RATIO: u64 = 1032;

fn decode_err(e: png::DecodingError) -> ImageErrorKind {
    match e {
        png::DecodingError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            ImageErrorKind::Truncated(format!("the PNG data ends early ({io})"))
        }
        other => ImageErrorKind::Malformed(format!("PNG: {other}")),
    }
}

/// Decodes a greyscale PNG of at most [`super::MAX_PIXELS`] pixels.
pub fn decode(bytes: &[u8]) -> Result<Image, ImageErrorKind> {
    decode_bounded(bytes, SizeBound::Limit)
}

/// Decodes a greyscale PNG whose IHDR size `bound` allows; the size is checked before any
/// pixel buffer is allocated, and the png crate's own allocations are limited to it.
pub fn decode_bounded(bytes: &[u8], bound: SizeBound) -> Result<Image, ImageErrorKind> {
    // 16-bit samples, plus the decoder's line buffers.
    let limit = bound.max_bytes(2).saturating_add(1 << 20);
    let limits = Limits {
        bytes: usize::try_from(limit).unwrap_or(usize::MAX),
    };
    let mut dec = Decoder::new_with_limits(Cursor::new(bytes), limits);
    // Keep the stored samples: no expansion to 8 bits, no palette lookup.
    dec.set_transformations(Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(decode_err)?;
    let info = reader.info();
    let (w, h, colour, depth) = (info.width, info.height, info.color_type, info.bit_depth);
    if colour != ColorType::Grayscale {
        return Err(ImageErrorKind::Unsupported(format!(
            "colour PNG ({colour:?}); navcal reads 8- and 16-bit greyscale"
        )));
    }
    if depth != BitDepth::Eight && depth != BitDepth::Sixteen {
        return Err(ImageErrorKind::Unsupported(format!(
            "{}-bit greyscale PNG; navcal reads 8- and 16-bit greyscale",
            depth as u8
        )));
    }
    bound.check(u64::from(w), u64::from(h))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| ImageErrorKind::Malformed(format!("PNG of {w} x {h} is too large")))?;
    // Deflate expands at most 1032-fold, so the file's length bounds what it can decode to.
    let most = (bytes.len() as u64).saturating_mul(MAX_DEFLATE_RATIO);
    if size as u64 > most {
        return Err(ImageErrorKind::Truncated(format!(
            "the header declares {w} x {h} pixels ({size} bytes), more than the file's {} bytes can hold (deflate expands at most {MAX_DEFLATE_RATIO}-fold)",
            bytes.len()
        )));
    }
    let mut buf = vec![0u8; size];
    let out = reader.next_frame(&mut buf).map_err(decode_err)?;
    let data = &buf[..out.buffer_size()];
    let line = out.line_size;
    let mut pixels = Vec::with_capacity(w as usize * h as usize);
    for row in data.chunks_exact(line).take(h as usize) {
        match depth {
            BitDepth::Eight => pixels.extend(row[..w as usize].iter().map(|&b| f32::from(b))),
            _ => pixels.extend(
                row[..2 * w as usize]
                    .chunks_exact(2)
                    .map(|c| f32::from(u16::from_be_bytes([c[0], c[1]]))),
            ),
        }
    }
    Image::new(w as usize, h as usize, pixels).map_err(|e| {
        ImageErrorKind::Truncated(format!("PNG of {w} x {h} pixels has too little data: {e}"))
    })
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
