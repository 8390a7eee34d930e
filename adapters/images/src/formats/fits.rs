//! FITS images (docs/spec.md §14.1), read and written by navcal itself: the primary HDU or
//! the first IMAGE extension with data; BITPIX 8, 16, 32, −32, −64 (big-endian, as FITS
//! stores them); the physical value is BZERO + BSCALE · stored. NAXIS1 runs along s, the
//! first stored row is l = 0. Axes beyond the second must have length 1.
//!
//! Why our own code: the one maintained pure-Rust FITS crate, `fitsrs` (0.4), only parses;
//! the renderer must write FITS, and a FITS image is 2880-byte blocks of 80-character header
//! cards followed by the big-endian data — reading and writing that format in one small
//! module keeps the card rules in one place instead of two libraries' worth.

use super::{to_u16, to_u8, HeaderCard, HeaderValue, ImageErrorKind, SampleType, SizeBound};
use crate::raster::Image;

const BLOCK: usize = 2880;
const CARD: usize = 80;

/// One parsed header: the keyword values navcal needs.
#[derive(Debug, Default)]
struct Header {
    bitpix: Option<i64>,
    naxis: Vec<u64>,
    bzero: f64,
    bscale: f64,
    pcount: u64,
    gcount: u64,
    xtension: Option<String>,
    /// Bytes of header (whole blocks).
    len: usize,
}

fn malformed(m: impl Into<String>) -> ImageErrorKind {
    ImageErrorKind::Malformed(m.into())
}

/// The value field of a card (columns 11–80, before a `/` comment), trimmed.
fn value_of(card: &str) -> &str {
    let v = &card[10.min(card.len())..];
    if let Some(rest) = v.trim_start().strip_prefix('\'') {
        // A string: up to the closing quote ('' is an escaped quote; names here have none).
        return rest.split('\'').next().unwrap_or("").trim_end();
    }
    v.split('/').next().unwrap_or("").trim()
}

fn int(key: &str, card: &str) -> Result<i64, ImageErrorKind> {
    let v = value_of(card);
    v.parse()
        .map_err(|_| malformed(format!("header keyword {key} = {v:?} is not an integer")))
}

fn float(key: &str, card: &str) -> Result<f64, ImageErrorKind> {
    let v = value_of(card).replace(['D', 'd'], "E");
    v.parse()
        .map_err(|_| malformed(format!("header keyword {key} = {v:?} is not a number")))
}

/// One 80-byte header card as text. FITS headers are ASCII (FITS 4.0 §4.1.1: bytes 0x20 to
/// 0x7E), checked byte by byte: a multi-byte UTF-8 character is no card, and slicing one at
/// the keyword's column 8 would split it.
fn ascii_card(raw: &[u8], offset: usize) -> Result<&str, ImageErrorKind> {
    if let Some(i) = raw.iter().position(|b| !(0x20..=0x7e).contains(b)) {
        let key = String::from_utf8_lossy(&raw[..8.min(i)])
            .trim_end()
            .to_string();
        return Err(malformed(format!(
            "header card {} (at byte {offset}{}) has the non-ASCII byte 0x{:02x} in column {}; FITS header cards are printable ASCII",
            offset / CARD + 1,
            if key.is_empty() { String::new() } else { format!(", keyword {key}") },
            raw[i],
            i + 1
        )));
    }
    Ok(std::str::from_utf8(raw).expect("ASCII is UTF-8"))
}

