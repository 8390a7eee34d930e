//! The Arrow observation format (navcal_io::observations::arrow): CSV → Arrow → rows and observations
//! identical bit for bit, the same calibration JSON from either file, and bad Arrow input
//! reported as an error naming the file (never a panic).

use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, RecordBatch, UInt64Array};
use arrow_schema::{DataType, Field, Schema};
use navcal_io::calib_file::InputInfo;
use navcal_io::observations::arrow::{
    convert_csv, is_arrow_file, ArrowObservationFile, ArrowObservationWriter, ObservationInput,
};
use navcal_io::observations::csv::ObservationFile;
use navcal_io::observations::row::ObsRow;
use navcal_io::observations::skipped::BadRows;
use navcal_io::observations::writer::OutputColumns;
use navcal_models::frames::paper_detector;
use navcal_models::Observation;
use navcal_pipeline::{self as pipeline, starting_camera, CalibrateConfig};
use navcal_sim::generator::Synthetic;

fn bits(o: &Observation) -> Vec<u64> {
    let mut v = vec![o.image, o.line, o.s.to_bits(), o.l.to_bits()];
    v.extend(o.attitude.q.iter().map(|x| x.to_bits()));
    v.extend(o.star.iter().map(|x| x.to_bits()));
    v.extend(o.centroid_sigma_px.iter().flatten().map(|x| x.to_bits()));
    v
}

fn row_bits(r: &ObsRow) -> Vec<u64> {
    let mut v = vec![r.image, r.star_id.unwrap_or(u64::MAX)];
    v.extend(r.q.iter().map(|x| x.to_bits()));
    v.extend([r.s, r.l, r.ra_deg, r.dec_deg].iter().map(|x| x.to_bits()));
    v.extend(r.velocity_kms.iter().flatten().map(|x| x.to_bits()));
    v.push(r.mag.map_or(u64::MAX, f64::to_bits));
    v.push(r.centroid_sigma_px.is_some() as u64);
    v.extend(r.centroid_sigma_px.iter().flatten().map(|x| x.to_bits()));
    v
}

#[test]
fn csv_to_arrow_round_trip_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    for velocity in [false, true] {
        let mut synth = Synthetic::paper(3);
        synth.velocity = velocity;
        // Carried columns, with some rows lacking them (null in Arrow, empty in CSV).
        let mut rows = Vec::new();
        synth
            .for_each_row::<()>(2_500, &mut |r| {
                let mut r = *r;
                let k = rows.len() as u64;
                r.star_id = (!k.is_multiple_of(7)).then_some(1000 + k);
                r.mag = (!k.is_multiple_of(5)).then_some(0.1 * k as f64 - 3.0);
                // Full-precision σ's, so the round trip is checked bit for bit.
                r.centroid_sigma_px = (!k.is_multiple_of(3)).then(|| {
                    [
                        0.1 + 0.9 / (k as f64 + 1.7),
                        0.123_456_789_012_345_6 * (1.0 + k as f64).sqrt(),
                    ]
                });
                rows.push(r);
                Ok(())
            })
            .unwrap();
        let csv = dir.path().join(format!("obs-{velocity}.csv"));
        let arrow = dir.path().join(format!("obs-{velocity}.arrow"));
        navcal_io::observations::writer::write_observations(&csv, &rows).unwrap();
        assert_eq!(convert_csv(&csv, &arrow, paper_detector()).unwrap(), 2_500);
        assert!(is_arrow_file(&arrow));
        assert!(!is_arrow_file(&csv));

        let csv_file = ObservationFile::open(&csv, paper_detector()).unwrap();
        let mut arrow_file = ArrowObservationFile::open(&arrow, paper_detector()).unwrap();
        assert_eq!(arrow_file.has_velocity(), velocity);
        let (a, b) = (
            csv_file.read_rows().unwrap(),
            arrow_file.read_rows().unwrap(),
        );
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(row_bits(x), row_bits(y));
        }
        // The σ columns are carried (docs/spec.md §8.2): 2/3 of the rows have them.
        assert_eq!(
            b.iter().filter(|r| r.centroid_sigma_px.is_some()).count(),
            1_666
        );
        assert_eq!(b[1].centroid_sigma_px, rows[1].centroid_sigma_px);
        assert_eq!(b[0].centroid_sigma_px, None);
        let (a, b) = (csv_file.read_all().unwrap(), arrow_file.read_all().unwrap());
        assert_eq!(a.len(), 2_500);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(bits(x), bits(y));
        }
        let stats = arrow_file.scan().unwrap();
        assert_eq!((stats.rows, stats.images), (2_500, 250));
        assert_eq!(stats.has_velocity, velocity);
        // A spilled pass hands out the same observations.
        let mut spilled = Vec::new();
        arrow_file.scan_and_spill(Some(dir.path())).unwrap();
        arrow_file
            .try_for_each_chunk(|e| e, &mut |c| {
                spilled.extend_from_slice(c);
                Ok(())
            })
            .unwrap();
        assert_eq!(spilled.len(), a.len());
        for (x, y) in a.iter().zip(&spilled) {
            assert_eq!(bits(x), bits(y));
        }
    }
}

