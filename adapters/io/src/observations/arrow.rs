//! The binary observation format (docs/spec.md §8.2): an Apache Arrow IPC file with the columns of
//! docs/spec.md §8's CSV — `image` (UInt64), `q0..q3, s, l, ra_deg, dec_deg` (Float64), optionally
//! `vx_kms, vy_kms, vz_kms` (Float64, all three or none) and the carried `star_id` (UInt64),
//! `mag` and `sigma_s, sigma_l` (Float64, the centroid σ: a row has one when both are
//! non-null), which may be null. Other columns are ignored.
//!
//! [`ArrowObservationFile`] streams record batches on every pass (one batch in memory at a
//! time, docs/spec.md §5), or spills once to the scratch file of the CSV reader and applies exactly the CSV reader's checks, so a file converted from a
//! CSV gives the identical observations and the identical calibration. Rows have no lines;
//! row `r` (0-based, counting across batches) is reported as line `r + 2`, the line the same
//! row has in the CSV it was converted from, so errors and robust-loss flags name the same
//! row in both formats. Bad input (not Arrow, a truncated file, wrong column types, nulls or
//! non-finite values in a required column, any of docs/spec.md §8's row errors) is a [`FileError`]
//! naming the file — never a panic.
//!
//! A Parquet file (magic `PAR1`) with the same columns is read by the same reader: its
//! record batches come from the `parquet` crate's Arrow reader instead of the IPC reader and
//! go through the same conversion and checks, so every column the IPC format carries works in
//! Parquet too. Parquet has no unsigned types as Spark writes it, so `image` may also be
//! Int64 (a negative id is a bad row), in either format.
//!
//! [`ObservationInput`] opens every format by name or content (the magics `ARROW1`, `PAR1`),
//! which is how `calibrate` accepts them.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, Int64Array, RecordBatch, UInt64Array};
use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::FileWriter;
use arrow_schema::{ArrowError, SchemaRef};
use arrow_schema::{DataType, Field, Schema};
use navcal_estimator::{EstimationError, ObservationSource};
use navcal_models::frames::Detector;
use navcal_models::Observation;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};

use crate::atomic::AtomicFile;
use crate::error::{FileError, FileErrorKind};
use crate::observations::csv::{
    group_spill, ObservationFile, ScanStats, DEFAULT_CHUNK_ROWS, REQUIRED_COLUMNS, VELOCITY_COLUMNS,
};
use crate::observations::row::ObsRow;
use crate::observations::skipped::{BadRows, SkippedRows};
use crate::observations::spill::ObservationSpill;
use crate::observations::validate::{PassTotals, RowField, RowValidator};
use crate::observations::writer::OutputColumns;

/// Rows per record batch the writer emits.
pub const DEFAULT_BATCH_ROWS: usize = 16_384;

/// The carried centroid σ columns (docs/spec.md §8.1), in file order.
pub const SIGMA_COLUMNS: [&str; 2] = ["sigma_s", "sigma_l"];

/// The first bytes of an Arrow IPC file.
pub const ARROW_MAGIC: &[u8; 6] = b"ARROW1";

/// The first (and last) bytes of a Parquet file.
pub const PARQUET_MAGIC: &[u8; 4] = b"PAR1";

fn invalid(path: &Path, msg: impl Into<String>) -> FileError {
    FileError::new(path, FileErrorKind::Invalid(msg.into()))
}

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
                let props = parquet::file::properties::WriterProperties::builder()
                    .set_compression(parquet::basic::Compression::SNAPPY)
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

// ---------------------------------------------------------------------------------------
// The reader.

/// Column positions of a file's schema.
#[derive(Clone, Debug)]
struct ArrowLayout {
    names: Vec<String>,
    image: usize,
    /// q0..q3, s, l, ra_deg, dec_deg.
    required: [usize; 8],
    velocity: Option<[usize; 3]>,
    /// `t`, `temp_c` (docs/spec.md §15), when present: read by every conversion of a batch.
    t_temp: [Option<usize>; 2],
}