/// Parses the header starting at `bytes[0]`.
fn parse_header(bytes: &[u8], at: usize) -> Result<Header, ImageErrorKind> {
    let mut h = Header {
        bscale: 1.0,
        gcount: 1,
        ..Header::default()
    };
    let mut naxis_n: Option<usize> = None;
    let mut pos = 0;
    loop {
        if pos + CARD > bytes.len() {
            return Err(ImageErrorKind::Truncated(format!(
                "the header starting at byte {at} has no END card before the end of the file"
            )));
        }
        let card = ascii_card(&bytes[pos..pos + CARD], at + pos)?;
        pos += CARD;
        let key = card[..8].trim_end();
        match key {
            "END" => break,
            "BITPIX" => h.bitpix = Some(int(key, card)?),
            "NAXIS" => {
                let n = int(key, card)?;
                if !(0..=999).contains(&n) {
                    return Err(malformed(format!("NAXIS = {n}")));
                }
                naxis_n = Some(n as usize);
                h.naxis = vec![0; n as usize];
            }
            "BZERO" => h.bzero = float(key, card)?,
            "BSCALE" => h.bscale = float(key, card)?,
            "PCOUNT" => h.pcount = int(key, card)?.max(0) as u64,
            "GCOUNT" => h.gcount = int(key, card)?.max(0) as u64,
            "XTENSION" => h.xtension = Some(value_of(card).to_string()),
            k if k.starts_with("NAXIS") => {
                if let Ok(i) = k[5..].parse::<usize>() {
                    let n = int(k, card)?;
                    if n < 0 {
                        return Err(malformed(format!("{k} = {n} is negative")));
                    }
                    match h.naxis.get_mut(i.wrapping_sub(1)) {
                        Some(slot) => *slot = n as u64,
                        None => {
                            return Err(malformed(format!(
                                "{k} given but NAXIS = {}",
                                naxis_n.unwrap_or(0)
                            )))
                        }
                    }
                }
            }
            _ => {}
        }
    }
    h.len = pos.div_ceil(BLOCK) * BLOCK;
    if naxis_n.is_none() {
        return Err(malformed(format!(
            "the header starting at byte {at} has no NAXIS"
        )));
    }
    Ok(h)
}

impl Header {
    fn bytes_per_value(&self) -> Result<usize, ImageErrorKind> {
        match self.bitpix {
            Some(8) => Ok(1),
            Some(16) => Ok(2),
            Some(32) | Some(-32) => Ok(4),
            Some(64) | Some(-64) => Ok(8),
            Some(b) => Err(ImageErrorKind::Unsupported(format!(
                "BITPIX = {b}; navcal reads BITPIX 8, 16, 32, -32, -64"
            ))),
            None => Err(malformed("no BITPIX")),
        }
    }

    /// Bytes of data after the header (before padding to a block).
    fn data_len(&self) -> Result<usize, ImageErrorKind> {
        let per = self.bytes_per_value()? as u64;
        let overflow = || malformed(format!("data size of axes {:?} overflows", self.naxis));
        let n: u64 = if self.naxis.is_empty() {
            0
        } else {
            self.naxis
                .iter()
                .try_fold(1u64, |acc, &a| acc.checked_mul(a))
                .ok_or_else(overflow)?
        };
        let total = self
            .pcount
            .checked_add(n)
            .and_then(|v| v.checked_mul(self.gcount))
            .and_then(|v| v.checked_mul(per))
            .ok_or_else(overflow)?;
        usize::try_from(total).map_err(|_| overflow())
    }
}

/// Decodes the first HDU with image data: the primary HDU, or else the first
/// `XTENSION = 'IMAGE'` extension, of at most [`super::MAX_PIXELS`] pixels.
pub fn decode(bytes: &[u8]) -> Result<Image, ImageErrorKind> {
    decode_bounded(bytes, SizeBound::Limit)
}

/// As [`decode`], the image's NAXIS1 × NAXIS2 checked against `bound` (and the data against
/// the file's length) before the pixels are allocated.
pub fn decode_bounded(bytes: &[u8], bound: SizeBound) -> Result<Image, ImageErrorKind> {
    let mut at = 0;
    let mut first = true;
    loop {
        if at >= bytes.len() {
            return Err(ImageErrorKind::Unsupported(
                "the FITS file has no image: the primary HDU has no data and no IMAGE extension follows"
                    .into(),
            ));
        }
        let h = parse_header(&bytes[at..], at)?;
        let data_start = at + h.len;
        let data_len = h.data_len()?;
        let is_image = first || h.xtension.as_deref() == Some("IMAGE");
        if is_image && data_len > 0 {
            return decode_data(&h, &bytes[data_start.min(bytes.len())..], data_start, bound);
        }
        first = false;
        at = data_start + data_len.div_ceil(BLOCK) * BLOCK;
    }
}