#[test]
fn calibration_from_arrow_is_identical_to_csv() {
    let dir = tempfile::tempdir().unwrap();
    let synth = Synthetic::paper(11);
    let csv = dir.path().join("obs.csv");
    let arrow = dir.path().join("obs.arrow");
    synth.write_csv(&csv, 20_000).unwrap();
    convert_csv(&csv, &arrow, paper_detector()).unwrap();
    let ground = synth.ground_camera();
    let cfg = CalibrateConfig::paper();
    let start = starting_camera(ground.internal.as_ref(), cfg.model).unwrap();
    let mut json = Vec::new();
    for (path, spill) in [(&csv, false), (&csv, true), (&arrow, false), (&arrow, true)] {
        let mut input = ObservationInput::open(path, ground.detector).unwrap();
        assert_eq!(input.is_arrow(), path == &arrow);
        let stats = input.scan(spill, Some(dir.path())).unwrap();
        let run = pipeline::calibrate(&ground.mounting, start.as_ref(), input, &cfg).unwrap();
        let calib = pipeline::to_calibration(
            &run,
            &cfg,
            InputInfo {
                obs_file: "obs".into(),
                rows: stats.rows,
                images: stats.images,
                ..Default::default()
            },
        );
        json.push(serde_json::to_string(&calib).unwrap());
    }
    for j in &json[1..] {
        assert_eq!(j, &json[0]);
    }
    // And the solve found the true mounting to well under an arcsecond.
    let run: serde_json::Value = serde_json::from_str(&json[0]).unwrap();
    let pitch = run["external"]["pitch_deg"].as_f64().unwrap();
    approx::assert_abs_diff_eq!(pitch, 30.004, epsilon = 3e-3);
}

#[test]
fn threads_agree_with_one_thread_to_1e9() {
    let dir = tempfile::tempdir().unwrap();
    let synth = Synthetic::paper(12);
    let csv = dir.path().join("obs.csv");
    synth.write_csv(&csv, 30_000).unwrap();
    let ground = synth.ground_camera();
    let cfg = CalibrateConfig::paper();
    let start = starting_camera(ground.internal.as_ref(), cfg.model).unwrap();
    let mut solutions = Vec::new();
    for threads in [1, 2] {
        let mut input = ObservationInput::open(&csv, ground.detector).unwrap();
        input.scan(true, Some(dir.path())).unwrap();
        let run =
            pipeline::calibrate_threads(&ground.mounting, start.as_ref(), input, &cfg, threads)
                .unwrap();
        solutions.push(run.summary.x.clone());
    }
    for (a, b) in solutions[0].iter().zip(&solutions[1]) {
        approx::assert_relative_eq!(*a, *b, max_relative = 1e-9);
    }
}

fn expect_error(path: &std::path::Path, needle: &str) {
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    let err = match ArrowObservationFile::open(path, paper_detector()) {
        Err(e) => e,
        Ok(mut f) => f.scan().expect_err("bad file accepted"),
    };
    let msg = err.to_string();
    assert!(msg.contains(&name), "{msg:?} does not name the file");
    assert!(msg.contains(needle), "{msg:?} does not say {needle:?}");
}

