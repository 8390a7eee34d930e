//! `navcal track` reads its rows as they come (docs/spec.md §15 "Tracking"): the tracker
//! streamed from a CSV or Parquet file gives the in-memory result bit for bit, and holds one
//! batch of rows at a time however long the file is (the reader's chunks and the tracker's
//! batch are counted, not timed).

use std::cell::Cell;
use std::sync::OnceLock;

use navcal_estimator::{EstimationError, ObservationSource};
use navcal_io::observations::arrow::{convert_csv_to, ArrowObservationFile, BatchFormat};
use navcal_io::observations::csv::ObservationFile;
use navcal_io::observations::skipped::BadRows;
use navcal_io::observations::writer::write_observations;
use navcal_models::Observation;
use navcal_pipeline::track::{track, track_source, TrackConfig, TrackPoint};
use navcal_sim::drift::DriftSection;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::{obs_rows, simulate, Simulation};

const IMAGES: usize = 120;
const BATCH: usize = 5;

fn simulation() -> &'static Simulation {
    static S: OnceLock<Simulation> = OnceLock::new();
    S.get_or_init(|| {
        let mut s = Scenario::paper();
        s.images = IMAGES;
        s.check.images = 0;
        s.drift = Some(DriftSection {
            temp_amplitude_k: 10.0,
            focal_um_per_k: 200.0,
            mounting_amplitude_arcsec: [20.0, 15.0, 10.0],
            ..DriftSection::default()
        });
        simulate(&s, &s.catalog.build().unwrap()).unwrap()
    })
}

fn cfg() -> TrackConfig {
    TrackConfig {
        lambda: 0.9,
        batch_images: BATCH,
        ..TrackConfig::default()
    }
}

/// A source that records the largest chunk it handed out.
struct Counting {
    inner: Box<dyn ObservationSource<Observation>>,
    largest: Cell<usize>,
}

impl ObservationSource<Observation> for Counting {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        let largest = &self.largest;
        self.inner.pass(&mut |c| {
            largest.set(largest.get().max(c.len()));
            visit(c)
        })
    }
}

fn bits(points: &[TrackPoint]) -> Vec<Vec<u64>> {
    points
        .iter()
        .map(|p| {
            let mut v = vec![p.t.to_bits(), p.images];
            v.extend(p.values.iter().chain(&p.sigmas).map(|x| x.to_bits()));
            v
        })
        .collect()
}

#[test]
fn tracking_a_file_as_it_streams_equals_tracking_it_in_memory_and_holds_one_batch() {
    let sim = simulation();
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("obs.csv");
    let parquet = dir.path().join("obs.parquet");
    write_observations(&csv, &obs_rows(&sim.calibration)).unwrap();
    let detector = sim.truth.ground.detector;
    convert_csv_to(
        &csv,
        &parquet,
        detector,
        BadRows::Fail,
        BatchFormat::Parquet,
    )
    .unwrap();
    let start = sim.truth.ground.camera_file();
    let (mounting, camera) = (start.mounting, start.internal.as_ref());

    // In memory: the file read whole.
    let all = ObservationFile::open(&csv, detector)
        .unwrap()
        .read_all()
        .unwrap();
    let mut want = Vec::new();
    track(&mounting, camera, &all, &cfg(), &mut |p| {
        want.push(p.clone());
        Ok(())
    })
    .unwrap();
    assert_eq!(want.len(), IMAGES / BATCH);

    // The most rows of BATCH consecutive images: what one batch holds.
    let mut per_image = vec![0usize; IMAGES];
    for o in &all {
        per_image[o.image as usize] += 1;
    }
    let batch_rows_max = per_image
        .chunks(BATCH)
        .map(|c| c.iter().sum())
        .max()
        .unwrap();
    let chunk = 16;
    assert!(all.len() > 10 * batch_rows_max, "{} rows", all.len());

    let csv_source = ObservationFile::open(&csv, detector)
        .unwrap()
        .with_chunk_rows(chunk);
    let parquet_source = ArrowObservationFile::open(&parquet, detector)
        .unwrap()
        .with_chunk_rows(chunk);
    let mut sources: Vec<(&str, Box<dyn ObservationSource<Observation>>)> = vec![
        ("csv", Box::new(csv_source)),
        ("parquet", Box::new(parquet_source)),
    ];
    for (name, inner) in sources.drain(..) {
        let mut source = Counting {
            inner,
            largest: Cell::new(0),
        };
        let mut got = Vec::new();
        let summary = track_source(&mounting, camera, &mut source, &cfg(), &mut |p| {
            got.push(p.clone());
            Ok(())
        })
        .unwrap();
        assert_eq!(bits(&got), bits(&want), "{name}");
        assert_eq!(summary.rows, all.len() as u64, "{name}");
        assert_eq!(summary.batches, (IMAGES / BATCH) as u64, "{name}");
        // Fixed memory: the reader never buffered more than its chunk, the tracker never
        // more than one batch, in a file of more than ten batches.
        assert!(
            source.largest.get() <= chunk,
            "{name}: {}",
            source.largest.get()
        );
        assert!(
            summary.held_rows_max <= batch_rows_max,
            "{name}: held {} > {batch_rows_max}",
            summary.held_rows_max
        );
        eprintln!(
            "{name}: {} rows, {} batches, reader chunk <= {}, tracker held <= {} rows",
            summary.rows,
            summary.batches,
            source.largest.get(),
            summary.held_rows_max
        );
    }
}

/// A bad row half-way through the file ends the track with the file's error at its line,
/// after the batches before it were handed out.
#[test]
fn a_bad_row_in_the_stream_is_the_error_at_its_line() {
    let sim = simulation();
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("obs.csv");
    write_observations(&csv, &obs_rows(&sim.calibration)).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let bad = lines.len() / 2;
    lines[bad] = lines[bad].replacen(',', ",x", 2);
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let detector = sim.truth.ground.detector;
    let mut source = ObservationFile::open(&csv, detector)
        .unwrap()
        .with_chunk_rows(8);
    let mut points = 0;
    let start = sim.truth.ground.camera_file();
    let err = track_source(
        &start.mounting,
        start.internal.as_ref(),
        &mut source,
        &cfg(),
        &mut |_| {
            points += 1;
            Ok(())
        },
    )
    .unwrap_err();
    let chain = format!("{:?}", anyhow_like(&err));
    assert!(chain.contains(&format!("obs.csv:{}:", bad + 1)), "{chain}");
    assert!(points > 0 && points < IMAGES / BATCH, "{points}");
}

/// The error and its sources, as the CLI prints them.
fn anyhow_like(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}