fn decode_data(
    h: &Header,
    data: &[u8],
    start: usize,
    bound: SizeBound,
) -> Result<Image, ImageErrorKind> {
    if h.naxis.len() < 2 {
        return Err(ImageErrorKind::Unsupported(format!(
            "a FITS image with NAXIS = {} (navcal reads 2-D images)",
            h.naxis.len()
        )));
    }
    if h.naxis[2..].iter().any(|&n| n != 1) {
        return Err(ImageErrorKind::Unsupported(format!(
            "a FITS data cube of axes {:?} (navcal reads 2-D images; extra axes must have length 1)",
            h.naxis
        )));
    }
    let bitpix = h.bitpix.unwrap_or(0);
    if bitpix == 64 {
        return Err(ImageErrorKind::Unsupported(
            "BITPIX = 64 (64-bit integers); navcal reads BITPIX 8, 16, 32, -32, -64".into(),
        ));
    }
    bound.check(h.naxis[0], h.naxis[1])?;
    let (w, hh) = (h.naxis[0] as usize, h.naxis[1] as usize);
    let per = h.bytes_per_value()?;
    // Cannot overflow: data_len() checked the product of the axes.
    let need = w * hh * per;
    if data.len() < need {
        return Err(ImageErrorKind::Truncated(format!(
            "the header announces {w} x {hh} pixels of BITPIX {bitpix} ({need} bytes from byte {start}), the file has {} bytes there",
            data.len()
        )));
    }
    let (z, k) = (h.bzero, h.bscale);
    let phys = |raw: f64| (z + k * raw) as f32;
    let d = &data[..need];
    let pixels: Vec<f32> = match bitpix {
        8 => d.iter().map(|&b| phys(b as f64)).collect(),
        16 => d
            .chunks_exact(2)
            .map(|c| phys(i16::from_be_bytes([c[0], c[1]]) as f64))
            .collect(),
        32 => d
            .chunks_exact(4)
            .map(|c| phys(i32::from_be_bytes(c.try_into().unwrap()) as f64))
            .collect(),
        -32 => d
            .chunks_exact(4)
            .map(|c| phys(f32::from_be_bytes(c.try_into().unwrap()) as f64))
            .collect(),
        -64 => d
            .chunks_exact(8)
            .map(|c| phys(f64::from_be_bytes(c.try_into().unwrap())))
            .collect(),
        b => {
            return Err(ImageErrorKind::Unsupported(format!(
                "BITPIX = {b}; navcal reads BITPIX 8, 16, 32, -32, -64"
            )))
        }
    };
    Image::new(w, hh, pixels).map_err(|e| malformed(e.to_string()))
}

fn card(text: String) -> String {
    format!("{text:<80.80}")
}

fn value_card(key: &str, value: &HeaderValue, comment: &str) -> String {
    let v = match value {
        HeaderValue::Int(i) => format!("{i:>20}"),
        // Shortest round-trip digits; FITS wants an exponent letter, which Rust's `{:e}` has.
        HeaderValue::Float(x) => {
            let s = format!("{x:?}");
            let s = if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN")
            {
                s
            } else {
                format!("{s}.0")
            };
            format!("{:>20}", s.replace('e', "E"))
        }
        HeaderValue::Bool(b) => format!("{:>20}", if *b { "T" } else { "F" }),
        HeaderValue::Text(t) => format!("'{:<8}'", t.replace('\'', "''")),
    };
    if comment.is_empty() {
        card(format!("{key:<8}= {v}"))
    } else {
        card(format!("{key:<8}= {v} / {comment}"))
    }
}

