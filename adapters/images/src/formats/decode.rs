//! Decoding the raster formats — PNG, JPEG, BMP, TIFF — through image-rs's `image` crate
//! (docs/spec.md §14.1), one path for all of them: the header's size is checked against the
//! [`SizeBound`] before any pixel is decoded, the crate's own `Limits` carry the same bound
//! (so a decoder cannot allocate past it either), and the decoded samples become one grey
//! [`Image`].
//!
//! Colour to grey: a star camera's signal is photons, and a debayered sensor's red, green
//! and blue values at a pixel are (interpolated) counts of the photons that fell on its
//! filters, so their plain **sum** is the photon proxy with the best signal-to-noise ratio
//! for a broadband source. A perceptual luminance (Rec. 709's 0.2126 / 0.7152 / 0.0722)
//! would weigh a star's light by the human eye's response and throw away most of the blue
//! channel's signal. A file whose channels are equal at every pixel (a grey image stored as
//! RGB, or a BMP with a grey palette) is read as that one channel, so its values stay the
//! camera's counts. Alpha is ignored.

use std::io::Cursor;

use image::{DynamicImage, ImageDecoder, ImageError, ImageFormat, ImageReader, Limits};

use super::{ImageErrorKind, SizeBound};
use crate::raster::Image;

/// Bytes the decoder may allocate beyond the decoded samples (line buffers, tables).
const DECODER_SLACK: u64 = 1 << 20;

/// The largest sample the decoders hand back: RGBA 16-bit, 8 bytes a pixel.
const MAX_BYTES_PER_PIXEL: u64 = 8;

fn name(format: ImageFormat) -> &'static str {
    match format {
        ImageFormat::Png => "PNG",
        ImageFormat::Jpeg => "JPEG",
        ImageFormat::Bmp => "BMP",
        ImageFormat::Tiff => "TIFF",
        _ => "image",
    }
}

/// What went wrong, in the words of the error kinds navcal reports.
fn kind_of(format: ImageFormat, e: ImageError) -> ImageErrorKind {
    let what = name(format);
    match e {
        ImageError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            ImageErrorKind::Truncated(format!("the {what} data ends early ({io})"))
        }
        ImageError::IoError(io) => ImageErrorKind::Malformed(format!("{what}: {io}")),
        ImageError::Unsupported(u) => ImageErrorKind::Unsupported(format!("{what}: {u}")),
        ImageError::Limits(l) => ImageErrorKind::Unsupported(format!(
            "{what}: {l} (navcal's limit is the camera's detector, or {} pixels without a camera)",
            super::MAX_PIXELS
        )),
        other => {
            let m = other.to_string();
            // The decoders word a short file in their own ways.
            let short = [
                "end of",
                "eof",
                "not have enough data",
                "too short",
                "truncat",
            ];
            if short.iter().any(|k| m.to_ascii_lowercase().contains(k)) {
                ImageErrorKind::Truncated(format!("{what}: {m}"))
            } else {
                ImageErrorKind::Malformed(format!("{what}: {m}"))
            }
        }
    }
}

/// The image crate's allocation limit for `bound`. Width and height are left to
/// [`SizeBound::check`], which runs before the samples are decoded and words a detector
/// mismatch as navcal does (`wrong size: …`); the crate's limit would say only "limits".
fn limits(bound: SizeBound) -> Limits {
    let mut l = Limits::default();
    l.max_alloc = Some(
        bound
            .max_bytes(MAX_BYTES_PER_PIXEL)
            .saturating_add(DECODER_SLACK),
    );
    l
}

