//! TIFF images (docs/spec.md §14.1) through the image-rs `tiff` crate: 8- and 16-bit
//! greyscale, uncompressed or LZW, Deflate or PackBits compressed, strips or tiles; the first
//! image of the file. The first stored row is l = 0. Colour, palette and alpha images are
//! refused (a star camera is monochrome; averaging channels would hide a wrong file).

use std::io::Cursor;

use tiff::decoder::{Decoder, DecodingResult};
use tiff::encoder::{colortype, Compression, DeflateLevel, TiffEncoder};
use tiff::ColorType;

use super::{to_u16, to_u8, ImageErrorKind, SampleType, SizeBound};
use crate::raster::Image;

/// The TIFF compressions navcal writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TiffCompression {
    None,
    Lzw,
    Deflate,
    PackBits,
}

fn decode_err(e: tiff::TiffError) -> ImageErrorKind {
    match e {
        tiff::TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            ImageErrorKind::Truncated(format!("the TIFF data ends early ({io})"))
        }
        tiff::TiffError::UnsupportedError(u) => {
            ImageErrorKind::Unsupported(format!("TIFF feature: {u}"))
        }
        other => ImageErrorKind::Malformed(format!("TIFF: {other}")),
    }
}

fn colour_name(c: ColorType) -> String {
    format!("{c:?}")
}

/// Decodes the first image of a TIFF file of at most [`super::MAX_PIXELS`] pixels.
pub fn decode(bytes: &[u8]) -> Result<Image, ImageErrorKind> {
    decode_bounded(bytes, SizeBound::Limit)
}

/// Decodes the first image of a TIFF file whose declared size `bound` allows (checked
/// before the samples are decoded; the tiff crate's buffers are limited to it).
pub fn decode_bounded(bytes: &[u8], bound: SizeBound) -> Result<Image, ImageErrorKind> {
    let mut limits = tiff::decoder::Limits::default();
    let most = usize::try_from(bound.max_bytes(2)).unwrap_or(usize::MAX);
    limits.decoding_buffer_size = most;
    limits.intermediate_buffer_size = most;
    let mut dec = Decoder::new(Cursor::new(bytes))
        .map_err(decode_err)?
        .with_limits(limits);
    let colour = dec.colortype().map_err(decode_err)?;
    match colour {
        ColorType::Gray(8) | ColorType::Gray(16) => {}
        ColorType::Gray(b) => {
            return Err(ImageErrorKind::Unsupported(format!(
                "{b}-bit greyscale TIFF; navcal reads 8- and 16-bit greyscale"
            )))
        }
        c => {
            return Err(ImageErrorKind::Unsupported(format!(
                "colour TIFF ({}); navcal reads 8- and 16-bit greyscale",
                colour_name(c)
            )))
        }
    }
    let (w, h) = dec.dimensions().map_err(decode_err)?;
    bound.check(u64::from(w), u64::from(h))?;
    let pixels: Vec<f32> = match dec.read_image().map_err(decode_err)? {
        DecodingResult::U8(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::U16(v) => v.into_iter().map(f32::from).collect(),
        _ => {
            return Err(ImageErrorKind::Unsupported(
                "TIFF sample format other than unsigned integer".into(),
            ))
        }
    };
    Image::new(w as usize, h as usize, pixels).map_err(|e| {
        ImageErrorKind::Malformed(format!("TIFF of {w} x {h} pixels decoded wrongly: {e}"))
    })
}

/// Encodes a single-image greyscale TIFF (`U8` or `U16`).
pub fn encode(
    image: &Image,
    sample: SampleType,
    compression: TiffCompression,
) -> Result<Vec<u8>, ImageErrorKind> {
    let mut buf = Cursor::new(Vec::new());
    let c = match compression {
        TiffCompression::None => Compression::Uncompressed,
        TiffCompression::Lzw => Compression::Lzw,
        TiffCompression::Deflate => Compression::Deflate(DeflateLevel::Balanced),
        TiffCompression::PackBits => Compression::Packbits,
    };
    let err = |e: tiff::TiffError| ImageErrorKind::Malformed(format!("TIFF encoder: {e}"));
    let mut enc = TiffEncoder::new(&mut buf).map_err(err)?.with_compression(c);
    let (w, h) = (image.width() as u32, image.height() as u32);
    match sample {
        SampleType::U8 => {
            let d: Vec<u8> = image.pixels().iter().map(|&v| to_u8(v)).collect();
            enc.write_image::<colortype::Gray8>(w, h, &d).map_err(err)?;
        }
        SampleType::U16 => {
            let d: Vec<u16> = image.pixels().iter().map(|&v| to_u16(v)).collect();
            enc.write_image::<colortype::Gray16>(w, h, &d)
                .map_err(err)?;
        }
        other => {
            return Err(ImageErrorKind::Unsupported(format!(
                "TIFF output of {other:?} samples; navcal writes 8- and 16-bit greyscale TIFF"
            )))
        }
    }
    Ok(buf.into_inner())
}
