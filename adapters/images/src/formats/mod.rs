//! Image files (docs/spec.md §14.1): which format a file is (magic bytes first, the file
//! extension only to choose a writer), reading it into an [`Image`] with the camera's readout
//! orientation applied, writing an [`Image`], and reading a batch that reports and skips a
//! bad file. One submodule per format: [`fits`] (navcal's own reader and writer), [`tiff`]
//! and [`png`] (the image-rs codecs).
//!
//! The pixel convention is the one of the observation files and camera models: column index
//! = s, row index = l, pixel centres at integers, the first stored row is l = 0 (FITS: NAXIS1
//! runs along s).

pub mod decode;
pub mod fits;
pub mod png;
pub mod readout;
pub mod tiff;

use std::fmt;
use std::path::{Path, PathBuf};

use crate::raster::Image;
pub use navcal_io::camera_file::Readout;

/// Why an image file could not be read or written.
#[derive(Debug)]
pub enum ImageErrorKind {
    Io(std::io::Error),
    /// Neither FITS, TIFF, PNG, JPEG nor BMP by its first bytes.
    NotAnImage,
    /// The file ends before the data its header announces.
    Truncated(String),
    /// A valid file of a kind navcal does not read (colour, a BITPIX, a bit depth).
    Unsupported(String),
    /// A header or data that contradicts itself.
    Malformed(String),
    /// The image does not fit the camera's detector.
    WrongSize(String),
}

impl fmt::Display for ImageErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(e) => write!(f, "{e}"),
            Self::NotAnImage => f.write_str(
                "not an image file (neither FITS, TIFF, PNG, JPEG nor BMP by its first bytes)",
            ),
            Self::Truncated(m) => write!(f, "truncated: {m}"),
            Self::Unsupported(m) => write!(f, "unsupported: {m}"),
            Self::Malformed(m) => write!(f, "malformed: {m}"),
            Self::WrongSize(m) => write!(f, "wrong size: {m}"),
        }
    }
}

/// An image file error, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("image `{}`: {kind}", path.display())]
pub struct ImageFileError {
    pub path: PathBuf,
    pub kind: ImageErrorKind,
}

impl ImageFileError {
    pub fn new(path: impl AsRef<Path>, kind: ImageErrorKind) -> Self {
        Self {
            path: path.as_ref().to_path_buf(),
            kind,
        }
    }
}

/// The image file formats navcal reads (all) and writes (FITS, TIFF, PNG: [`Format::ALL`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    Fits,
    Tiff,
    Png,
    /// Read only (lossy: a star camera's own files are never written as JPEG by navcal).
    Jpeg,
    /// Read only.
    Bmp,
}

impl Format {
    /// The formats navcal writes (and reads): `navcal render --format`, the round trips.
    pub const ALL: [Format; 3] = [Format::Fits, Format::Tiff, Format::Png];
    /// Every format navcal reads.
    pub const READ: [Format; 5] = [
        Format::Fits,
        Format::Tiff,
        Format::Png,
        Format::Jpeg,
        Format::Bmp,
    ];

    /// The format whose magic bytes `head` starts with.
    pub fn from_magic(head: &[u8]) -> Option<Format> {
        if head.starts_with(b"SIMPLE  =") {
            Some(Format::Fits)
        } else if head.starts_with(b"II*\0")
            || head.starts_with(b"MM\0*")
            || head.starts_with(b"II+\0")
            || head.starts_with(b"MM\0+")
        {
            Some(Format::Tiff)
        } else if head.starts_with(b"\x89PNG\r\n\x1a\n") {
            Some(Format::Png)
        } else if head.starts_with(&[0xFF, 0xD8, 0xFF]) {
            // SOI then the first marker.
            Some(Format::Jpeg)
        } else if is_bmp(head) {
            Some(Format::Bmp)
        } else {
            None
        }
    }

    /// The format a file name's extension names (case-insensitive).
    pub fn from_extension(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "fits" | "fit" | "fts" => Some(Format::Fits),
            "tif" | "tiff" => Some(Format::Tiff),
            "png" => Some(Format::Png),
            "jpg" | "jpeg" => Some(Format::Jpeg),
            "bmp" => Some(Format::Bmp),
            _ => None,
        }
    }

    /// The extension navcal writes (reads, for JPEG and BMP).
    pub fn extension(self) -> &'static str {
        match self {
            Format::Fits => "fits",
            Format::Tiff => "tiff",
            Format::Png => "png",
            Format::Jpeg => "jpg",
            Format::Bmp => "bmp",
        }
    }

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        self.extension()
    }

    /// The written format `name` names (`navcal render --format`): FITS, TIFF or PNG.
    pub fn from_name(name: &str) -> Option<Format> {
        match name.to_ascii_lowercase().as_str() {
            "fits" => Some(Format::Fits),
            "tiff" | "tif" => Some(Format::Tiff),
            "png" => Some(Format::Png),
            _ => None,
        }
    }
}