/// Decodes `bytes` as `format` into a grey image whose declared size `bound` allows.
/// `check_header(width, height, bytes per pixel)` may refuse the declared size before the
/// samples are decoded (PNG: more than its deflate stream can hold).
pub fn decode(
    bytes: &[u8],
    format: ImageFormat,
    bound: SizeBound,
    check_header: impl Fn(u64, u64, u64) -> Result<(), ImageErrorKind>,
) -> Result<Image, ImageErrorKind> {
    let err = |e| kind_of(format, e);
    let mut reader = ImageReader::with_format(Cursor::new(bytes), format);
    reader.limits(limits(bound));
    let decoder = reader.into_decoder().map_err(err)?;
    let (w, h) = decoder.dimensions();
    bound.check(u64::from(w), u64::from(h))?;
    let per = u64::from(decoder.color_type().bytes_per_pixel());
    check_header(u64::from(w), u64::from(h), per)?;
    let decoded = DynamicImage::from_decoder(decoder).map_err(err)?;
    grey(decoded, format)
}

/// Decodes a JPEG (baseline or progressive, grey or colour) whose declared size `bound`
/// allows. Its Huffman-coded data spends at least one bit on every 8 × 8 block of the first
/// component (the DC coefficient, in a sequential or a progressive file alike), so a file
/// shorter than that is refused from its header: the decoder would fill the missing blocks
/// and allocate the whole frame from a few bytes.
pub fn jpeg(bytes: &[u8], bound: SizeBound) -> Result<Image, ImageErrorKind> {
    let holds = |w: u64, h: u64, _| {
        let blocks = w.div_ceil(8).saturating_mul(h.div_ceil(8));
        let bits = (bytes.len() as u64).saturating_mul(8);
        if blocks > bits {
            return Err(ImageErrorKind::Truncated(format!(
                "the JPEG header declares {w} x {h} pixels ({blocks} blocks of 8 x 8, at least a bit each), the file has {} bytes",
                bytes.len()
            )));
        }
        Ok(())
    };
    decode(bytes, ImageFormat::Jpeg, bound, holds)
}

/// Decodes a BMP (1- to 32-bit, palette or not, RLE or uncompressed) whose declared size
/// `bound` allows. An uncompressed one must hold the rows its header declares: the check is
/// made from the header before the decoder allocates the pixels.
pub fn bmp(bytes: &[u8], bound: SizeBound) -> Result<Image, ImageErrorKind> {
    decode(bytes, ImageFormat::Bmp, bound, |w, h, _| {
        bmp_holds(bytes, w, h)
    })
}

/// BMP header fields (little-endian) at byte `at`.
fn le(bytes: &[u8], at: usize, n: usize) -> Option<u64> {
    let b = bytes.get(at..at + n)?;
    Some(b.iter().rev().fold(0u64, |a, &x| (a << 8) | u64::from(x)))
}

/// Pixels an RLE-compressed BMP may declare per byte of file. RLE has no bounded expansion
/// (an end-of-line escape fills a row in two bytes, end-of-bitmap the rest of the image), so
/// this is a stated allowance: a 4096-pixel row per byte, far beyond a sky image's RLE.
const BMP_RLE_PIXELS_PER_BYTE: u64 = 4096;

/// Refuses an uncompressed BMP (BI_RGB or BI_BITFIELDS) of `w` × `h` pixels whose file
/// ends before its last row (rows are padded to 4 bytes, from the data offset at byte 10),
/// and an RLE one declaring more than [`BMP_RLE_PIXELS_PER_BYTE`] pixels per byte.
fn bmp_holds(bytes: &[u8], w: u64, h: u64) -> Result<(), ImageErrorKind> {
    let (Some(offset), Some(dib)) = (le(bytes, 10, 4), le(bytes, 14, 4)) else {
        return Ok(()); // the decoder reports the short header
    };
    let (bpp, compression) = if dib == 12 {
        (le(bytes, 24, 2), Some(0))
    } else {
        (le(bytes, 28, 2), le(bytes, 30, 4))
    };
    let (Some(bpp), Some(compression)) = (bpp, compression) else {
        return Ok(());
    };
    if compression == 1 || compression == 2 {
        let most = (bytes.len() as u64).saturating_mul(BMP_RLE_PIXELS_PER_BYTE);
        if w.saturating_mul(h) > most {
            return Err(ImageErrorKind::Truncated(format!(
                "the RLE BMP header declares {w} x {h} pixels, more than navcal reads from {} bytes ({BMP_RLE_PIXELS_PER_BYTE} pixels a byte)",
                bytes.len()
            )));
        }
        return Ok(());
    }
    if compression != 0 && compression != 3 {
        return Ok(()); // JPEG or PNG inside a BMP: the decoder refuses them
    }
    let row = w.saturating_mul(bpp).div_ceil(32).saturating_mul(4);
    let need = offset.saturating_add(row.saturating_mul(h));
    if need > bytes.len() as u64 {
        return Err(ImageErrorKind::Truncated(format!(
            "the BMP header declares {w} x {h} pixels of {bpp} bits ({need} bytes with the header), the file has {} bytes",
            bytes.len()
        )));
    }
    Ok(())
}

