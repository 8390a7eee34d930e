//! The `t` and `temp_c` columns (docs/spec.md §8.1, §15): read and written by the CSV and
//! Arrow formats and the spill file, bit for bit; a field that is not a number is absent.

use navcal_io::observations::arrow;
use navcal_io::observations::csv::{read_all, ObservationFile};
use navcal_io::observations::row::ObsRow;
use navcal_io::observations::writer::write_observations;
use navcal_models::frames::paper_detector;
use navcal_models::Observation;

fn rows() -> Vec<ObsRow> {
    (0..9u64)
        .map(|i| ObsRow {
            image: i / 3,
            q: [0.5, 0.5, 0.5, 0.5],
            s: 10.0 + i as f64,
            l: 20.0 + i as f64,
            ra_deg: 1.0 + i as f64,
            dec_deg: -3.0,
            velocity_kms: None,
            star_id: None,
            mag: None,
            centroid_sigma_px: None,
            // Some rows without a time, one without a temperature: absent stays absent.
            t: (i % 4 != 3).then_some(5400.0 * i as f64 / 7.0),
            temp_c: (i != 5).then_some(20.0 + 0.1234567891234 * i as f64),
        })
        .collect()
}

fn same(obs: &[Observation], rows: &[ObsRow]) {
    assert_eq!(obs.len(), rows.len());
    for (o, r) in obs.iter().zip(rows) {
        assert_eq!((o.t, o.temp_c), (r.t, r.temp_c), "line {}", o.line);
    }
}

#[test]
fn time_and_temperature_round_trip_in_csv_arrow_and_spill() {
    let dir = tempfile::tempdir().unwrap();
    let rows = rows();
    let csv = dir.path().join("obs.csv");
    write_observations(&csv, &rows).unwrap();
    let header = std::fs::read_to_string(&csv).unwrap();
    assert!(header.starts_with("image,q0,q1,q2,q3,s,l,ra_deg,dec_deg,t,temp_c\n"));
    same(&read_all(&csv, paper_detector()).unwrap(), &rows);

    let ipc = dir.path().join("obs.arrow");
    arrow::convert_csv(&csv, &ipc, paper_detector()).unwrap();
    same(&arrow::read_all(&ipc, paper_detector()).unwrap(), &rows);

    let mut f = ObservationFile::open(&csv, paper_detector()).unwrap();
    f.scan_and_spill(Some(dir.path())).unwrap();
    same(&f.read_all().unwrap(), &rows);
}

#[test]
fn a_time_field_that_is_not_a_number_is_absent() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("obs.csv");
    std::fs::write(
        &p,
        "image,q0,q1,q2,q3,s,l,ra_deg,dec_deg,temp_c,t\n\
         1,1,0,0,0,10,10,0,0,-4.5,12.5\n\
         1,1,0,0,0,11,10,0,0,,x\n",
    )
    .unwrap();
    let obs = read_all(&p, paper_detector()).unwrap();
    assert_eq!((obs[0].t, obs[0].temp_c), (Some(12.5), Some(-4.5)));
    assert_eq!((obs[1].t, obs[1].temp_c), (None, None));
}