/// A BMP by its first bytes: `BM`, then (at byte 14) the size of one of the DIB headers
/// (12, 40, 52, 56, 64, 108 or 124 bytes): `BM` alone is two ASCII letters a text file may
/// start with.
fn is_bmp(head: &[u8]) -> bool {
    head.len() >= 18
        && head.starts_with(b"BM")
        && [12, 40, 52, 56, 64, 108, 124].contains(&u32::from_le_bytes([
            head[14], head[15], head[16], head[17],
        ]))
}

/// Sample type of a written file. TIFF and PNG take `U8` and `U16`; FITS takes all
/// (`U16` as BITPIX 16 with BZERO = 32768, the FITS convention for unsigned 16-bit).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleType {
    U8,
    U16,
    I16,
    I32,
    F32,
    F64,
}

/// A FITS header value written by [`write_image`] (other formats ignore the keywords).
#[derive(Clone, Debug, PartialEq)]
pub enum HeaderValue {
    Int(i64),
    Float(f64),
    Text(String),
    Bool(bool),
}

/// One extra header card: keyword (≤ 8 characters, upper case), value, comment.
#[derive(Clone, Debug, PartialEq)]
pub struct HeaderCard {
    pub key: String,
    pub value: HeaderValue,
    pub comment: String,
}

impl HeaderCard {
    pub fn new(key: &str, value: HeaderValue, comment: &str) -> Self {
        Self {
            key: key.to_string(),
            value,
            comment: comment.to_string(),
        }
    }
}

/// How [`write_image`] stores an image.
#[derive(Clone, Debug, PartialEq)]
pub struct WriteOptions {
    pub sample: SampleType,
    /// TIFF compression.
    pub tiff_compression: tiff::TiffCompression,
    /// Extra FITS header cards.
    pub fits_header: Vec<HeaderCard>,
}

impl WriteOptions {
    pub fn new(sample: SampleType) -> Self {
        Self {
            sample,
            tiff_compression: tiff::TiffCompression::None,
            fits_header: Vec::new(),
        }
    }
}

/// The most pixels navcal decodes from one image file without a camera to check it against
/// (docs/spec.md §14.1): 2²⁸, a 16384 × 16384 detector, 1 GiB of `f32` samples. A header
/// declaring more is refused before anything is allocated.
pub const MAX_PIXELS: u64 = 1 << 28;

/// What a decoder may allocate for one image, checked against the header's declared size
/// BEFORE the pixel buffer is allocated (a 74-byte PNG can declare 200000 × 200000).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SizeBound {
    /// The camera's detector, width × height (after the readout orientation; a transposing
    /// readout stores height × width, which is accepted too).
    Detector { width: usize, height: usize },
    /// No camera: at most [`MAX_PIXELS`].
    Limit,
}

impl SizeBound {
    /// Refuses a declared `w` × `h` the bound does not allow.
    pub(crate) fn check(self, w: u64, h: u64) -> Result<(), ImageErrorKind> {
        match self {
            SizeBound::Detector { width, height } => {
                let (dw, dh) = (width as u64, height as u64);
                if (w, h) == (dw, dh) || (w, h) == (dh, dw) {
                    Ok(())
                } else {
                    Err(ImageErrorKind::WrongSize(format!(
                        "the header declares {w} x {h} pixels, the camera's detector is {width} x {height} (checked before decoding)"
                    )))
                }
            }
            SizeBound::Limit => match w.checked_mul(h) {
                Some(n) if n <= MAX_PIXELS => Ok(()),
                _ => Err(ImageErrorKind::Unsupported(format!(
                    "the header declares {w} x {h} pixels, more than navcal's limit of {MAX_PIXELS} (16384 x 16384) pixels per image"
                ))),
            },
        }
    }

    /// The most decoded bytes of `per` bytes per sample this bound allows.
    pub(crate) fn max_bytes(self, per: u64) -> u64 {
        let px = match self {
            SizeBound::Detector { width, height } => (width as u64).saturating_mul(height as u64),
            SizeBound::Limit => MAX_PIXELS,
        };
        px.saturating_mul(per)
    }
}