/// One grey value per pixel: the sum of the colour channels, or the one channel when all
/// are equal (see the module's doc).
fn grey(img: DynamicImage, format: ImageFormat) -> Result<Image, ImageErrorKind> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let pixels: Vec<f32> = match img {
        DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(f32::from).collect(),
        DynamicImage::ImageLuma16(b) => b.into_raw().into_iter().map(f32::from).collect(),
        DynamicImage::ImageLumaA8(b) => channels(b.as_raw(), 2, 1),
        DynamicImage::ImageLumaA16(b) => channels(b.as_raw(), 2, 1),
        DynamicImage::ImageRgb8(b) => channels(b.as_raw(), 3, 3),
        DynamicImage::ImageRgba8(b) => channels(b.as_raw(), 4, 3),
        DynamicImage::ImageRgb16(b) => channels(b.as_raw(), 3, 3),
        DynamicImage::ImageRgba16(b) => channels(b.as_raw(), 4, 3),
        DynamicImage::ImageRgb32F(b) => channels(b.as_raw(), 3, 3),
        DynamicImage::ImageRgba32F(b) => channels(b.as_raw(), 4, 3),
        other => {
            return Err(ImageErrorKind::Unsupported(format!(
                "{} of colour type {:?}",
                name(format),
                other.color()
            )))
        }
    };
    Image::new(w, h, pixels)
        .map_err(|e| ImageErrorKind::Malformed(format!("{} decoded wrongly: {e}", name(format))))
}