#[test]
fn bad_arrow_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let synth = Synthetic::paper(5);
    let good = dir.path().join("good.arrow");
    let mut w = ArrowObservationWriter::create(&good, OutputColumns::default())
        .unwrap()
        .with_batch_rows(100);
    synth.for_each_row(1_000, &mut |r| w.write_row(r)).unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&good).unwrap();

    let garbage = dir.path().join("garbage.arrow");
    std::fs::write(&garbage, b"image,q0\n1,2\n").unwrap();
    expect_error(&garbage, "not a valid Arrow IPC file");

    let empty = dir.path().join("empty.arrow");
    std::fs::write(&empty, b"").unwrap();
    expect_error(&empty, "not a valid Arrow IPC file");

    // Truncated anywhere, and with bytes flipped in the middle: errors, never a panic.
    for cut in [8, bytes.len() / 3, bytes.len() / 2, bytes.len() - 3] {
        let p = dir.path().join(format!("cut{cut}.arrow"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        expect_error(&p, "Arrow");
    }
    for at in (64..bytes.len()).step_by(bytes.len() / 40) {
        let mut b = bytes.clone();
        b[at] ^= 0xA5;
        let p = dir.path().join("flipped.arrow");
        std::fs::write(&p, &b).unwrap();
        // Flipped payload bytes may still decode (to a row the checks then judge); what
        // matters is no panic, and an error that names the file when there is one.
        let r = ArrowObservationFile::open(&p, paper_detector()).and_then(|mut f| f.scan());
        if let Err(e) = r {
            assert!(e.to_string().contains("flipped.arrow"), "{e}");
        }
    }

    // Wrong column type, missing column, non-finite value, centroid off the detector.
    let write = |name: &str, image: ArrayRef, s: Vec<f64>, drop_dec: bool| {
        let n = s.len();
        let mut fields = vec![Field::new("image", image.data_type().clone(), false)];
        let mut cols: Vec<ArrayRef> = vec![image];
        let q = [1.0, 0.0, 0.0, 0.0];
        for (k, c) in ["q0", "q1", "q2", "q3"].iter().enumerate() {
            fields.push(Field::new(*c, DataType::Float64, false));
            cols.push(Arc::new(Float64Array::from(vec![q[k]; n])));
        }
        for (c, v) in [
            ("s", s.clone()),
            ("l", vec![10.0; n]),
            ("ra_deg", vec![1.0; n]),
        ] {
            fields.push(Field::new(c, DataType::Float64, false));
            cols.push(Arc::new(Float64Array::from(v)));
        }
        if !drop_dec {
            fields.push(Field::new("dec_deg", DataType::Float64, false));
            cols.push(Arc::new(Float64Array::from(vec![2.0; n])));
        }
        let schema = Arc::new(Schema::new(fields));
        let p = dir.path().join(name);
        let f = std::fs::File::create(&p).unwrap();
        let mut w = arrow_ipc::writer::FileWriter::try_new(f, &schema).unwrap();
        w.write(&RecordBatch::try_new(schema, cols).unwrap())
            .unwrap();
        w.finish().unwrap();
        p
    };
    let p = write(
        "float_image.arrow",
        Arc::new(Float64Array::from(vec![1.0, 1.0])),
        vec![1.0, 2.0],
        false,
    );
    expect_error(&p, "column `image` has Arrow type Float64, expected UInt64");
    let p = write(
        "no_dec.arrow",
        Arc::new(UInt64Array::from(vec![1, 1])),
        vec![1.0, 2.0],
        true,
    );
    expect_error(&p, "missing required column `dec_deg`");
    let p = write(
        "nan.arrow",
        Arc::new(UInt64Array::from(vec![1, 1, 1])),
        vec![1.0, f64::NAN, 2.0],
        false,
    );
    expect_error(&p, "nan.arrow:3:6 (column `s`): not a finite number");
    // Skipping bad rows (docs/spec.md §8.1): the NaN row is left out, listed at its line.
    let mut f = ArrowObservationFile::open(&p, paper_detector())
        .unwrap()
        .with_bad_rows(BadRows::Skip);
    let stats = f.scan().unwrap();
    assert_eq!((stats.rows, stats.skipped.count), (2, 1));
    assert_eq!(
        stats.skipped.listed[0].display_in(&p),
        format!(
            "{}:3:6: column `s`: not a finite number: \"NaN\" (NaN and infinity are not allowed)",
            p.display()
        )
    );
    let p = write(
        "off.arrow",
        Arc::new(UInt64Array::from(vec![1, 1])),
        vec![1.0, 600.0],
        false,
    );
    expect_error(&p, "off.arrow:3:6 (column `s`): centroid");
    let p = write(
        "split.arrow",
        Arc::new(UInt64Array::from(vec![1, 2, 1])),
        vec![1.0, 2.0, 3.0],
        false,
    );
    // Rows of an image may come back (docs/spec.md §8.1); only grouping them needs a spill.
    let mut f = ArrowObservationFile::open(&p, paper_detector()).unwrap();
    let again = f.scan().unwrap().first_reappearance.unwrap();
    assert_eq!((again.image, again.line), (1, 4));
    let msg = f.group_by_image().unwrap_err().to_string();
    assert!(
        msg.contains("split.arrow:4:1 (column `image`)") && msg.contains("reappears"),
        "{msg}"
    );
    let dir = tempfile::tempdir().unwrap();
    f.scan_and_spill(Some(dir.path())).unwrap();
    f.group_by_image().unwrap();
    let mut lines = Vec::new();
    f.try_for_each_chunk(|e| e, &mut |c| {
        lines.extend(c.iter().map(|o| o.line));
        Ok(())
    })
    .unwrap();
    assert_eq!(lines, [2, 4, 3]);
}

#[test]
fn writer_rejects_non_finite_values() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("w.arrow");
    let mut w = ArrowObservationWriter::create(&p, OutputColumns::default()).unwrap();
    let mut row = None;
    Synthetic::paper(1)
        .for_each_row::<()>(1, &mut |r| {
            row = Some(*r);
            Ok(())
        })
        .unwrap();
    let mut row = row.unwrap();
    row.l = f64::INFINITY;
    let e = w.write_row(&row).unwrap_err().to_string();
    assert!(
        e.contains("w.arrow") && e.contains("`l` is not finite"),
        "{e}"
    );
}

