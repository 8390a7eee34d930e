//! Fixed-width ("byte-by-byte", CDS ReadMe) record fields: 1-based inclusive byte ranges,
//! as the ReadMe files of Tycho-2 (I/259) and Hipparcos (I/311) number them.

use std::io::BufRead;
use std::path::Path;

use super::CatalogError;

/// One record of a fixed-width text file, with what an error needs to point at it.
pub(crate) struct FixedRecord<'a> {
    pub path: &'a Path,
    pub line: usize,
    pub bytes: &'a [u8],
}

impl FixedRecord<'_> {
    pub fn error(&self, column: usize, field: &str, message: impl Into<String>) -> CatalogError {
        CatalogError::Text {
            path: self.path.to_path_buf(),
            line: self.line,
            column,
            field: field.to_string(),
            message: message.into(),
        }
    }

    /// The text of bytes `first..=last` (1-based), trimmed.
    pub fn text(&self, first: usize, last: usize, label: &str) -> Result<&str, CatalogError> {
        let field = || format!("{label}, bytes {first}-{last}");
        if self.bytes.len() < last {
            return Err(self.error(
                first,
                &field(),
                format!("record ends at byte {}", self.bytes.len()),
            ));
        }
        let raw = &self.bytes[first - 1..last];
        std::str::from_utf8(raw)
            .map(str::trim)
            .map_err(|_| self.error(first, &field(), "not ASCII text"))
    }

    /// A number in bytes `first..=last`, `None` when the field is blank.
    pub fn optional_f64(
        &self,
        first: usize,
        last: usize,
        label: &str,
    ) -> Result<Option<f64>, CatalogError> {
        let text = self.text(first, last, label)?;
        if text.is_empty() {
            return Ok(None);
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            Ok(_) => Err(self.error(
                first,
                &format!("{label}, bytes {first}-{last}"),
                format!("'{text}' is not a finite number"),
            )),
            Err(_) => Err(self.error(
                first,
                &format!("{label}, bytes {first}-{last}"),
                format!("'{text}' is not a number"),
            )),
        }
    }

    /// A required number in bytes `first..=last`.
    pub fn f64(&self, first: usize, last: usize, label: &str) -> Result<f64, CatalogError> {
        self.optional_f64(first, last, label)?.ok_or_else(|| {
            self.error(
                first,
                &format!("{label}, bytes {first}-{last}"),
                "field is blank",
            )
        })
    }

    /// A required non-negative integer in bytes `first..=last`.
    pub fn u64(&self, first: usize, last: usize, label: &str) -> Result<u64, CatalogError> {
        let text = self.text(first, last, label)?;
        text.parse::<u64>().map_err(|_| {
            self.error(
                first,
                &format!("{label}, bytes {first}-{last}"),
                format!("'{text}' is not a non-negative integer"),
            )
        })
    }

    /// Checks that byte `column` (1-based) is `expected` (a field separator).
    pub fn separator(&self, column: usize, expected: u8) -> Result<(), CatalogError> {
        match self.bytes.get(column - 1) {
            Some(&b) if b == expected => Ok(()),
            Some(&b) => Err(self.error(
                column,
                "field separator",
                format!(
                    "expected '{}', found '{}'",
                    expected as char,
                    (b as char).escape_default()
                ),
            )),
            None => Err(self.error(
                column,
                "field separator",
                format!("record ends at byte {}", self.bytes.len()),
            )),
        }
    }
}

/// Calls `each` with every non-empty line of `reader` (line terminator removed) and its
/// 1-based line number. Lines need not be UTF-8: fields are checked one by one.
pub(crate) fn for_each_line(
    reader: &mut dyn BufRead,
    path: &Path,
    mut each: impl FnMut(usize, &[u8]) -> Result<(), CatalogError>,
) -> Result<(), CatalogError> {
    let mut buf = Vec::with_capacity(512);
    let mut line = 0usize;
    loop {
        buf.clear();
        let n = reader
            .read_until(b'\n', &mut buf)
            .map_err(|source| CatalogError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        if n == 0 {
            return Ok(());
        }
        line += 1;
        let mut bytes = buf.as_slice();
        if let Some(rest) = bytes.strip_suffix(b"\n") {
            bytes = rest;
        }
        if let Some(rest) = bytes.strip_suffix(b"\r") {
            bytes = rest;
        }
        if bytes.is_empty() {
            continue;
        }
        each(line, bytes)?;
    }
}