impl ArrowLayout {
    fn from_schema(path: &Path, schema: &Schema) -> Result<Self, FileError> {
        let names: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
        let col = |name: &str| names.iter().position(|n| n == name);
        let missing = crate::observations::csv::missing_columns(&names);
        if !missing.is_empty() {
            return Err(FileError::new(path, FileErrorKind::MissingColumns(missing)));
        }
        let typed = |name: &str, want: DataType| -> Result<usize, FileError> {
            let i = col(name).expect("checked above");
            let got = schema.field(i).data_type();
            if *got != want {
                return Err(invalid(
                    path,
                    format!("column `{name}` has Arrow type {got}, expected {want}"),
                )
                .at_column(i + 1, name));
            }
            Ok(i)
        };
        let mut required = [0; 8];
        for (slot, name) in required.iter_mut().zip(&REQUIRED_COLUMNS[1..]) {
            *slot = typed(name, DataType::Float64)?;
        }
        let nv = VELOCITY_COLUMNS.iter().filter(|c| col(c).is_some()).count();
        let velocity = if nv == 3 {
            Some([
                typed("vx_kms", DataType::Float64)?,
                typed("vy_kms", DataType::Float64)?,
                typed("vz_kms", DataType::Float64)?,
            ])
        } else {
            None
        };
        let image = col("image").expect("checked above");
        if !matches!(schema.field(image).data_type(), DataType::Int64) {
            typed("image", DataType::UInt64)?;
        }
        Ok(Self {
            image,
            required,
            velocity,
            t_temp: [col("t"), col("temp_c")],
            names,
        })
    }
}

/// A streaming, validating reader of one Arrow observation file.
#[derive(Clone, Debug)]
pub struct ArrowObservationFile {
    path: PathBuf,
    detector: Detector,
    chunk_rows: usize,
    layout: ArrowLayout,
    scanned: Option<ScanStats>,
    spill: Option<Arc<ObservationSpill>>,
    bad_rows: BadRows,
}

impl ArrowObservationFile {
    /// Opens `path` and checks its schema; centroids are checked against `detector`.
    pub fn open(path: impl AsRef<Path>, detector: Detector) -> Result<Self, FileError> {
        let path = path.as_ref().to_path_buf();
        let reader = open_reader(&path)?;
        let layout = ArrowLayout::from_schema(&path, &reader.schema())?;
        Ok(Self {
            path,
            detector,
            chunk_rows: DEFAULT_CHUNK_ROWS,
            layout,
            scanned: None,
            spill: None,
            bad_rows: BadRows::Fail,
        })
    }

    /// What to do with a bad row (docs/spec.md §8.4): fail (the default) or skip it.
    pub fn with_bad_rows(mut self, policy: BadRows) -> Self {
        self.bad_rows = policy;
        self.scanned = None;
        self.spill = None;
        self
    }

    /// As [`ObservationFile::group_by_image`].
    pub fn group_by_image(&mut self) -> Result<(), FileError> {
        let again = self.scanned.as_ref().and_then(|s| s.first_reappearance);
        self.spill = group_spill(&self.path, self.spill.as_deref(), again, self.layout.image)?
            .or(self.spill.take());
        Ok(())
    }

    /// Most observations per chunk handed to the solver (batches are cut to it).
    pub fn with_chunk_rows(mut self, rows: usize) -> Self {
        self.chunk_rows = rows.max(1);
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn has_velocity(&self) -> bool {
        self.layout.velocity.is_some()
    }

    /// Validates the whole file once and returns its statistics; later passes check that
    /// they see the same number of rows.
    pub fn scan(&mut self) -> Result<ScanStats, FileError> {
        self.scanned = None;
        self.spill = None;
        let totals = self.drive(&|e| e, &mut |_, _| Ok(()))?;
        self.finish_scan(totals)
    }

    /// [`ArrowObservationFile::scan`], spilling the validated observations once to a
    /// binary scratch file that later passes read (as
    /// [`ObservationFile::scan_and_spill`]): the per-row star directions and checks are
    /// then computed once rather than on every solver pass.
    pub fn scan_and_spill(&mut self, dir: Option<&Path>) -> Result<ScanStats, FileError> {
        self.scanned = None;
        self.spill = None;
        let mut spill = ObservationSpill::create(dir)?;
        let totals = self.drive(&|e| e, &mut |_, o| spill.push(&o))?;
        spill.finish()?;
        let stats = self.finish_scan(totals)?;
        self.spill = Some(Arc::new(spill));
        Ok(stats)
    }

    fn finish_scan(&mut self, totals: PassTotals) -> Result<ScanStats, FileError> {
        let PassTotals {
            rows,
            images,
            min_rows,
            max_rows,
            skipped,
            first_reappearance,
            ..
        } = totals;
        if rows == 0 {
            return Err(FileError::new(&self.path, FileErrorKind::NoRows));
        }
        let known = |n: &String| {
            REQUIRED_COLUMNS.contains(&n.as_str()) || VELOCITY_COLUMNS.contains(&n.as_str())
        };
        let stats = ScanStats {
            rows,
            images,
            min_rows_per_image: min_rows,
            max_rows_per_image: max_rows,
            mean_rows_per_image: rows as f64 / images.max(1) as f64,
            has_velocity: self.has_velocity(),
            columns: self.layout.names.clone(),
            ignored_columns: self
                .layout
                .names
                .iter()
                .filter(|n| !known(n))
                .cloned()
                .collect(),
            bytes: std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0),
            skipped,
            first_reappearance,
        };
        self.scanned = Some(stats.clone());
        Ok(stats)
    }

