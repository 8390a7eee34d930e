//! FITS as foreign tools write it for navcal's imports and exports: header cards (80
//! characters, 2880-byte blocks; the WCS headers astrometry.net writes, the headers `navcal
//! export --to fits-wcs` writes) and binary tables (astrometry.net's `.corr` match lists).
//!
//! Why not navcal-images' FITS module: it reads and writes images and sits above the
//! simulator (rendering), which this crate must not depend on; its header reading keeps only
//! the keywords of an image. Here every card is kept by name with its position, so an error
//! names the keyword and the card, and binary-table columns are decoded by name.

use std::path::Path;

use crate::error::InteropError;

const BLOCK: usize = 2880;
const CARD: usize = 80;

/// One header card: keyword, value text (a string without its quotes), 1-based card number.
#[derive(Clone, Debug, PartialEq)]
pub struct Card {
    pub key: String,
    pub value: String,
    /// Whether the value was a quoted string.
    pub quoted: bool,
    pub number: usize,
}

/// A header: its cards in file order.
#[derive(Clone, Debug, Default)]
pub struct Header {
    pub cards: Vec<Card>,
}

impl Header {
    pub fn get(&self, key: &str) -> Option<&Card> {
        self.cards.iter().find(|c| c.key == key)
    }

    pub fn has(&self, key: &str) -> bool {
        self.get(key).is_some()
    }

    /// The number a keyword holds, `None` when absent; an error when it is not a number.
    pub fn float(&self, path: &Path, key: &str) -> Result<Option<f64>, InteropError> {
        let Some(c) = self.get(key) else {
            return Ok(None);
        };
        let text = c.value.replace(['D', 'd'], "E");
        match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && !c.quoted => Ok(Some(v)),
            _ => Err(InteropError::input(
                path,
                format!(
                    "header card {} `{key}` = {:?} is not a finite number",
                    c.number, c.value
                ),
            )),
        }
    }

    /// The number a keyword must hold.
    pub fn require(&self, path: &Path, key: &str, needed_for: &str) -> Result<f64, InteropError> {
        self.float(path, key)?
            .ok_or_else(|| InteropError::missing(path, key, needed_for))
    }

    /// The integer a keyword must hold.
    pub fn require_int(
        &self,
        path: &Path,
        key: &str,
        needed_for: &str,
    ) -> Result<i64, InteropError> {
        let v = self.require(path, key, needed_for)?;
        if v.fract() != 0.0 || v.abs() > 1e15 {
            return Err(InteropError::input(
                path,
                format!("header keyword `{key}` = {v} is not an integer"),
            ));
        }
        Ok(v as i64)
    }

    /// The string a keyword holds, trimmed, `None` when absent.
    pub fn string(&self, key: &str) -> Option<String> {
        self.get(key).map(|c| c.value.trim().to_string())
    }
}

/// The value of a card's value field (columns 11–80): a quoted string (`''` an escaped
/// quote) or the text before a `/` comment.
fn parse_value(field: &str) -> (String, bool) {
    let t = field.trim_start();
    if let Some(rest) = t.strip_prefix('\'') {
        let mut out = String::new();
        let mut chars = rest.chars().peekable();
        while let Some(ch) = chars.next() {
            if ch == '\'' {
                if chars.peek() == Some(&'\'') {
                    out.push('\'');
                    chars.next();
                } else {
                    break;
                }
            } else {
                out.push(ch);
            }
        }
        return (out.trim_end().to_string(), true);
    }
    (t.split('/').next().unwrap_or("").trim().to_string(), false)
}

