//! Observations already in memory as columns (docs/spec.md §8.1's names: a DataFrame, an
//! Arrow table, numpy arrays handed over by the Python package), checked row by row with the
//! same validation as the file readers. Row `i` is reported as line `i + 2`, as in an Arrow
//! file (the header would be line 1), and each column by its 1-based position.

use std::path::Path;

use navcal_models::frames::Detector;
use navcal_models::Observation;

use crate::error::{FileError, FileErrorKind};
use crate::observations::row::ObsRow;
use crate::observations::skipped::{BadRows, SkippedRows};
use crate::observations::validate::{
    validating_scan, PassTotals, Reappearance, Rejection, RowField, RowValidator, Tracking,
};

/// One column: its 1-based position among the caller's columns, its name, its values.
#[derive(Clone, Copy, Debug)]
pub struct Column<'a, T> {
    pub position: usize,
    pub name: &'a str,
    pub values: &'a [T],
}

/// The image column: unsigned, or signed (a negative id is a bad row).
#[derive(Clone, Copy, Debug)]
pub enum ImageIds<'a> {
    U64(Column<'a, u64>),
    I64(Column<'a, i64>),
}

/// The observation columns, borrowed (nothing is copied until the observations are built).
#[derive(Clone, Copy, Debug)]
pub struct ObservationColumns<'a> {
    pub image: ImageIds<'a>,
    /// `q0..q3, s, l, ra_deg, dec_deg`, in that order.
    pub required: [Column<'a, f64>; 8],
    /// `vx_kms, vy_kms, vz_kms`, when given.
    pub velocity: Option<[Column<'a, f64>; 3]>,
    /// `t` (s) and `temp_c` (°C), when given: carried like a file's (a non-finite value is
    /// absent), what a parameter's dependence is evaluated at (docs/spec.md §15).
    pub t: Option<Column<'a, f64>>,
    pub temp_c: Option<Column<'a, f64>>,
    /// `sigma_s, sigma_l` (px), when given: each row's centroid σ, carried as a file's (a row
    /// has one only when both are finite), what `--centroid-sigma-from-file` weights by.
    pub sigma: Option<[Column<'a, f64>; 2]>,
}

/// What reading the columns found.
#[derive(Clone, Debug, Default)]
pub struct ColumnStats {
    pub rows: u64,
    pub images: u64,
    pub first_reappearance: Option<Reappearance>,
    pub skipped: SkippedRows,
}

impl ObservationColumns<'_> {
    /// Number of rows, or an error naming the first column whose length differs.
    pub fn len(&self, origin: &Path) -> Result<usize, FileError> {
        let (n, name) = match self.image {
            ImageIds::U64(c) => (c.values.len(), c.name),
            ImageIds::I64(c) => (c.values.len(), c.name),
        };
        let others = self
            .required
            .iter()
            .chain(self.velocity.iter().flatten())
            .chain(self.t.iter())
            .chain(self.temp_c.iter())
            .chain(self.sigma.iter().flatten());
        for c in others {
            if c.values.len() != n {
                return Err(FileError::new(
                    origin,
                    FileErrorKind::Invalid(format!(
                        "column `{}` has {} values, column `{name}` {n}",
                        c.name,
                        c.values.len()
                    )),
                ));
            }
        }
        Ok(n)
    }

    /// Validates every row (docs/spec.md §8) and builds its observation; `origin` names the
    /// data in errors. Bad rows stop the read or are skipped and listed, by `policy`.
    pub fn read(
        &self,
        origin: &Path,
        detector: Detector,
        policy: BadRows,
    ) -> Result<(Vec<Observation>, ColumnStats), FileError> {
        self.read_numbered(origin, detector, policy, 0)
    }

    /// [`Self::read`] of columns that are a part of larger data starting at its row
    /// `first_row` (a partition of a Spark DataFrame): rows, and the lines errors and labels
    /// name, count from there.
    pub fn read_numbered(
        &self,
        origin: &Path,
        detector: Detector,
        policy: BadRows,
        first_row: u64,
    ) -> Result<(Vec<Observation>, ColumnStats), FileError> {
        let n = self.len(origin)?;
        if n == 0 {
            return Err(FileError::new(origin, FileErrorKind::NoRows));
        }
        // Fixed-memory image tracking first, exact tracking only when the ids do not increase.
        let (totals, out, _) = validating_scan(|tracking| {
            self.read_pass(origin, detector, policy, first_row, tracking)
        })?;
        if totals.rows == 0 {
            return Err(FileError::new(origin, FileErrorKind::NoRows));
        }
        Ok((
            out,
            ColumnStats {
                rows: totals.rows,
                images: totals.images,
                first_reappearance: totals.first_reappearance,
                skipped: totals.skipped,
            },
        ))
    }

    /// One validating pass over every row under `tracking` (stopped, `unordered`, at the
    /// first row of an earlier image under [`Tracking::Increasing`]).
    fn read_pass(
        &self,
        origin: &Path,
        detector: Detector,
        policy: BadRows,
        first_row: u64,
        tracking: Tracking,
    ) -> Result<(PassTotals, Vec<Observation>), FileError> {
        let n = self.len(origin)?;
        let mut validator = RowValidator::new(detector, tracking);
        let mut skipped = SkippedRows::default();
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let line = first_row + i as u64 + 2;
            let row = match self.row(origin, i, line) {
                Ok(row) => row,
                Err(e) => {
                    skipped.take(policy, e)?;
                    continue;
                }
            };
            match validator.check(&row, line) {
                Ok(obs) => out.push(obs),
                Err(Rejection::Unordered) => {
                    let totals = PassTotals {
                        unordered: true,
                        ..validator.finish()
                    };
                    return Ok((totals, out));
                }
                Err(Rejection::Row(kind, field)) => {
                    let c = match field {
                        RowField::Q(k) => self.required[k],
                        RowField::S => self.required[4],
                        RowField::L => self.required[5],
                        RowField::Dec => self.required[7],
                    };
                    let e = FileError::new(origin, kind)
                        .at_line(line)
                        .at_column(c.position, c.name);
                    skipped.take(policy, e)?;
                }
            }
        }
        Ok((
            PassTotals {
                skipped,
                ..validator.finish()
            },
            out,
        ))
    }

    /// Row `i` (at `line`): a negative image id or a required or velocity value that is not
    /// finite is the error naming its column.
    fn row(&self, origin: &Path, i: usize, line: u64) -> Result<ObsRow, FileError> {
        let at = |kind, position: usize, name: &str| {
            FileError::new(origin, kind)
                .at_line(line)
                .at_column(position, name)
        };
        let image = match self.image {
            ImageIds::U64(c) => c.values[i],
            ImageIds::I64(c) => u64::try_from(c.values[i]).map_err(|_| {
                at(
                    FileErrorKind::NotAnInteger(c.values[i].to_string()),
                    c.position,
                    c.name,
                )
            })?,
        };
        for c in self.required.iter().chain(self.velocity.iter().flatten()) {
            let x = c.values[i];
            if !x.is_finite() {
                return Err(at(
                    FileErrorKind::NotFinite(x.to_string()),
                    c.position,
                    c.name,
                ));
            }
        }
        let r = |k: usize| self.required[k].values[i];
        Ok(ObsRow {
            image,
            q: [r(0), r(1), r(2), r(3)],
            s: r(4),
            l: r(5),
            ra_deg: r(6),
            dec_deg: r(7),
            velocity_kms: self
                .velocity
                .map(|v| [v[0].values[i], v[1].values[i], v[2].values[i]]),
            star_id: None,
            mag: None,
            centroid_sigma_px: self
                .sigma
                .map(|c| [c[0].values[i], c[1].values[i]])
                .filter(|v| v.iter().all(|x| x.is_finite())),
            t: carried(self.t, i),
            temp_c: carried(self.temp_c, i),
        })
    }
}

/// Row `i` of a carried column: absent when not finite.
fn carried(c: Option<Column<'_, f64>>, i: usize) -> Option<f64> {
    c.map(|c| c.values[i]).filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    const DET: Detector = Detector {
        width: 512,
        height: 512,
        pixel_pitch_mm: 0.021,
    };

    fn col<'a>(position: usize, name: &'a str, values: &'a [f64]) -> Column<'a, f64> {
        Column {
            position,
            name,
            values,
        }
    }

    /// Two good rows read back as observations; a centroid off the detector is an error at
    /// line 3 (second row), column `s` (position 6), or a skipped row under the skip policy.
    #[test]
    fn rows_are_validated_with_line_and_column() {
        let one = [1.0, 1.0];
        let zero = [0.0, 0.0];
        let s = [100.0, 600.0];
        let l = [200.0, 200.0];
        let ra = [10.0, 11.0];
        let dec = [5.0, 6.0];
        let image = [7u64, 7];
        let cols = ObservationColumns {
            image: ImageIds::U64(Column {
                position: 1,
                name: "image",
                values: &image,
            }),
            required: [
                col(2, "q0", &one),
                col(3, "q1", &zero),
                col(4, "q2", &zero),
                col(5, "q3", &zero),
                col(6, "s", &s),
                col(7, "l", &l),
                col(8, "ra_deg", &ra),
                col(9, "dec_deg", &dec),
            ],
            velocity: None,
            t: Some(col(10, "t", &ra)),
            temp_c: None,
            sigma: None,
        };
        let origin = Path::new("<dict>");
        let e = cols.read(origin, DET, BadRows::Fail).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert_eq!(e.column, Some(6));
        assert!(
            e.to_string()
                .starts_with("<dict>:3:6 (column `s`): centroid"),
            "{e}"
        );
        let (obs, stats) = cols.read(origin, DET, BadRows::Skip).unwrap();
        assert_eq!(obs.len(), 1);
        assert_eq!((stats.rows, stats.images, stats.skipped.count), (1, 1, 1));
        assert_eq!(obs[0].line, 2);
        assert_eq!((obs[0].t, obs[0].temp_c), (Some(10.0), None));
        assert!((obs[0].s - 100.0).abs() < 1e-15);
    }

    /// `sigma_s, sigma_l` are carried per row as a file's are: a row has its σ only when
    /// both are finite; a column of another length is an error naming it.
    #[test]
    fn row_sigmas_are_carried_when_both_are_finite() {
        let one = [1.0, 1.0];
        let zero = [0.0, 0.0];
        let s = [100.0, 110.0];
        let l = [200.0, 200.0];
        let ra = [10.0, 11.0];
        let dec = [5.0, 6.0];
        let image = [7u64, 7];
        let ss = [0.25, f64::NAN];
        let sl = [0.5, 0.3];
        let mut cols = ObservationColumns {
            image: ImageIds::U64(Column {
                position: 1,
                name: "image",
                values: &image,
            }),
            required: [
                col(2, "q0", &one),
                col(3, "q1", &zero),
                col(4, "q2", &zero),
                col(5, "q3", &zero),
                col(6, "s", &s),
                col(7, "l", &l),
                col(8, "ra_deg", &ra),
                col(9, "dec_deg", &dec),
            ],
            velocity: None,
            t: None,
            temp_c: None,
            sigma: Some([col(10, "sigma_s", &ss), col(11, "sigma_l", &sl)]),
        };
        let origin = Path::new("<dict>");
        let (obs, _) = cols.read(origin, DET, BadRows::Fail).unwrap();
        assert_eq!(obs[0].centroid_sigma_px, Some([0.25, 0.5]));
        assert_eq!(obs[1].centroid_sigma_px, None);
        let short = [0.1];
        cols.sigma = Some([col(10, "sigma_s", &ss), col(11, "sigma_l", &short)]);
        let e = cols.read(origin, DET, BadRows::Fail).unwrap_err();
        assert!(
            e.to_string().contains("column `sigma_l` has 1 values"),
            "{e}"
        );
    }
}