    /// Every observation in memory (tests, small files).
    pub fn read_all(&self) -> Result<Vec<Observation>, FileError> {
        let mut out = Vec::new();
        self.drive(&|e| e, &mut |_, o| {
            out.push(o);
            Ok(())
        })?;
        Ok(out)
    }

    /// Every row as stored (tests, tools).
    pub fn read_rows(&self) -> Result<Vec<ObsRow>, FileError> {
        let mut out = Vec::new();
        self.drive(&|e| e, &mut |r, _| {
            out.push(*r);
            Ok(())
        })?;
        Ok(out)
    }

    /// One pass in chunks of at most the chunk size.
    pub fn try_for_each_chunk<E>(
        &self,
        wrap: impl Fn(FileError) -> E,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), E>,
    ) -> Result<(), E> {
        if let Some(spill) = &self.spill {
            return spill.try_for_each_chunk(self.chunk_rows, &wrap, visit);
        }
        let n = self.chunk_rows;
        let mut chunk: Vec<Observation> = Vec::with_capacity(n);
        self.drive(&wrap, &mut |_, o| {
            chunk.push(o);
            if chunk.len() == n {
                visit(&chunk)?;
                chunk.clear();
            }
            Ok(())
        })?;
        if !chunk.is_empty() {
            visit(&chunk)?;
        }
        Ok(())
    }

    /// Read, validate, convert; returns the pass's counts.
    fn drive<E>(
        &self,
        wrap: &dyn Fn(FileError) -> E,
        on_row: &mut dyn FnMut(&ObsRow, Observation) -> Result<(), E>,
    ) -> Result<PassTotals, E> {
        let path = &self.path;
        let reader = open_reader(path).map_err(wrap)?;
        let layout = ArrowLayout::from_schema(path, &reader.schema()).map_err(wrap)?;
        if layout.names != self.layout.names {
            return Err(wrap(FileError::new(
                path,
                FileErrorKind::Changed("the schema differs".into()),
            )));
        }
        let mut validator = RowValidator::new(self.detector);
        let mut skipped = SkippedRows::default();
        let mut row_index = 0u64;
        let star_id_col = layout.names.iter().position(|n| n == "star_id");
        let mag_col = layout.names.iter().position(|n| n == "mag");
        let sigma_cols = SIGMA_COLUMNS.map(|c| layout.names.iter().position(|n| n == c));
        let mut reader = reader;
        while let Some(batch) = decode(|| reader.next()).unwrap_or_else(|| {
            Some(Err(arrow_schema::ArrowError::IpcError(
                "corrupt record batch".into(),
            )))
        }) {
            let batch = batch.map_err(|e| {
                wrap(invalid(
                    path,
                    format!("cannot read record batch after row {row_index}: {e}"),
                ))
            })?;
            let cols = BatchColumns::new(path, &layout, &batch, row_index, star_id_col, mag_col)
                .map_err(wrap)?
                .with_sigma(&batch, sigma_cols);
            for i in 0..batch.num_rows() {
                let line = row_index + 2;
                row_index += 1;
                let row = match cols.row(i, line) {
                    Ok(row) => row,
                    Err(e) => {
                        skipped.take(self.bad_rows, e).map_err(wrap)?;
                        continue;
                    }
                };
                match validator.check(&row, line) {
                    Ok(obs) => on_row(&row, obs)?,
                    Err((k, field)) => {
                        let c = match field {
                            RowField::Q(k) => layout.required[k],
                            RowField::S => layout.required[4],
                            RowField::L => layout.required[5],
                            RowField::Dec => layout.required[7],
                        };
                        let e = FileError::new(path, k)
                            .at_line(line)
                            .at_column(c + 1, layout.names[c].clone());
                        skipped.take(self.bad_rows, e).map_err(wrap)?;
                    }
                }
            }
        }
        let totals = validator.finish();
        if let Some(stats) = &self.scanned {
            if stats.rows != totals.rows {
                return Err(wrap(FileError::new(
                    path,
                    FileErrorKind::Changed(format!(
                        "{} rows now, {} when scanned",
                        totals.rows, stats.rows
                    )),
                )));
            }
        }
        Ok(PassTotals { skipped, ..totals })
    }
}