/// Parses the header that starts at `bytes[0]`; returns it and its length in bytes (whole
/// blocks).
fn parse_header(bytes: &[u8], at: usize, path: &Path) -> Result<(Header, usize), InteropError> {
    let mut header = Header::default();
    let mut pos = 0;
    loop {
        if pos + CARD > bytes.len() {
            return Err(InteropError::input(
                path,
                format!("the FITS header starting at byte {at} has no END card"),
            ));
        }
        let card = std::str::from_utf8(&bytes[pos..pos + CARD]).map_err(|_| {
            InteropError::input(
                path,
                format!(
                    "FITS header card at byte {} is not ASCII: not a FITS file?",
                    at + pos
                ),
            )
        })?;
        pos += CARD;
        let key = card[..8].trim_end().to_string();
        if key == "END" {
            break;
        }
        if card.get(8..10) == Some("= ") {
            let (value, quoted) = parse_value(&card[10..]);
            header.cards.push(Card {
                key,
                value,
                quoted,
                number: pos / CARD,
            });
        }
    }
    if !header.has("SIMPLE") && !header.has("XTENSION") {
        return Err(InteropError::input(
            path,
            "not a FITS file: the first header has neither SIMPLE nor XTENSION",
        ));
    }
    Ok((header, pos.div_ceil(BLOCK) * BLOCK))
}

/// One header-data unit: its header and the byte range of its data.
#[derive(Clone, Debug)]
pub struct Hdu {
    pub header: Header,
    pub data: std::ops::Range<usize>,
}

/// Every HDU of a FITS file (a bare header without data, as astrometry.net's `.wcs`, too).
pub fn read_hdus(bytes: &[u8], path: &Path) -> Result<Vec<Hdu>, InteropError> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        // Padding after the last HDU (zeros or blanks) ends the file.
        if bytes[at..].iter().all(|&b| b == 0 || b == b' ') {
            break;
        }
        let (header, len) = parse_header(&bytes[at..], at, path)?;
        let data_len = data_len(&header, path)?;
        let start = at + len;
        if start + data_len > bytes.len() {
            return Err(InteropError::input(
                path,
                format!(
                    "truncated: HDU {} announces {data_len} bytes of data from byte {start}, the file has {}",
                    out.len() + 1,
                    bytes.len()
                ),
            ));
        }
        out.push(Hdu {
            header,
            data: start..start + data_len,
        });
        at = start + data_len.div_ceil(BLOCK) * BLOCK;
    }
    if out.is_empty() {
        return Err(InteropError::input(path, "empty file: no FITS header"));
    }
    Ok(out)
}

fn data_len(h: &Header, path: &Path) -> Result<usize, InteropError> {
    let naxis = h.require_int(path, "NAXIS", "the size of the data")?;
    if naxis == 0 {
        return Ok(0);
    }
    let bitpix = h.require_int(path, "BITPIX", "the size of the data")?;
    let mut n: i64 = 1;
    for i in 1..=naxis {
        let k = format!("NAXIS{i}");
        n = n.saturating_mul(h.require_int(path, &k, "the size of the data")?.max(0));
    }
    let pcount = h.float(path, "PCOUNT")?.unwrap_or(0.0) as i64;
    let gcount = h.float(path, "GCOUNT")?.unwrap_or(1.0) as i64;
    let bytes = (bitpix.abs() / 8)
        .saturating_mul(gcount)
        .saturating_mul(pcount.saturating_add(n));
    usize::try_from(bytes).map_err(|_| InteropError::input(path, "data size overflows"))
}

/// A binary table's numeric columns, decoded to f64 by name.
#[derive(Clone, Debug)]
pub struct BinTable {
    pub names: Vec<String>,
    pub columns: Vec<Option<Vec<f64>>>,
    pub rows: usize,
}

impl BinTable {
    /// A numeric column by name (case-insensitive, as FITS compares TTYPE).
    pub fn column(&self, path: &Path, name: &str) -> Result<&[f64], InteropError> {
        let i = self
            .names
            .iter()
            .position(|n| n.eq_ignore_ascii_case(name))
            .ok_or_else(|| {
                InteropError::missing(
                    path,
                    format!("TTYPEn = '{name}'"),
                    format!("a column `{name}`; the table has {}", self.names.join(", ")),
                )
            })?;
        self.columns[i].as_deref().ok_or_else(|| {
            InteropError::input(path, format!("column `{name}` is not a scalar number"))
        })
    }
}

/// Bytes per element and whether navcal decodes the type as a number.
fn form_width(code: char) -> Option<(usize, bool)> {
    Some(match code {
        'L' | 'A' => (1, false),
        'B' => (1, true),
        'I' => (2, true),
        'J' | 'E' => (4, true),
        'K' | 'D' => (8, true),
        'C' | 'P' => (8, false),
        'M' | 'Q' => (16, false),
        _ => return None,
    })
}

