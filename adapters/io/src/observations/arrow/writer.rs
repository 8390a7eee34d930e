//! The Arrow IPC / Parquet observation writer and the CSV conversion (docs/spec.md §8.2).

use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, RecordBatch, UInt64Array};
use arrow_ipc::writer::FileWriter;
use arrow_schema::{DataType, Field, Schema};
use navcal_models::frames::Detector;

use crate::atomic::AtomicFile;
use crate::error::{FileError, FileErrorKind};
use crate::observations::csv::{ObservationFile, REQUIRED_COLUMNS, VELOCITY_COLUMNS};
use crate::observations::row::ObsRow;
use crate::observations::skipped::{BadRows, SkippedRows};
use crate::observations::writer::OutputColumns;

use super::*;

/// The schema of a file with `columns`.
pub fn schema(columns: OutputColumns) -> Schema {
    let mut fields = vec![Field::new("image", DataType::UInt64, false)];
    for name in &REQUIRED_COLUMNS[1..] {
        fields.push(Field::new(*name, DataType::Float64, false));
    }
    if columns.velocity {
        for name in VELOCITY_COLUMNS {
            fields.push(Field::new(name, DataType::Float64, false));
        }
    }
    if columns.star_id {
        fields.push(Field::new("star_id", DataType::UInt64, true));
    }
    if columns.mag {
        fields.push(Field::new("mag", DataType::Float64, true));
    }
    if columns.centroid_sigma {
        for name in SIGMA_COLUMNS {
            fields.push(Field::new(name, DataType::Float64, true));
        }
    }
    for (on, name) in [(columns.t, "t"), (columns.temp_c, "temp_c")] {
        if on {
            fields.push(Field::new(name, DataType::Float64, true));
        }
    }
    Schema::new(fields)
}

// ---------------------------------------------------------------------------------------
// The writer.

/// Where the record batches go: an Arrow IPC file, or a Parquet file (Snappy).
enum Sink {
    Ipc(FileWriter<BufWriter<AtomicFile>>),
    Parquet(parquet::arrow::ArrowWriter<BufWriter<AtomicFile>>),
}

/// The format [`ArrowObservationWriter`] writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BatchFormat {
    ArrowIpc,
    Parquet,
}

/// Streams rows into an Arrow IPC (or Parquet) file, one record batch per
/// [`DEFAULT_BATCH_ROWS`].
pub struct ArrowObservationWriter {
    writer: Sink,
    path: PathBuf,
    schema: Arc<Schema>,
    columns: OutputColumns,
    batch_rows: usize,
    image: Vec<u64>,
    /// q0..q3, s, l, ra_deg, dec_deg, then vx, vy, vz when present.
    floats: Vec<Vec<f64>>,
    star_id: Vec<Option<u64>>,
    mag: Vec<Option<f64>>,
    /// `sigma_s`, `sigma_l`.
    sigma: [Vec<Option<f64>>; 2],
    /// `t`, `temp_c`.
    t_temp: [Vec<Option<f64>>; 2],
    rows: u64,
}

impl ArrowObservationWriter {
    pub fn create(path: impl AsRef<Path>, columns: OutputColumns) -> Result<Self, FileError> {
        Self::create_as(path, columns, BatchFormat::ArrowIpc)
    }

    /// A writer of `format`.
    pub fn create_as(
        path: impl AsRef<Path>,
        columns: OutputColumns,
        format: BatchFormat,
    ) -> Result<Self, FileError> {
        let path = path.as_ref().to_path_buf();
        let file = AtomicFile::create(&path)
            .map_err(|e| FileError::new(&path, FileErrorKind::Write(e)))?;
        let schema = Arc::new(schema(columns));
        let out = BufWriter::with_capacity(1 << 20, file);
        let writer = match format {
            BatchFormat::ArrowIpc => Sink::Ipc(
                FileWriter::try_new(out, &schema)
                    .map_err(|e| invalid(&path, format!("cannot start an Arrow file: {e}")))?,
            ),
            BatchFormat::Parquet => {
                // Row groups of 64 Ki rows and no dictionaries: a reader holds one row
                // group's column chunks and each column's dictionary page at a time, so the
                // default (one group of up to 1 Mi rows, a dictionary of up to 1 MB per column)
                // made a calibration's memory grow with the file up to a million rows; random
                // doubles gain nothing from a dictionary anyway (issue 24).
                let props = parquet::file::properties::WriterProperties::builder()
                    .set_compression(parquet::basic::Compression::SNAPPY)
                    .set_dictionary_enabled(false)
                    .set_max_row_group_size(1 << 16)
                    .build();
                Sink::Parquet(
                    parquet::arrow::ArrowWriter::try_new(out, schema.clone(), Some(props))
                        .map_err(|e| invalid(&path, format!("cannot start a Parquet file: {e}")))?,
                )
            }
        };
        let nf = 8 + if columns.velocity { 3 } else { 0 };
        Ok(Self {
            writer,
            path,
            schema,
            columns,
            batch_rows: DEFAULT_BATCH_ROWS,
            image: Vec::new(),
            floats: vec![Vec::new(); nf],
            star_id: Vec::new(),
            mag: Vec::new(),
            sigma: [Vec::new(), Vec::new()],
            t_temp: [Vec::new(), Vec::new()],
            rows: 0,
        })
    }