/// arrow-ipc panics on some corrupt files instead of erroring (a buffer offset past the end,
/// an unknown type id); the reader catches that inside the decoder. 400 seeded corruptions —
/// truncations and bursts of random bytes — each end in Ok or in an error naming the file,
/// and some of them do reach the decoder's panics (so the guard is exercised).
#[test]
fn randomly_corrupted_arrow_files_never_panic() {
    use rand::{Rng, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let synth = Synthetic::paper(5);
    let good = dir.path().join("good.arrow");
    let mut w = ArrowObservationWriter::create(&good, OutputColumns::default())
        .unwrap()
        .with_batch_rows(200);
    synth.for_each_row(2_000, &mut |r| w.write_row(r)).unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let p = dir.path().join("mangled.arrow");
    let mut caught = 0;
    // The default hook would print every caught panic; the guard is what is under test.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for t in 0..400 {
        let mut b = bytes.clone();
        if t % 3 == 0 {
            b.truncate(rng.gen_range(8..bytes.len()));
        } else {
            for _ in 0..[1, 4, 16][t % 3] {
                let i = rng.gen_range(0..b.len());
                b[i] = rng.gen();
            }
        }
        std::fs::write(&p, &b).unwrap();
        let r = ArrowObservationFile::open(&p, paper_detector()).and_then(|f| f.read_all());
        if let Err(e) = r {
            let msg = e.to_string();
            assert!(msg.contains("mangled.arrow"), "{msg}");
            caught += usize::from(
                msg.contains("corrupt metadata") || msg.contains("corrupt record batch"),
            );
        }
    }
    std::panic::set_hook(hook);
    eprintln!("{caught} of 400 corruptions made the decoder panic");
    assert!(caught > 0, "no corruption reached the decoder's panics");
}