/// Grey values of interleaved samples of `stride` values per pixel whose first `colours`
/// are colour channels: the channel itself when the colours agree everywhere, else their sum.
fn channels<T: Copy + PartialEq + Into<f64>>(raw: &[T], stride: usize, colours: usize) -> Vec<f32> {
    let px = raw.chunks_exact(stride);
    let equal = raw
        .chunks_exact(stride)
        .all(|p| p[..colours].iter().all(|c| *c == p[0]));
    if equal {
        px.map(|p| p[0].into() as f32).collect()
    } else {
        px.map(|p| p[..colours].iter().map(|&c| c.into()).sum::<f64>() as f32)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::codecs::{bmp::BmpEncoder, jpeg::JpegEncoder, png::PngEncoder};
    use image::{ExtendedColorType, ImageEncoder};

    #[test]
    fn colour_is_summed_and_equal_channels_stay_one() {
        let rgb: Vec<u8> = vec![10, 20, 30, 5, 5, 5];
        assert_eq!(channels(&rgb, 3, 3), vec![60.0, 15.0]);
        let grey_rgba: Vec<u8> = vec![7, 7, 7, 255, 9, 9, 9, 0];
        assert_eq!(channels(&grey_rgba, 4, 3), vec![7.0, 9.0]);
        let la: Vec<u16> = vec![1000, 65535, 2000, 0];
        assert_eq!(channels(&la, 2, 1), vec![1000.0, 2000.0]);
    }

    /// A 24 × 16 test pattern: a ramp with a bright spot, 8-bit grey.
    fn pattern() -> (u32, u32, Vec<u8>) {
        let (w, h) = (24u32, 16u32);
        let v = (0..w * h)
            .map(|i| {
                let (s, l) = (i % w, i / w);
                let spot = if (s as i32 - 10).abs() <= 1 && (l as i32 - 6).abs() <= 1 {
                    150
                } else {
                    0
                };
                (20 + s + 2 * l + spot) as u8
            })
            .collect();
        (w, h, v)
    }

    fn png_of(data: &[u8], w: u32, h: u32, c: ExtendedColorType) -> Vec<u8> {
        let mut out = Vec::new();
        PngEncoder::new(&mut out)
            .write_image(data, w, h, c)
            .unwrap();
        out
    }

    fn jpeg_of(data: &[u8], w: u32, h: u32, c: ExtendedColorType, q: u8) -> Vec<u8> {
        let mut out = Vec::new();
        JpegEncoder::new_with_quality(&mut out, q)
            .write_image(data, w, h, c)
            .unwrap();
        out
    }

    fn bmp_of(data: &[u8], w: u32, h: u32, c: ExtendedColorType) -> Vec<u8> {
        let mut out = Vec::new();
        BmpEncoder::new(&mut out).encode(data, w, h, c).unwrap();
        out
    }

    #[test]
    fn colour_png_reads_as_the_channel_sum_and_grey_rgb_as_one_channel() {
        let (w, h, grey) = pattern();
        let rgb: Vec<u8> = grey.iter().flat_map(|&v| [v / 2, v / 3, v / 4]).collect();
        let img = decode(
            &png_of(&rgb, w, h, ExtendedColorType::Rgb8),
            ImageFormat::Png,
            SizeBound::Limit,
            |_, _, _| Ok(()),
        )
        .unwrap();
        assert_eq!((img.width(), img.height()), (24, 16));
        for (p, &v) in img.pixels().iter().zip(&grey) {
            assert_eq!(*p, f32::from(v / 2) + f32::from(v / 3) + f32::from(v / 4));
        }
        let rgba: Vec<u8> = grey.iter().flat_map(|&v| [v, v, v, 255]).collect();
        let img =
            super::super::png::decode(&png_of(&rgba, w, h, ExtendedColorType::Rgba8)).unwrap();
        let want: Vec<f32> = grey.iter().map(|&v| f32::from(v)).collect();
        assert_eq!(img.pixels(), &want[..]);
    }

    #[test]
    fn grey_jpeg_reads_within_its_quantisation_and_bmp_exactly() {
        let (w, h, grey) = pattern();
        let img = jpeg(
            &jpeg_of(&grey, w, h, ExtendedColorType::L8, 95),
            SizeBound::Limit,
        )
        .unwrap();
        let worst = img
            .pixels()
            .iter()
            .zip(&grey)
            .map(|(p, &v)| (p - f32::from(v)).abs())
            .fold(0f32, f32::max);
        // Quality 95 keeps an 8-bit ramp with a spot within a few DN.
        assert!(worst <= 8.0, "worst JPEG difference {worst} DN");
        let b = bmp_of(&grey, w, h, ExtendedColorType::L8);
        let img = bmp(&b, SizeBound::Limit).unwrap();
        let want: Vec<f32> = grey.iter().map(|&v| f32::from(v)).collect();
        assert_eq!(
            img.pixels(),
            &want[..],
            "a grey-palette BMP is its palette index's grey"
        );
        let rgb: Vec<u8> = grey.iter().flat_map(|&v| [v, v / 2, 0]).collect();
        let img = bmp(
            &bmp_of(&rgb, w, h, ExtendedColorType::Rgb8),
            SizeBound::Limit,
        )
        .unwrap();
        assert_eq!(img.pixels()[0], f32::from(grey[0]) + f32::from(grey[0] / 2));
    }

    #[test]
    fn hostile_jpeg_and_bmp_headers_are_refused_before_decoding() {
        let (w, h, grey) = pattern();
        // A small JPEG whose SOF0 is made to declare 16384 x 16384 pixels.
        let mut j = jpeg_of(&grey, w, h, ExtendedColorType::L8, 90);
        let sof = j.windows(2).position(|m| m == [0xFF, 0xC0]).unwrap();
        j[sof + 5..sof + 9].copy_from_slice(&[0x40, 0x00, 0x40, 0x00]);
        let e = jpeg(&j, SizeBound::Limit).unwrap_err().to_string();
        assert!(
            e.contains("truncated") && e.contains("16384 x 16384"),
            "{e}"
        );
        // Against a camera's detector the same file is the wrong size.
        let bound = SizeBound::Detector {
            width: 24,
            height: 16,
        };
        let e = jpeg(&j, bound).unwrap_err().to_string();
        assert!(e.contains("wrong size"), "{e}");
        // An uncompressed BMP cut short, and one declaring more rows than it holds.
        let b = bmp_of(&grey, w, h, ExtendedColorType::L8);
        let e = bmp(&b[..b.len() - 30], SizeBound::Limit)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("truncated") && e.contains("24 x 16 pixels of 8 bits"),
            "{e}"
        );
        let mut tall = b.clone();
        tall[22..26].copy_from_slice(&10_000i32.to_le_bytes());
        let e = bmp(&tall, SizeBound::Limit).unwrap_err().to_string();
        assert!(e.contains("truncated") && e.contains("24 x 10000"), "{e}");
        // Cut anywhere, garbage, or empty: an error, never a panic.
        for cut in [0, 2, 10, 30, 100, j.len() / 2] {
            assert!(jpeg(&j[..cut.min(j.len())], SizeBound::Limit).is_err());
            assert!(bmp(&b[..cut.min(b.len())], SizeBound::Limit).is_err());
        }
        let ok = jpeg_of(&grey, w, h, ExtendedColorType::L8, 90);
        let e = jpeg(&ok[..ok.len() / 2], SizeBound::Limit);
        // zune-jpeg may fill a JPEG cut in its entropy-coded data; either way no panic.
        if let Err(e) = e {
            let m = e.to_string();
            assert!(m.contains("truncated") || m.contains("malformed"), "{m}");
        }
    }

    /// Writes the JPEG and BMP seeds of the fuzz targets `jpeg` and `bmp`
    /// (`fuzz/seeds/{jpeg,bmp}/`, docs/fuzzing.md): a 64 × 48 sky of three stars as grey and
    /// colour JPEG and as grey-palette and 24-bit BMP. Run by `fuzz/make-seeds.sh`.
    #[test]
    #[ignore]
    fn write_fuzz_seeds() {
        let (w, h) = (64u32, 48u32);
        let stars = [(12.3, 9.7, 900.0), (40.6, 30.2, 400.0), (55.0, 12.5, 200.0)];
        let grey: Vec<u8> = (0..w * h)
            .map(|i| {
                let (s, l) = (f64::from(i % w), f64::from(i / w));
                let v: f64 = stars
                    .iter()
                    .map(|&(s0, l0, f)| {
                        let r2 = (s - s0).powi(2) + (l - l0).powi(2);
                        f / (2.0 * std::f64::consts::PI) * (-r2 / 2.0).exp()
                    })
                    .sum();
                (10.0 + f64::from(i % 3) + v).min(255.0) as u8
            })
            .collect();
        let rgb: Vec<u8> = grey.iter().flat_map(|&v| [v, v / 2, v / 4]).collect();
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds");
        let put = |dir: &str, name: &str, bytes: Vec<u8>| {
            let d = root.join(dir);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join(name), bytes).unwrap();
        };
        put(
            "jpeg",
            "sky-64x48-grey.jpg",
            jpeg_of(&grey, w, h, ExtendedColorType::L8, 90),
        );
        put(
            "jpeg",
            "sky-64x48-rgb.jpg",
            jpeg_of(&rgb, w, h, ExtendedColorType::Rgb8, 85),
        );
        put(
            "bmp",
            "sky-64x48-grey.bmp",
            bmp_of(&grey, w, h, ExtendedColorType::L8),
        );
        put(
            "bmp",
            "sky-64x48-rgb.bmp",
            bmp_of(&rgb, w, h, ExtendedColorType::Rgb8),
        );
    }
}