fn decode(code: char, b: &[u8]) -> f64 {
    match code {
        'B' => b[0] as f64,
        'I' => i16::from_be_bytes([b[0], b[1]]) as f64,
        'J' => i32::from_be_bytes(b[..4].try_into().unwrap()) as f64,
        'K' => i64::from_be_bytes(b[..8].try_into().unwrap()) as f64,
        'E' => f32::from_be_bytes(b[..4].try_into().unwrap()) as f64,
        _ => f64::from_be_bytes(b[..8].try_into().unwrap()),
    }
}

/// Decodes the binary table of `hdu` (`XTENSION = 'BINTABLE'`).
pub fn bintable(bytes: &[u8], hdu: &Hdu, path: &Path) -> Result<BinTable, InteropError> {
    let h = &hdu.header;
    if h.string("XTENSION").as_deref() != Some("BINTABLE") {
        return Err(InteropError::input(path, "this HDU is not a binary table"));
    }
    let row_len = h.require_int(path, "NAXIS1", "the row length")? as usize;
    let rows = h.require_int(path, "NAXIS2", "the row count")? as usize;
    let fields = h.require_int(path, "TFIELDS", "the column count")? as usize;
    let mut names = Vec::with_capacity(fields);
    let mut layout = Vec::with_capacity(fields);
    let mut offset = 0;
    for i in 1..=fields {
        let form = h
            .string(&format!("TFORM{i}"))
            .ok_or_else(|| InteropError::missing(path, format!("TFORM{i}"), "column layout"))?;
        let digits: String = form.chars().take_while(|c| c.is_ascii_digit()).collect();
        let repeat: usize = if digits.is_empty() {
            1
        } else {
            digits.parse().unwrap_or(0)
        };
        let code = form[digits.len()..].chars().next().unwrap_or(' ');
        let (width, numeric) = match code {
            'X' => (repeat.div_ceil(8), false),
            c => {
                let (w, n) = form_width(c).ok_or_else(|| {
                    InteropError::input(
                        path,
                        format!("TFORM{i} = '{form}' is not a FITS binary-table type"),
                    )
                })?;
                (w * repeat, n && repeat == 1)
            }
        };
        names.push(h.string(&format!("TTYPE{i}")).unwrap_or_default());
        layout.push((offset, code, numeric));
        offset += width;
    }
    if offset != row_len {
        return Err(InteropError::input(
            path,
            format!("the columns take {offset} bytes per row, NAXIS1 says {row_len}"),
        ));
    }
    let data = &bytes[hdu.data.clone()];
    let columns = layout
        .iter()
        .map(|&(off, code, numeric)| {
            numeric.then(|| {
                (0..rows)
                    .map(|r| decode(code, &data[r * row_len + off..]))
                    .collect()
            })
        })
        .collect();
    Ok(BinTable {
        names,
        columns,
        rows,
    })
}

/// A header card's value as FITS writes it.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Int(i64),
    Float(f64),
    Text(String),
    Bool(bool),
}

/// One 80-character card `KEY = value / comment`. Floats carry 17 significant digits with an
/// `E` exponent, enough to read back every double.
pub fn card(key: &str, value: &Value, comment: &str) -> String {
    let v = match value {
        Value::Int(i) => format!("{i:>20}"),
        Value::Float(x) => format!("{:>20}", format!("{x:.16E}")),
        Value::Bool(b) => format!("{:>20}", if *b { "T" } else { "F" }),
        Value::Text(t) => format!("{:<20}", format!("'{:<8}'", t.replace('\'', "''"))),
    };
    let text = if comment.is_empty() {
        format!("{key:<8}= {v}")
    } else {
        format!("{key:<8}= {v} / {comment}")
    };
    format!("{text:<80.80}")
}

/// A data-less primary header of `cards` (already formatted), padded to whole blocks.
pub fn header_bytes(cards: &[String]) -> Vec<u8> {
    let mut text = String::new();
    for c in cards {
        text.push_str(c);
    }
    text.push_str(&format!("{:<80}", "END"));
    let mut out = text.into_bytes();
    out.resize(out.len().div_ceil(BLOCK) * BLOCK, b' ');
    out
}