    /// Rows per record batch (at least 1).
    pub fn with_batch_rows(mut self, rows: usize) -> Self {
        self.batch_rows = rows.max(1);
        self
    }

    /// Appends one row (the same checks as the CSV writer: finite values, velocity
    /// present exactly when the file has the columns).
    pub fn write_row(&mut self, row: &ObsRow) -> Result<(), FileError> {
        let at = |msg: String| invalid(&self.path, msg).at_line(self.rows + 2);
        let mut values = [
            row.q[0],
            row.q[1],
            row.q[2],
            row.q[3],
            row.s,
            row.l,
            row.ra_deg,
            row.dec_deg,
            0.0,
            0.0,
            0.0,
        ];
        let n = match (self.columns.velocity, row.velocity_kms) {
            (true, Some(v)) => {
                values[8..].copy_from_slice(&v);
                11
            }
            (false, None) => 8,
            (true, None) => {
                return Err(at(format!(
                    "image {}: row has no velocity but the file has velocity columns",
                    row.image
                )))
            }
            (false, Some(_)) => {
                return Err(at(format!(
                    "image {}: row has a velocity but the file has no velocity columns",
                    row.image
                )))
            }
        };
        let names = REQUIRED_COLUMNS[1..].iter().chain(VELOCITY_COLUMNS.iter());
        if let Some((name, x)) = names.zip(&values[..n]).find(|(_, x)| !x.is_finite()) {
            return Err(at(format!("column `{name}` is not finite ({x})")));
        }
        self.image.push(row.image);
        for (col, x) in self.floats.iter_mut().zip(&values[..n]) {
            col.push(*x);
        }
        if self.columns.star_id {
            self.star_id.push(row.star_id);
        }
        if self.columns.mag {
            self.mag.push(row.mag.filter(|m| m.is_finite()));
        }
        if self.columns.centroid_sigma {
            for (k, col) in self.sigma.iter_mut().enumerate() {
                col.push(
                    row.centroid_sigma_px
                        .map(|sg| sg[k])
                        .filter(|v| v.is_finite()),
                );
            }
        }
        let on = [self.columns.t, self.columns.temp_c];
        for ((col, on), v) in self.t_temp.iter_mut().zip(on).zip([row.t, row.temp_c]) {
            if on {
                col.push(v.filter(|v| v.is_finite()));
            }
        }
        self.rows += 1;
        if self.image.len() >= self.batch_rows {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), FileError> {
        if self.image.is_empty() {
            return Ok(());
        }
        let mut arrays: Vec<ArrayRef> =
            vec![Arc::new(UInt64Array::from(std::mem::take(&mut self.image)))];
        for col in &mut self.floats {
            arrays.push(Arc::new(Float64Array::from(std::mem::take(col))));
        }
        if self.columns.star_id {
            arrays.push(Arc::new(UInt64Array::from(std::mem::take(
                &mut self.star_id,
            ))));
        }
        if self.columns.mag {
            arrays.push(Arc::new(Float64Array::from(std::mem::take(&mut self.mag))));
        }
        if self.columns.centroid_sigma {
            for col in &mut self.sigma {
                arrays.push(Arc::new(Float64Array::from(std::mem::take(col))));
            }
        }
        let on = [self.columns.t, self.columns.temp_c];
        for (col, on) in self.t_temp.iter_mut().zip(on) {
            if on {
                arrays.push(Arc::new(Float64Array::from(std::mem::take(col))));
            }
        }
        let batch = RecordBatch::try_new(self.schema.clone(), arrays)
            .map_err(|e| invalid(&self.path, format!("cannot build a record batch: {e}")))?;
        match &mut self.writer {
            Sink::Ipc(w) => w.write(&batch).map_err(|e| e.to_string()),
            Sink::Parquet(w) => w.write(&batch).map_err(|e| e.to_string()),
        }
        .map_err(|e| invalid(&self.path, format!("cannot write: {e}")))
    }

    /// Writes the last batch and the footer; returns the rows written.
    pub fn finish(mut self) -> Result<u64, FileError> {
        self.flush()?;
        let fail = |e: String| invalid(&self.path, format!("cannot finish the file: {e}"));
        let inner = match self.writer {
            Sink::Ipc(mut w) => {
                w.finish().map_err(|e| fail(e.to_string()))?;
                w.into_inner().map_err(|e| fail(e.to_string()))?
            }
            Sink::Parquet(w) => w.into_inner().map_err(|e| fail(e.to_string()))?,
        };
        inner
            .into_inner()
            .map_err(|e| FileError::new(&self.path, FileErrorKind::Write(e.into_error())))?
            .commit()
            .map_err(|e| FileError::new(&self.path, FileErrorKind::Write(e)))?;
        Ok(self.rows)
    }
}

/// Writes `rows` to an Arrow file with the columns they need.
pub fn write_observations(path: impl AsRef<Path>, rows: &[ObsRow]) -> Result<u64, FileError> {
    let mut w = ArrowObservationWriter::create(path, OutputColumns::for_rows(rows))?;
    for r in rows {
        w.write_row(r)?;
    }
    w.finish()
}

/// Converts an observation CSV to an Arrow file, streaming (constant memory). Every row is
/// validated as `calibrate` validates it, centroids against `detector`. Returns the rows.
pub fn convert_csv(
    csv: impl AsRef<Path>,
    arrow: impl AsRef<Path>,
    detector: Detector,
) -> Result<u64, FileError> {
    convert_csv_with(csv, arrow, detector, BadRows::Fail).map(|(rows, _)| rows)
}

/// [`convert_csv`] with a bad-row policy: under [`BadRows::Skip`] the bad rows are left out
/// of the Arrow file and returned with the rows written.
pub fn convert_csv_with(
    csv: impl AsRef<Path>,
    arrow: impl AsRef<Path>,
    detector: Detector,
    bad_rows: BadRows,
) -> Result<(u64, SkippedRows), FileError> {
    convert_csv_to(csv, arrow, detector, bad_rows, BatchFormat::ArrowIpc)
}

/// [`convert_csv_with`] into a file of `format` (Arrow IPC or Parquet).
pub fn convert_csv_to(
    csv: impl AsRef<Path>,
    arrow: impl AsRef<Path>,
    detector: Detector,
    bad_rows: BadRows,
    format: BatchFormat,
) -> Result<(u64, SkippedRows), FileError> {
    let csv = csv.as_ref();
    let file = ObservationFile::open(csv, detector)?.with_bad_rows(bad_rows);
    let columns = OutputColumns {
        velocity: file.has_velocity(),
        star_id: file_has_column(csv, "star_id")?,
        mag: file_has_column(csv, "mag")?,
        centroid_sigma: file_has_column(csv, SIGMA_COLUMNS[0])?
            && file_has_column(csv, SIGMA_COLUMNS[1])?,
        t: file_has_column(csv, "t")?,
        temp_c: file_has_column(csv, "temp_c")?,
    };
    let mut w = ArrowObservationWriter::create_as(arrow, columns, format)?;
    let skipped = file.try_for_each_row(&mut |row, _| w.write_row(row))?;
    Ok((w.finish()?, skipped))
}

fn file_has_column(csv: &Path, name: &str) -> Result<bool, FileError> {
    let mut head = Vec::new();
    File::open(csv)
        .and_then(|f| f.take(1 << 20).read_to_end(&mut head))
        .map_err(|e| FileError::io(csv, e))?;
    let first = head.split(|&b| b == b'\n').next().unwrap_or(&[]);
    Ok(first
        .split(|&b| b == b',')
        .any(|f| String::from_utf8_lossy(f).trim() == name))
}
