//! TIFF images (docs/spec.md §14.1): the first image of the file read through image-rs's
//! `image` crate ([`super::decode`]: grey or colour, 8- or 16-bit, uncompressed, LZW,
//! Deflate or PackBits, strips or tiles), written as 8- or 16-bit greyscale by its `tiff`
//! crate. The first stored row is l = 0.

use std::io::Cursor;

use image::ImageFormat;
use tiff::encoder::{colortype, Compression, DeflateLevel, TiffEncoder};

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

/// Decodes the first image of a TIFF file of at most [`super::MAX_PIXELS`] pixels.
pub fn decode(bytes: &[u8]) -> Result<Image, ImageErrorKind> {
    decode_bounded(bytes, SizeBound::Limit)
}

/// Decodes the first image of a TIFF file whose declared size `bound` allows (through
/// [`super::decode`]: checked before the samples are decoded, the decoder's buffers
/// limited to it).
pub fn decode_bounded(bytes: &[u8], bound: SizeBound) -> Result<Image, ImageErrorKind> {
    super::decode::decode(bytes, ImageFormat::Tiff, bound, |_, _, _| Ok(()))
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