/// Encodes a single-HDU FITS file (primary HDU) of `sample` type with the extra `cards`.
pub fn encode(
    image: &Image,
    sample: SampleType,
    cards: &[HeaderCard],
) -> Result<Vec<u8>, ImageErrorKind> {
    let (bitpix, bzero) = match sample {
        SampleType::U8 => (8, None),
        SampleType::U16 => (16, Some(32768.0)),
        SampleType::I16 => (16, None),
        SampleType::I32 => (32, None),
        SampleType::F32 => (-32, None),
        SampleType::F64 => (-64, None),
    };
    let mut head = vec![
        value_card("SIMPLE", &HeaderValue::Bool(true), "conforms to FITS"),
        value_card("BITPIX", &HeaderValue::Int(bitpix), ""),
        value_card("NAXIS", &HeaderValue::Int(2), ""),
        value_card(
            "NAXIS1",
            &HeaderValue::Int(image.width() as i64),
            "columns: s",
        ),
        value_card(
            "NAXIS2",
            &HeaderValue::Int(image.height() as i64),
            "rows: l, first stored row l = 0",
        ),
    ];
    if let Some(z) = bzero {
        head.push(value_card(
            "BZERO",
            &HeaderValue::Float(z),
            "unsigned 16-bit",
        ));
        head.push(value_card("BSCALE", &HeaderValue::Float(1.0), ""));
    }
    for c in cards {
        let key = c.key.to_ascii_uppercase();
        if key.is_empty()
            || key.len() > 8
            || !key
                .bytes()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
        {
            return Err(malformed(format!(
                "FITS keyword {:?} must be 1-8 characters of A-Z, 0-9, - and _",
                c.key
            )));
        }
        head.push(value_card(&key, &c.value, &c.comment));
    }
    head.push(card("END".into()));
    let mut out: Vec<u8> = head.concat().into_bytes();
    out.resize(out.len().div_ceil(BLOCK) * BLOCK, b' ');
    let px = image.pixels();
    match sample {
        SampleType::U8 => out.extend(px.iter().map(|&v| to_u8(v))),
        SampleType::U16 => {
            for &v in px {
                let u = to_u16(v);
                out.extend_from_slice(&((u as i32 - 32768) as i16).to_be_bytes());
            }
        }
        SampleType::I16 => {
            for &v in px {
                let i = v.round().clamp(i16::MIN as f32, i16::MAX as f32) as i16;
                out.extend_from_slice(&i.to_be_bytes());
            }
        }
        SampleType::I32 => {
            for &v in px {
                let i = (v as f64).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32;
                out.extend_from_slice(&i.to_be_bytes());
            }
        }
        SampleType::F32 => px
            .iter()
            .for_each(|v| out.extend_from_slice(&v.to_be_bytes())),
        SampleType::F64 => px
            .iter()
            .for_each(|&v| out.extend_from_slice(&(v as f64).to_be_bytes())),
    }
    out.resize(out.len().div_ceil(BLOCK) * BLOCK, 0);
    Ok(out)
}

/// The header cards of the first HDU as (keyword, value text) pairs, for callers that want
/// a rendered image's EXPTIME, time or attitude.
pub fn header_values(bytes: &[u8]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for c in bytes.chunks_exact(CARD) {
        let Ok(card) = ascii_card(c, 0) else {
            break;
        };
        let key = card[..8].trim_end();
        if key == "END" {
            break;
        }
        if card.get(8..10) == Some("= ") {
            out.push((key.to_string(), value_of(card).to_string()));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_card(raw: &[u8]) -> Vec<u8> {
        let img = Image::new(2, 2, vec![1.0; 4]).unwrap();
        let mut bytes = encode(&img, SampleType::U8, &[]).unwrap();
        // Card 6 (after SIMPLE, BITPIX, NAXIS, NAXIS1, NAXIS2) is END: put ours there.
        let at = 5 * CARD;
        let mut card = raw.to_vec();
        card.resize(CARD, b' ');
        bytes.splice(at..at, card);
        bytes.drain(2880..2880 + CARD);
        bytes
    }

    #[test]
    fn a_non_ascii_card_is_an_error_naming_it_wherever_the_byte_is() {
        let e = decode(&with_card("COMMENT\u{e9}".as_bytes()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("header card 6") && e.contains("keyword COMMENT") && e.contains("column 8"),
            "{e}"
        );
        let e = decode(&with_card("OBSERVER= 'Jos\u{e9}'".as_bytes()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("keyword OBSERVER") && e.contains("column 15"),
            "{e}"
        );
        assert!(decode(&with_card(b"COMMENT plain ASCII")).is_ok());
        assert!(header_values(&with_card("COMMENT\u{e9}".as_bytes())).len() == 5);
    }

    #[test]
    fn axes_beyond_the_bound_are_refused_before_the_data() {
        let img = Image::new(3, 2, vec![1.0; 6]).unwrap();
        let bytes = encode(&img, SampleType::U8, &[]).unwrap();
        let bound = SizeBound::Detector {
            width: 2,
            height: 2,
        };
        let e = decode_bounded(&bytes, bound).unwrap_err().to_string();
        assert!(e.contains("declares 3 x 2"), "{e}");
        let transposed = SizeBound::Detector {
            width: 2,
            height: 3,
        };
        assert!(decode_bounded(&bytes, transposed).is_ok());
    }
}
