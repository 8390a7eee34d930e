//! Parquet observation files (navcal_io::observations::arrow, docs/spec.md §8.2): CSV →
//! Parquet → rows and observations identical bit for bit (the same record-batch conversion as
//! the Arrow IPC reader), the same calibration as from the CSV, recognised by the `PAR1`
//! magic whatever the file is called, and bad Parquet input an error naming the file (and
//! the line and column of a bad value).

use navcal_io::calib_file::InputInfo;
use navcal_io::observations::arrow::{
    convert_csv_to, is_arrow_file, is_parquet_file, ArrowObservationFile, ArrowObservationWriter,
    BatchFormat, ObservationInput,
};
use navcal_io::observations::csv::ObservationFile;
use navcal_io::observations::skipped::BadRows;
use navcal_io::observations::writer::OutputColumns;
use navcal_models::frames::paper_detector;
use navcal_pipeline::{self as pipeline, starting_camera, CalibrateConfig};
use navcal_sim::generator::Synthetic;

#[test]
fn csv_to_parquet_round_trip_is_bit_identical_and_calibrates_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let mut synth = Synthetic::paper(7);
    synth.velocity = true;
    let csv = dir.path().join("obs.csv");
    // No `.parquet` name: the magic bytes say what it is.
    let parquet = dir.path().join("obs.bin");
    synth.write_csv(&csv, 20_000).unwrap();
    let (rows, _) = convert_csv_to(
        &csv,
        &parquet,
        paper_detector(),
        BadRows::Fail,
        BatchFormat::Parquet,
    )
    .unwrap();
    assert_eq!(rows, 20_000);
    assert_eq!(&std::fs::read(&parquet).unwrap()[..4], b"PAR1");
    assert!(is_parquet_file(&parquet) && is_arrow_file(&parquet));
    assert!(!is_parquet_file(&csv));

    let a = ObservationFile::open(&csv, paper_detector()).unwrap();
    let b = ArrowObservationFile::open(&parquet, paper_detector()).unwrap();
    assert!(b.has_velocity());
    let (ra, rb) = (a.read_rows().unwrap(), b.read_rows().unwrap());
    assert_eq!(ra.len(), rb.len());
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!(format!("{x:?}"), format!("{y:?}"));
    }
    let (oa, ob) = (a.read_all().unwrap(), b.read_all().unwrap());
    for (x, y) in oa.iter().zip(&ob) {
        assert_eq!((x.line, x.image), (y.line, y.image));
        assert_eq!(x.s.to_bits(), y.s.to_bits());
        assert_eq!(x.star.map(f64::to_bits), y.star.map(f64::to_bits));
    }

    let ground = synth.ground_camera();
    let cfg = CalibrateConfig::paper();
    let start = starting_camera(ground.internal.as_ref(), cfg.model).unwrap();
    let mut json = Vec::new();
    for path in [&csv, &parquet] {
        let mut input = ObservationInput::open(path, ground.detector).unwrap();
        assert_eq!(input.is_arrow(), path == &parquet);
        let stats = input.scan(true, Some(dir.path())).unwrap();
        let run = pipeline::calibrate(&ground.mounting, start.as_ref(), input, &cfg).unwrap();
        let info = InputInfo {
            obs_file: "obs".into(),
            rows: stats.rows,
            images: stats.images,
            ..Default::default()
        };
        json.push(
            pipeline::to_calibration(&run, &cfg, info)
                .to_json_string()
                .unwrap(),
        );
    }
    assert_eq!(json[0], json[1]);
}

/// A Parquet file as Spark writes one: `image` Int64, nullable columns; the rows of
/// `synth` with `image` replaced by `ids`.
fn spark_like(path: &std::path::Path, synth: &Synthetic, ids: &[i64]) {
    use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch};
    use arrow_schema::{DataType, Field, Schema};
    use std::sync::Arc;
    let mut rows = Vec::new();
    synth
        .for_each_row::<()>(ids.len() as u64, &mut |r| {
            rows.push(*r);
            Ok(())
        })
        .unwrap();
    let names = ["q0", "q1", "q2", "q3", "s", "l", "ra_deg", "dec_deg"];
    let mut fields = vec![Field::new("image", DataType::Int64, true)];
    fields.extend(
        names
            .iter()
            .map(|n| Field::new(*n, DataType::Float64, true)),
    );
    let get = |k: usize, r: &navcal_io::observations::row::ObsRow| match k {
        0..=3 => r.q[k],
        4 => r.s,
        5 => r.l,
        6 => r.ra_deg,
        _ => r.dec_deg,
    };
    let mut cols: Vec<ArrayRef> = vec![Arc::new(Int64Array::from(ids.to_vec()))];
    for k in 0..names.len() {
        cols.push(Arc::new(Float64Array::from(
            rows.iter().map(|r| get(k, r)).collect::<Vec<_>>(),
        )));
    }
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), cols).unwrap();
    let file = std::fs::File::create(path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(file, schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

#[test]
fn spark_written_parquet_with_int64_images_reads_as_the_same_rows() {
    let dir = tempfile::tempdir().unwrap();
    let synth = Synthetic::paper(5);
    let mut rows = Vec::new();
    synth
        .for_each_row::<()>(1_000, &mut |r| {
            rows.push(*r);
            Ok(())
        })
        .unwrap();
    let ids: Vec<i64> = rows.iter().map(|r| r.image as i64).collect();
    let good = dir.path().join("part-00000.snappy.parquet");
    spark_like(&good, &synth, &ids);
    let read = ArrowObservationFile::open(&good, paper_detector())
        .unwrap()
        .read_rows()
        .unwrap();
    assert_eq!(read.len(), 1_000);
    for (a, b) in rows.iter().zip(&read) {
        assert_eq!((a.image, a.s.to_bits(), a.q), (b.image, b.s.to_bits(), b.q));
    }
}

#[test]
fn bad_parquet_input_names_the_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let synth = Synthetic::paper(5);
    let bad = dir.path().join("bad.parquet");
    let mut ids: Vec<i64> = (0..1_000).map(|i| i / 10).collect();
    ids[345] = -3;
    spark_like(&bad, &synth, &ids);
    let err = ArrowObservationFile::open(&bad, paper_detector())
        .unwrap()
        .scan()
        .expect_err("a negative image id accepted");
    let msg = err.to_string();
    // Row 345 is line 347 (the header would be line 1); `image` is column 1.
    assert!(msg.contains("bad.parquet:347:1"), "{msg}");
    assert!(msg.contains("`image`") && msg.contains("-3"), "{msg}");

    // A truncated file: the footer (and its magic) is gone.
    let bytes = std::fs::read(&bad).unwrap();
    let cut = dir.path().join("cut.parquet");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let msg = ArrowObservationFile::open(&cut, paper_detector())
        .expect_err("a truncated Parquet file opened")
        .to_string();
    assert!(
        msg.contains("cut.parquet") && msg.contains("not a valid Parquet file"),
        "{msg}"
    );
    // The writer of the good files is navcal's own too.
    let ok = dir.path().join("ok.parquet");
    let mut w =
        ArrowObservationWriter::create_as(&ok, OutputColumns::default(), BatchFormat::Parquet)
            .unwrap();
    synth.for_each_row(10, &mut |r| w.write_row(r)).unwrap();
    assert_eq!(w.finish().unwrap(), 10);
}