thread_local! {
    static DECODING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether this thread is inside the Arrow decoder, reading a file's bytes. arrow-ipc
/// panics on some corrupt files (a buffer offset past the end, an unknown type) instead of
/// returning an error; such a panic is caught and reported as a bad file, so a panic hook
/// should stay quiet while this is true.
pub fn decoding_file_bytes() -> bool {
    DECODING.with(|d| d.get())
}

/// Run one call into the decoder, turning its panic into `None`.
fn decode<T>(f: impl FnOnce() -> T) -> Option<T> {
    DECODING.with(|d| d.set(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    DECODING.with(|d| d.set(false));
    r.ok()
}

/// The record batches of an observation file: Arrow IPC, or Parquet.
enum Batches {
    Ipc(FileReader<BufReader<File>>),
    Parquet(ParquetRecordBatchReader),
}

impl Batches {
    fn schema(&self) -> SchemaRef {
        match self {
            Self::Ipc(r) => r.schema(),
            Self::Parquet(r) => arrow_array::RecordBatchReader::schema(r),
        }
    }

    fn next(&mut self) -> Option<Result<RecordBatch, ArrowError>> {
        match self {
            Self::Ipc(r) => r.next(),
            Self::Parquet(r) => r.next(),
        }
    }
}

fn open_reader(path: &Path) -> Result<Batches, FileError> {
    let file = File::open(path).map_err(|e| FileError::io(path, e))?;
    if is_parquet_file(path) {
        let built = decode(|| {
            ParquetRecordBatchReaderBuilder::try_new(file)
                .and_then(|b| b.with_batch_size(DEFAULT_BATCH_ROWS).build())
        });
        return match built {
            Some(Ok(r)) => Ok(Batches::Parquet(r)),
            Some(Err(e)) => Err(invalid(path, format!("not a valid Parquet file: {e}"))),
            None => Err(invalid(path, "not a valid Parquet file (corrupt metadata)")),
        };
    }
    match decode(|| FileReader::try_new(BufReader::with_capacity(1 << 20, file), None)) {
        Some(Ok(r)) => Ok(Batches::Ipc(r)),
        Some(Err(e)) => Err(invalid(path, format!("not a valid Arrow IPC file: {e}"))),
        None => Err(invalid(
            path,
            "not a valid Arrow IPC file (corrupt metadata)",
        )),
    }
}

/// The image column of a batch: UInt64 (navcal's files), or Int64 (Spark's, pandas').
#[derive(Clone, Copy)]
enum ImageArray<'b> {
    U64(&'b UInt64Array),
    I64(&'b Int64Array),
}

/// The typed columns of one batch.
struct BatchColumns<'b> {
    path: &'b Path,
    names: &'b [String],
    image: (ImageArray<'b>, usize),
    floats: Vec<(&'b Float64Array, usize)>,
    star_id: Option<&'b UInt64Array>,
    mag: Option<&'b Float64Array>,
    /// `sigma_s`, `sigma_l`, when the file has both as Float64.
    sigma: Option<[&'b Float64Array; 2]>,
    /// `t`, `temp_c` when present as Float64 (carried like σ: null or non-finite is absent).
    t_temp: [Option<&'b Float64Array>; 2],
    has_velocity: bool,
}

impl<'b> BatchColumns<'b> {
    fn new(
        path: &'b Path,
        layout: &'b ArrowLayout,
        batch: &'b RecordBatch,
        first_row: u64,
        star_id: Option<usize>,
        mag: Option<usize>,
    ) -> Result<Self, FileError> {
        let bad_type = |c: usize| {
            invalid(
                path,
                format!(
                    "record batch from row {first_row}: column has type {}",
                    batch.column(c).data_type()
                ),
            )
            .at_column(c + 1, layout.names[c].clone())
        };
        let f64_col = |c: usize| -> Result<(&'b Float64Array, usize), FileError> {
            let a = batch
                .column(c)
                .as_any()
                .downcast_ref::<Float64Array>()
                .ok_or_else(|| bad_type(c))?;
            Ok((a, c))
        };
        let column = batch.column(layout.image).as_any();
        let image = match column.downcast_ref::<UInt64Array>() {
            Some(a) => ImageArray::U64(a),
            None => ImageArray::I64(
                column
                    .downcast_ref::<Int64Array>()
                    .ok_or_else(|| bad_type(layout.image))?,
            ),
        };
        let mut floats = Vec::with_capacity(11);
        for &c in &layout.required {
            floats.push(f64_col(c)?);
        }
        if let Some(v) = layout.velocity {
            for c in v {
                floats.push(f64_col(c)?);
            }
        }
        Ok(Self {
            path,
            names: &layout.names,
            image: (image, layout.image),
            floats,
            star_id: star_id.and_then(|c| batch.column(c).as_any().downcast_ref::<UInt64Array>()),
            mag: mag.and_then(|c| batch.column(c).as_any().downcast_ref::<Float64Array>()),
            sigma: None,
            t_temp: layout
                .t_temp
                .map(|c| c.and_then(|c| batch.column(c).as_any().downcast_ref::<Float64Array>())),
            has_velocity: layout.velocity.is_some(),
        })
    }

    /// Carry the centroid σ from the columns at `cols` (a carried column of another type is
    /// ignored, as `star_id` and `mag` are).
    fn with_sigma(mut self, batch: &'b RecordBatch, cols: [Option<usize>; 2]) -> Self {
        let col = |c: Option<usize>| {
            c.and_then(|c| batch.column(c).as_any().downcast_ref::<Float64Array>())
        };
        self.sigma = col(cols[0]).zip(col(cols[1])).map(|(a, b)| [a, b]);
        self
    }

    fn err(&self, kind: FileErrorKind, line: u64, c: usize) -> FileError {
        FileError::new(self.path, kind)
            .at_line(line)
            .at_column(c + 1, self.names[c].clone())
    }

    #[inline]
    fn row(&self, i: usize, line: u64) -> Result<ObsRow, FileError> {
        let (image, ic) = self.image;
        let image = match image {
            ImageArray::U64(a) if !a.is_null(i) => a.value(i),
            ImageArray::I64(a) if !a.is_null(i) => u64::try_from(a.value(i)).map_err(|_| {
                self.err(
                    FileErrorKind::NotAnInteger(a.value(i).to_string()),
                    line,
                    ic,
                )
            })?,
            _ => return Err(self.err(FileErrorKind::NotAnInteger("null".into()), line, ic)),
        };
        let mut v = [0.0f64; 11];
        for (slot, &(a, c)) in v.iter_mut().zip(&self.floats) {
            if a.is_null(i) {
                return Err(self.err(FileErrorKind::NotANumber(String::new()), line, c));
            }
            let x = a.value(i);
            if !x.is_finite() {
                return Err(self.err(FileErrorKind::NotFinite(x.to_string()), line, c));
            }
            *slot = x;
        }
        Ok(ObsRow {
            image,
            q: [v[0], v[1], v[2], v[3]],
            s: v[4],
            l: v[5],
            ra_deg: v[6],
            dec_deg: v[7],
            velocity_kms: self.has_velocity.then(|| [v[8], v[9], v[10]]),
            star_id: self.star_id.filter(|a| !a.is_null(i)).map(|a| a.value(i)),
            mag: self.mag.filter(|a| !a.is_null(i)).map(|a| a.value(i)),
            centroid_sigma_px: self.sigma.and_then(|[a, b]| {
                (!a.is_null(i) && !b.is_null(i)).then(|| [a.value(i), b.value(i)])
            }),
            t: carried(self.t_temp[0], i),
            temp_c: carried(self.t_temp[1], i),
        })
    }
}

/// Row `i` of a carried Float64 column: absent when null or not finite.
#[inline]
fn carried(col: Option<&Float64Array>, i: usize) -> Option<f64> {
    col.filter(|a| !a.is_null(i))
        .map(|a| a.value(i))
        .filter(|v| v.is_finite())
}

impl ObservationSource<Observation> for ArrowObservationFile {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        self.try_for_each_chunk(|e| EstimationError::Source(Box::new(e)), visit)
    }
}

/// Reads and validates every observation of an Arrow file (tests, small files).
pub fn read_all(path: impl AsRef<Path>, detector: Detector) -> Result<Vec<Observation>, FileError> {
    ArrowObservationFile::open(path, detector)?.read_all()
}

// ---------------------------------------------------------------------------------------
// Either format.

/// Whether `path` is a Parquet file: by its first bytes (`PAR1`), else its `.parquet`
/// extension.
pub fn is_parquet_file(path: &Path) -> bool {
    let mut magic = [0u8; 4];
    let by_content = File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && &magic == PARQUET_MAGIC;
    by_content
        || path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("parquet"))
}

/// Whether `path` is a file of record batches that [`ArrowObservationFile`] reads: Arrow
/// IPC by its `.arrow` / `.feather` / `.ipc` extension or its first bytes, or Parquet
/// ([`is_parquet_file`]).
pub fn is_arrow_file(path: &Path) -> bool {
    if is_parquet_file(path) {
        return true;
    }
    let by_name = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "arrow" | "feather" | "ipc"));
    by_name || {
        let mut magic = [0u8; 6];
        File::open(path)
            .and_then(|mut f| f.read_exact(&mut magic))
            .is_ok()
            && &magic == ARROW_MAGIC
    }
}

/// An observation file of either format, as `calibrate` reads it.
#[derive(Clone, Debug)]
pub enum ObservationInput {
    Csv(ObservationFile),
    Arrow(ArrowObservationFile),
}

impl ObservationInput {
    /// Opens `path` as Arrow ([`is_arrow_file`]) or CSV.
    pub fn open(path: impl AsRef<Path>, detector: Detector) -> Result<Self, FileError> {
        let path = path.as_ref();
        if is_arrow_file(path) {
            Ok(Self::Arrow(ArrowObservationFile::open(path, detector)?))
        } else {
            Ok(Self::Csv(ObservationFile::open(path, detector)?))
        }
    }

    /// Validates the file; with `spill`, the validated observations go once to a binary
    /// scratch file in `spill_dir` that every later pass reads (see
    /// [`ObservationFile::scan_and_spill`]); without, every pass re-reads the file.
    pub fn scan(&mut self, spill: bool, spill_dir: Option<&Path>) -> Result<ScanStats, FileError> {
        match self {
            Self::Csv(f) if spill => f.scan_and_spill(spill_dir),
            Self::Csv(f) => f.scan(),
            Self::Arrow(f) if spill => f.scan_and_spill(spill_dir),
            Self::Arrow(f) => f.scan(),
        }
    }

    pub fn is_arrow(&self) -> bool {
        matches!(self, Self::Arrow(_))
    }

    /// What to do with a bad row (docs/spec.md §8.4); set before [`ObservationInput::scan`].
    pub fn with_bad_rows(self, policy: BadRows) -> Self {
        match self {
            Self::Csv(f) => Self::Csv(f.with_bad_rows(policy)),
            Self::Arrow(f) => Self::Arrow(f.with_bad_rows(policy)),
        }
    }

    /// Rows of each image together on every later pass, after [`ObservationInput::scan`]
    /// (see [`ObservationFile::group_by_image`]).
    pub fn group_by_image(&mut self) -> Result<(), FileError> {
        match self {
            Self::Csv(f) => f.group_by_image(),
            Self::Arrow(f) => f.group_by_image(),
        }
    }
}

impl ObservationSource<Observation> for ObservationInput {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        match self {
            Self::Csv(f) => f.pass(visit),
            Self::Arrow(f) => f.pass(visit),
        }
    }
}
