//! Byte-level line reading and field parsing shared by the CSV readers (observations,
//! pixels/LOS, and navcal-images' stars and attitude files): one reusable buffer, CR/LF
//! handling, trimming, strict number parsing.

use std::io::{self, Read};

use memchr::memchr;

use crate::error::FileErrorKind;
pub use crate::limits::MAX_LINE;

const READ_BUFFER: usize = 1 << 20;

/// Reads a file line by line through one reusable buffer.
pub struct LineReader<R> {
    input: R,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    /// Number of the line last returned (1-based).
    pub line: u64,
    pub bytes: u64,
}

impl<R: Read> LineReader<R> {
    pub fn new(input: R) -> Self {
        Self {
            input,
            buf: vec![0; READ_BUFFER],
            start: 0,
            end: 0,
            eof: false,
            line: 0,
            bytes: 0,
        }
    }

    /// The next line (without `\n` or `\r\n`) as a range of [`LineReader::bytes_of`].
    pub fn next_line(&mut self) -> Result<Option<(usize, usize)>, FileErrorKind> {
        loop {
            if let Some(p) = memchr(b'\n', &self.buf[self.start..self.end]) {
                let a = self.start;
                self.start += p + 1;
                self.line += 1;
                return Ok(Some((a, strip_cr(&self.buf, a, a + p))));
            }
            if self.eof {
                if self.start < self.end {
                    let a = self.start;
                    self.start = self.end;
                    self.line += 1;
                    return Ok(Some((a, strip_cr(&self.buf, a, self.end))));
                }
                return Ok(None);
            }
            if self.start > 0 {
                self.buf.copy_within(self.start..self.end, 0);
                self.end -= self.start;
                self.start = 0;
            }
            if self.end == self.buf.len() {
                if self.buf.len() >= MAX_LINE {
                    return Err(FileErrorKind::LineTooLong);
                }
                let n = self.buf.len() * 2;
                self.buf.resize(n, 0);
            }
            match self.input.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(n) => {
                    self.end += n;
                    self.bytes += n as u64;
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(FileErrorKind::Io(e)),
            }
        }
    }

    pub fn bytes_of(&self, range: (usize, usize)) -> &[u8] {
        &self.buf[range.0..range.1]
    }
}

fn strip_cr(buf: &[u8], a: usize, b: usize) -> usize {
    if b > a && buf[b - 1] == b'\r' {
        b - 1
    } else {
        b
    }
}

#[inline]
pub fn trim(mut f: &[u8]) -> &[u8] {
    while let [first, rest @ ..] = f {
        if first.is_ascii_whitespace() {
            f = rest;
        } else {
            break;
        }
    }
    while let [rest @ .., last] = f {
        if last.is_ascii_whitespace() {
            f = rest;
        } else {
            break;
        }
    }
    f
}

pub fn is_blank(line: &[u8]) -> bool {
    line.iter().all(|b| b.is_ascii_whitespace())
}

/// Header names of a CSV line (a UTF-8 byte-order mark before the first is dropped).
pub fn header_names(line: &[u8]) -> Vec<String> {
    let line = line.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(line);
    line.split(|&b| b == b',')
        .map(|f| String::from_utf8_lossy(trim(f)).into_owned())
        .collect()
}

/// Number of fields of a CSV line.
pub fn field_count(line: &[u8]) -> usize {
    memchr::memchr_iter(b',', line).count() + 1
}

/// Parse a float field; errors carry no location (the caller adds it).
#[inline]
pub fn parse_f64(field: &[u8]) -> Result<f64, FileErrorKind> {
    let f = trim(field);
    match fast_float2::parse::<f64, _>(f) {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(FileErrorKind::NotFinite(lossy(f))),
        Err(_) => Err(FileErrorKind::NotANumber(lossy(f))),
    }
}

#[inline]
pub fn parse_u64(field: &[u8]) -> Result<u64, FileErrorKind> {
    let f = trim(field);
    let digits = f.strip_prefix(b"+").unwrap_or(f);
    if digits.is_empty() || digits.len() > 20 {
        return Err(FileErrorKind::NotAnInteger(lossy(f)));
    }
    let mut v: u64 = 0;
    for &b in digits {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            return Err(FileErrorKind::NotAnInteger(lossy(f)));
        }
        v = v
            .checked_mul(10)
            .and_then(|v| v.checked_add(d as u64))
            .ok_or_else(|| FileErrorKind::NotAnInteger(lossy(f)))?;
    }
    Ok(v)
}

fn lossy(f: &[u8]) -> String {
    String::from_utf8_lossy(f).into_owned()
}
