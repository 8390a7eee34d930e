//! The `t` and `temp_c` columns through Parquet (docs/spec.md §8.1–§8.2, §15): a drifting
//! simulation's CSV converted to Parquet (the conversion `navcal convert --to parquet` runs)
//! reads back the same conditions bit for bit, and a calibration with the drift's dependence
//! gives the same calibration file from either.

use navcal_io::calib_file::InputInfo;
use navcal_io::observations::arrow::{
    convert_csv_to, ArrowObservationFile, BatchFormat, ObservationInput,
};
use navcal_io::observations::csv::ObservationFile;
use navcal_io::observations::skipped::BadRows;
use navcal_io::observations::writer::write_observations;
use navcal_pipeline::request::{self, CalibrationRequest};
use navcal_sim::drift::DriftSection;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::{obs_rows, simulate};

#[test]
fn parquet_keeps_t_and_temp_c_and_calibrates_the_dependence_as_the_csv() {
    let mut s = Scenario::paper();
    s.images = 300;
    s.check.images = 0;
    s.drift = Some(DriftSection {
        temp_amplitude_k: 10.0,
        focal_um_per_k: 200.0,
        mounting_amplitude_arcsec: [20.0, 0.0, 0.0],
        ..DriftSection::default()
    });
    let sim = simulate(&s, &s.catalog.build().unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("obs.csv");
    let parquet = dir.path().join("obs.parquet");
    write_observations(&csv, &obs_rows(&sim.calibration)).unwrap();
    let header = std::fs::read_to_string(&csv).unwrap();
    let header = header.lines().next().unwrap();
    assert!(header.ends_with(",t,temp_c"), "{header}");
    let detector = sim.truth.ground.detector;
    let (rows, _) = convert_csv_to(
        &csv,
        &parquet,
        detector,
        BadRows::Fail,
        BatchFormat::Parquet,
    )
    .unwrap();
    assert_eq!(rows, sim.calibration.len() as u64);

    // The conditions read back equal, as rows and as observations.
    let a = ObservationFile::open(&csv, detector).unwrap();
    let b = ArrowObservationFile::open(&parquet, detector).unwrap();
    let (ra, rb) = (a.read_rows().unwrap(), b.read_rows().unwrap());
    assert_eq!(ra.len(), rb.len());
    let bits = |v: Option<f64>| v.map(f64::to_bits);
    for (x, y) in ra.iter().zip(&rb) {
        assert!(x.t.is_some() && x.temp_c.is_some());
        assert_eq!((bits(x.t), bits(x.temp_c)), (bits(y.t), bits(y.temp_c)));
    }
    for ((x, y), r) in a
        .read_all()
        .unwrap()
        .iter()
        .zip(&b.read_all().unwrap())
        .zip(&sim.calibration)
    {
        assert_eq!((bits(x.t), bits(x.temp_c)), (bits(y.t), bits(y.temp_c)));
        assert_eq!((bits(x.t), bits(x.temp_c)), (bits(r.t), bits(r.temp_c)));
    }

    // The same dependence calibration from either file.
    let truth = sim.truth.drift.as_ref().unwrap();
    let mut camera = sim.truth.ground.camera_file();
    camera.dependence = truth.terms.clone();
    let req = CalibrationRequest {
        model: "strict".into(),
        scheme: "stepwise".into(),
        centroid_sigma_px: Some(0.3),
        attitude_sigma_arcsec: Some(3.0),
        threads: 1,
        ..CalibrationRequest::default()
    };
    let mut json = Vec::new();
    for path in [&csv, &parquet] {
        let mut input = ObservationInput::open(path, detector).unwrap();
        let stats = input.scan(true, Some(dir.path())).unwrap();
        let info = InputInfo {
            obs_file: "obs".into(),
            rows: stats.rows,
            images: stats.images,
            ..InputInfo::default()
        };
        let (calib, _) = request::run(&req, &camera, None, input, info).unwrap();
        let dep = calib.dependence.as_ref().unwrap();
        assert_eq!(dep.coefficients.len(), truth.coefficients.len());
        json.push(calib.to_json_string().unwrap());
    }
    assert_eq!(json[0], json[1]);
}
