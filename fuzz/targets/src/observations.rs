//! Observation files (docs/spec.md §8.1–§8.4) as `navcal calibrate --obs` reads them: opened
//! by content or name, validated against the paper's detector, spilled to the scratch file,
//! grouped by image (the attitude term's path), and passed over once. A file the strict
//! policy refuses is read again with `--skip-bad-rows`.

use navcal_estimator::ObservationSource;
use navcal_io::observations::arrow::ObservationInput;
use navcal_io::observations::skipped::BadRows;
use navcal_models::frames::paper_detector;

use crate::{scratch, Outcome};

fn calibrate_reads(name: &str, data: &[u8]) -> Outcome {
    let path = scratch::file(name, data);
    let dir = path.parent().expect("a scratch directory").to_path_buf();
    let mut refused = String::new();
    for policy in [BadRows::Fail, BadRows::Skip] {
        let mut file = ObservationInput::open(&path, paper_detector())
            .map_err(|e| e.to_string())?
            .with_bad_rows(policy);
        match file
            .scan(true, Some(&dir))
            .and_then(|_| file.group_by_image())
        {
            Ok(()) => {
                let mut rows = 0usize;
                return file
                    .pass(&mut |chunk| {
                        rows += chunk.len();
                        Ok(())
                    })
                    .map_err(|e| e.to_string());
            }
            Err(e) => refused = e.to_string(),
        }
    }
    Err(refused)
}

/// An observation CSV.
pub fn obs_csv(data: &[u8]) -> Outcome {
    calibrate_reads("obs.csv", data)
}

/// An Arrow IPC observation file.
pub fn obs_arrow(data: &[u8]) -> Outcome {
    calibrate_reads("obs.arrow", data)
}

/// A Parquet observation file.
pub fn obs_parquet(data: &[u8]) -> Outcome {
    calibrate_reads("obs.parquet", data)
}