/// Pixel values as stored: rounded to the nearest integer and clamped to the type's range
/// for the integer types (the caller decides the scaling; a renderer's ADU already are).
pub(crate) fn to_u16(v: f32) -> u16 {
    v.round().clamp(0.0, u16::MAX as f32) as u16
}

pub(crate) fn to_u8(v: f32) -> u8 {
    v.round().clamp(0.0, u8::MAX as f32) as u8
}

/// Reads an image file of any supported format (recognised by its magic bytes, whatever
/// its extension), with no readout transform (the file's raster as stored), of at most
/// [`MAX_PIXELS`] pixels.
pub fn read_raw(path: impl AsRef<Path>) -> Result<Image, ImageFileError> {
    read_raw_bounded(path, SizeBound::Limit)
}

/// As [`read_raw`], the header's size checked against `bound` before decoding.
pub fn read_raw_bounded(path: impl AsRef<Path>, bound: SizeBound) -> Result<Image, ImageFileError> {
    let path = path.as_ref();
    let bytes =
        std::fs::read(path).map_err(|e| ImageFileError::new(path, ImageErrorKind::Io(e)))?;
    let err = |kind| ImageFileError::new(path, kind);
    match Format::from_magic(&bytes) {
        Some(Format::Fits) => fits::decode_bounded(&bytes, bound).map_err(err),
        Some(Format::Tiff) => tiff::decode_bounded(&bytes, bound).map_err(err),
        Some(Format::Png) => png::decode_bounded(&bytes, bound).map_err(err),
        Some(Format::Jpeg) => decode::jpeg(&bytes, bound).map_err(err),
        Some(Format::Bmp) => decode::bmp(&bytes, bound).map_err(err),
        None => Err(err(ImageErrorKind::NotAnImage)),
    }
}

/// Reads an image file and applies the camera's readout orientation, so the result is in
/// detector coordinates (s, l).
pub fn read_image(path: impl AsRef<Path>, readout: Readout) -> Result<Image, ImageFileError> {
    Ok(readout::apply(readout, read_raw(path)?))
}

/// Reads an image file as [`read_image`] does and checks it is `width` x `height` (the
/// camera's detector) after the readout orientation.
pub fn read_image_for(
    path: impl AsRef<Path>,
    readout: Readout,
    width: usize,
    height: usize,
) -> Result<Image, ImageFileError> {
    let path = path.as_ref();
    let bound = SizeBound::Detector { width, height };
    let img = readout::apply(readout, read_raw_bounded(path, bound)?);
    if img.width() != width || img.height() != height {
        return Err(ImageFileError::new(
            path,
            ImageErrorKind::WrongSize(format!(
                "{} x {} pixels (after the readout orientation), the camera's detector is {width} x {height}",
                img.width(),
                img.height()
            )),
        ));
    }
    Ok(img)
}

/// Reads a batch of files one at a time (constant memory): each good image is handed to
/// `each` with its path; a bad file is handed to `bad` and skipped, the batch goes on.
/// Returns the number of images read.
pub fn read_batch<P: AsRef<Path>>(
    paths: &[P],
    readout: Readout,
    mut each: impl FnMut(&Path, Image),
    mut bad: impl FnMut(ImageFileError),
) -> usize {
    let mut n = 0;
    for p in paths {
        match read_image(p, readout) {
            Ok(img) => {
                n += 1;
                each(p.as_ref(), img);
            }
            Err(e) => bad(e),
        }
    }
    n
}

/// Writes `image` to `path` in `format` (atomically: a partly written file never has the
/// final name).
pub fn write_image(
    path: impl AsRef<Path>,
    image: &Image,
    format: Format,
    options: &WriteOptions,
) -> Result<(), ImageFileError> {
    let path = path.as_ref();
    let err = |kind| ImageFileError::new(path, kind);
    let bytes = match format {
        Format::Fits => fits::encode(image, options.sample, &options.fits_header),
        Format::Tiff => tiff::encode(image, options.sample, options.tiff_compression),
        Format::Png => png::encode(image, options.sample),
        Format::Jpeg => Err(ImageErrorKind::Unsupported(
            "navcal reads JPEG files but writes FITS, TIFF and PNG".into(),
        )),
        Format::Bmp => Err(ImageErrorKind::Unsupported(
            "navcal reads BMP files but writes FITS, TIFF and PNG".into(),
        )),
    }
    .map_err(err)?;
    navcal_io::atomic::write_atomic(path, bytes).map_err(|e| err(ImageErrorKind::Io(e)))
}
