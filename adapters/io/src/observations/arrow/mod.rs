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
use std::io::BufReader;
use std::path::Path;

use arrow_array::{Array, Float64Array, Int64Array, RecordBatch, UInt64Array};
use arrow_ipc::reader::FileReader;
use arrow_schema::{ArrowError, SchemaRef};
use arrow_schema::{DataType, Schema};
use navcal_models::frames::Detector;
use navcal_models::Observation;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};

use crate::error::{FileError, FileErrorKind};
use crate::observations::csv::{unordered, REQUIRED_COLUMNS, VELOCITY_COLUMNS};
use crate::observations::reader::{ObservationReader, PassSetup, RowFormat};
use crate::observations::row::ObsRow;
use crate::observations::skipped::SkippedRows;
use crate::observations::validate::{PassTotals, Rejection, RowField, RowValidator};

mod bounds;
mod input;
mod writer;

pub use input::*;
pub use writer::*;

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

/// A streaming, validating reader of one Arrow IPC or Parquet observation file (the reader
/// of [`crate::observations::reader`] over [`BatchRows`]).
pub type ArrowObservationFile = ObservationReader<BatchRows>;

/// Arrow IPC and Parquet as a row format: the schema's layout.
#[derive(Clone, Debug)]
pub struct BatchRows {
    layout: ArrowLayout,
}

impl RowFormat for BatchRows {
    fn open(path: &Path) -> Result<Self, FileError> {
        let reader = open_reader(path)?;
        Ok(Self {
            layout: ArrowLayout::from_schema(path, &reader.schema())?,
        })
    }

    fn has_velocity(&self) -> bool {
        self.layout.velocity.is_some()
    }

    fn names(&self) -> &[String] {
        &self.layout.names
    }

    fn ignored(&self) -> Vec<String> {
        let known = |n: &String| {
            REQUIRED_COLUMNS.contains(&n.as_str()) || VELOCITY_COLUMNS.contains(&n.as_str())
        };
        self.layout
            .names
            .iter()
            .filter(|n| !known(n))
            .cloned()
            .collect()
    }

    fn image_column(&self) -> usize {
        self.layout.image
    }

    fn bytes(path: &Path, _: &PassTotals) -> u64 {
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
    }

    /// Read, validate, convert; returns the pass's counts (a pass under
    /// [`Tracking::Increasing`] stops as [`ObservationFile`]'s does).
    fn drive<E>(
        &self,
        setup: &PassSetup<'_>,
        wrap: &dyn Fn(FileError) -> E,
        on_row: &mut dyn FnMut(&ObsRow, Observation) -> Result<(), E>,
    ) -> Result<PassTotals, E> {
        let path = setup.path;
        let reader = open_reader(path).map_err(wrap)?;
        let layout = ArrowLayout::from_schema(path, &reader.schema()).map_err(wrap)?;
        if layout.names != self.layout.names {
            return Err(wrap(FileError::new(
                path,
                FileErrorKind::Changed("the schema differs".into()),
            )));
        }
        let mut validator = RowValidator::new(setup.detector, setup.tracking);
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
                        skipped.take(setup.bad_rows, e).map_err(wrap)?;
                        continue;
                    }
                };
                if validator.beyond(setup.image_limit, row.image) {
                    continue;
                }
                match validator.check(&row, line) {
                    Ok(obs) => on_row(&row, obs)?,
                    Err(Rejection::Unordered) => {
                        return unordered(path, setup.scanned, validator, line).map_err(wrap)
                    }
                    Err(Rejection::Row(k, field)) => {
                        let c = match field {
                            RowField::Q(k) => layout.required[k],
                            RowField::S => layout.required[4],
                            RowField::L => layout.required[5],
                            RowField::Dec => layout.required[7],
                        };
                        let e = FileError::new(path, k)
                            .at_line(line)
                            .at_column(c + 1, layout.names[c].clone());
                        skipped.take(setup.bad_rows, e).map_err(wrap)?;
                    }
                }
            }
        }
        let totals = validator.finish();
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
    let mut file = file;
    bounds::check_ipc_sizes(path, &mut file)?;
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

/// Reads and validates every observation of an Arrow file (tests, small files).
pub fn read_all(path: impl AsRef<Path>, detector: Detector) -> Result<Vec<Observation>, FileError> {
    ArrowObservationFile::open(path, detector)?.read_all()
}
