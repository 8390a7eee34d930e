//! What a reader does with a bad observation row (docs/spec.md §8.4, §9 `--skip-bad-rows`):
//! by default the first bad row is the error; when skipping, every bad row is passed over
//! and counted, and the first [`LISTED_SKIPPED_ROWS`] are kept with their line, column and
//! reason, for stderr and the calibration JSON. A long file with a few broken rows then
//! still calibrates, and nothing is dropped without being said.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::FileError;

/// Skipped rows kept with their reason; the rest are only counted.
pub const LISTED_SKIPPED_ROWS: usize = 100;

/// The policy for a row that fails a docs/spec.md §8 check.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BadRows {
    /// The first bad row is an error naming its file, line and column.
    #[default]
    Fail,
    /// Every bad row is skipped and recorded.
    Skip,
}

/// One skipped row: where and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkippedRow {
    /// 1-based file line (row index + 2 in an Arrow file, as its errors count).
    pub line: u64,
    /// 1-based column, when one field is to blame (not for a wrong field count).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub column: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub column_name: Option<String>,
    pub reason: String,
}

impl SkippedRow {
    /// `obs.csv:12:6: column `s`: not a number: "abc"` (`FILE:LINE:COLUMN: reason`, the
    /// form editors and `grep -n` use; `FILE:LINE: reason` when no column is to blame).
    pub fn display_in(&self, path: &Path) -> String {
        let mut s = format!("{}:{}", path.display(), self.line);
        if let Some(c) = self.column {
            s.push_str(&format!(":{c}"));
        }
        s.push_str(": ");
        if let Some(n) = &self.column_name {
            s.push_str(&format!("column `{n}`: "));
        }
        s.push_str(&self.reason);
        s
    }
}

/// The rows one pass skipped: all counted, the first [`LISTED_SKIPPED_ROWS`] listed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SkippedRows {
    pub count: u64,
    pub listed: Vec<SkippedRow>,
}

impl SkippedRows {
    /// Applies `policy` to the row error `e`: returned under [`BadRows::Fail`], recorded
    /// under [`BadRows::Skip`].
    pub(crate) fn take(&mut self, policy: BadRows, e: FileError) -> Result<(), FileError> {
        match policy {
            BadRows::Fail => Err(e),
            BadRows::Skip => {
                self.count += 1;
                if self.listed.len() < LISTED_SKIPPED_ROWS {
                    self.listed.push(SkippedRow {
                        line: e.line.unwrap_or(0),
                        column: e.column,
                        column_name: e.column_name,
                        reason: e.kind.to_string(),
                    });
                }
                Ok(())
            }
        }
    }

    /// One line per listed row, then `… and N more` for the rows only counted.
    pub fn report_lines(&self, path: &Path) -> Vec<String> {
        let mut lines: Vec<String> = self.listed.iter().map(|r| r.display_in(path)).collect();
        let more = self.count - self.listed.len() as u64;
        if more > 0 {
            lines.push(format!("… and {more} more"));
        }
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::FileErrorKind;

    /// 150 bad rows: all counted, 100 listed, the listing ends with the rest's count; the
    /// strict policy returns the error itself.
    #[test]
    fn every_row_is_counted_and_the_listing_is_capped() {
        let path = Path::new("obs.csv");
        let mut skipped = SkippedRows::default();
        for line in 2..152 {
            let e = FileError::new(path, FileErrorKind::NotANumber("x".into()))
                .at_line(line)
                .at_column(6, "s");
            skipped.take(BadRows::Skip, e).unwrap();
        }
        let e = FileError::new(
            path,
            FileErrorKind::FieldCount {
                expected: 9,
                got: 8,
            },
        )
        .at_line(152);
        skipped.take(BadRows::Skip, e).unwrap();
        assert_eq!(skipped.count, 151);
        assert_eq!(skipped.listed.len(), LISTED_SKIPPED_ROWS);
        let lines = skipped.report_lines(path);
        assert_eq!(lines.len(), 101);
        assert_eq!(lines[0], "obs.csv:2:6: column `s`: not a number: \"x\"");
        assert_eq!(lines[100], "… and 51 more");

        let e = FileError::new(
            path,
            FileErrorKind::FieldCount {
                expected: 9,
                got: 8,
            },
        )
        .at_line(7);
        let row = {
            let mut one = SkippedRows::default();
            one.take(BadRows::Skip, e).unwrap();
            one.listed[0].display_in(path)
        };
        assert_eq!(
            row,
            "obs.csv:7: expected 9 fields (as in the header), found 8"
        );
        let e = FileError::new(path, FileErrorKind::NoRows).at_line(3);
        assert!(SkippedRows::default().take(BadRows::Fail, e).is_err());
    }
}
