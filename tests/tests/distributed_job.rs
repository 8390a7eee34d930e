//! The pull-based calibration job (navcal_pipeline::job, docs/distributed.md) folded as a
//! map-reduce over parts of the data gives the single-process calibration: same iterates up
//! to the rounding of merged sums, same stages, same verdict, same screening, same attitude
//! corrections; and the one-pass accumulator stepped by hand gives the same solution.

use navcal_estimator::SliceSource;
use navcal_io::calib_file::{Calibration, InputInfo};
use navcal_models::Observation;
use navcal_pipeline::job::{run_in_parts, JobInput, JobSpec, PassAccumulator};
use navcal_pipeline::request::{self, CalibrationRequest};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;

struct Data {
    camera_toml: String,
    obs: Vec<Observation>,
    images: u64,
}

fn data(images: usize, seed: u64) -> Data {
    let mut sc = Scenario::paper();
    sc.images = images;
    sc.seed = seed;
    sc.catalog.count = 200_000;
    sc.check.images = 2;
    let cat = sc.catalog.build().unwrap();
    let sim = simulate(&sc, &cat).unwrap();
    let obs = sim.calibration_observations();
    let mut ids: Vec<u64> = obs.iter().map(|o| o.image).collect();
    ids.dedup();
    Data {
        camera_toml: sc.ground_camera().camera_file().to_toml_string().unwrap(),
        obs,
        images: ids.len() as u64,
    }
}

/// The rows split into `n` parts of whole images (the attitude term's partition rule), the
/// parts in a shuffled order so the merge order is not the file's.
fn parts(obs: &[Observation], n: usize) -> Vec<Vec<Observation>> {
    let mut out = vec![Vec::new(); n];
    for o in obs {
        out[(o.image as usize * 7 + 3) % n].push(*o);
    }
    out.reverse();
    out
}

fn single(d: &Data, req: &CalibrationRequest) -> Calibration {
    let camera = navcal_io::camera_file::CameraFile::parse(&d.camera_toml, "cam.toml").unwrap();
    let input = InputInfo {
        obs_file: "obs.csv".into(),
        rows: d.obs.len() as u64,
        images: d.images,
        skipped_rows: 0,
        skipped: Vec::new(),
    };
    request::run(req, &camera, None, SliceSource::new(&d.obs), input)
        .unwrap()
        .0
}

fn spec(d: &Data, req: &CalibrationRequest) -> JobSpec {
    JobSpec {
        request: req.clone(),
        skip_bad_rows: false,
        camera_toml: d.camera_toml.clone(),
        camera_origin: "cam.toml".into(),
        from_json: None,
    }
}

fn input(d: &Data, attitudes: bool) -> JobInput {
    JobInput {
        origin: "obs.csv".into(),
        rows: d.obs.len() as u64,
        images: d.images,
        attitudes,
        ..JobInput::default()
    }
}

/// Every estimated value of two calibrations agrees to `tol` relative (mounting angles in
/// degrees, the internal model's values), and so do their verdicts, screenings and (with
/// `same_iterations`) their stages' iteration counts.
fn assert_same(a: &Calibration, b: &Calibration, tol: f64, same_iterations: bool) {
    let close = |x: f64, y: f64, what: &str| {
        assert!(
            (x - y).abs() <= tol * x.abs().max(y.abs()).max(1e-3),
            "{what}: {x} vs {y}"
        )
    };
    let (ea, eb) = (&a.external, &b.external);
    close(ea.pitch_deg, eb.pitch_deg, "pitch");
    close(ea.roll_deg, eb.roll_deg, "roll");
    close(ea.yaw_deg, eb.yaw_deg, "yaw");
    let (va, vb) = (a.internal.values(), b.internal.values());
    assert_eq!(va.len(), vb.len());
    for (k, (x, y)) in va.iter().zip(&vb).enumerate() {
        close(*x, *y, &format!("internal value {k}"));
    }
    let iters = |c: &Calibration| {
        c.stages
            .iter()
            .map(|s| s.summary.iterations)
            .collect::<Vec<_>>()
    };
    if same_iterations {
        assert_eq!(iters(a), iters(b));
    }
    let verdict = |c: &Calibration| c.verdict.as_ref().map(|v| v.status.clone());
    assert_eq!(verdict(a), verdict(b));
    let flagged = |c: &Calibration| c.screening.as_ref().map(|s| s.beyond);
    assert_eq!(flagged(a), flagged(b));
    assert_eq!(a.input.rows, b.input.rows);
}

#[test]
fn a_map_reduce_over_parts_is_the_single_process_calibration() {
    let d = data(80, 11);
    let req = CalibrationRequest {
        centroid_sigma_px: Some(0.3),
        ..CalibrationRequest::default()
    };
    let one = single(&d, &req);
    for n in [1, 3, 7] {
        let (out, passes) =
            run_in_parts(spec(&d, &req), parts(&d.obs, n), input(&d, false)).unwrap();
        assert_same(&one, &out.calibration, 1e-9, true);
        // Every Gauss-Newton iteration is one pass, and the screening two more.
        let iterations: usize = one.stages.iter().map(|s| s.summary.iterations).sum();
        assert!(
            passes >= iterations + 2,
            "{passes} passes, {iterations} iterations"
        );
    }
}

#[test]
fn the_robust_attitude_term_and_levenberg_marquardt_fold_in_parts_too() {
    let d = data(60, 5);
    let req = CalibrationRequest {
        centroid_sigma_px: Some(0.3),
        attitude_sigma_arcsec: Some(3.0),
        robust: "cauchy".into(),
        solver: "levenberg-marquardt".into(),
        ..CalibrationRequest::default()
    };
    let camera = navcal_io::camera_file::CameraFile::parse(&d.camera_toml, "cam.toml").unwrap();
    let prepared = req.prepare(&camera, None).unwrap();
    let mut got = Vec::new();
    let run = prepared
        .run(
            SliceSource::new(&d.obs),
            None,
            &mut |_| Ok(()),
            Some(&mut |c| {
                got.push(*c);
                Ok(())
            }),
        )
        .unwrap();
    let input_info = InputInfo {
        obs_file: "obs.csv".into(),
        rows: d.obs.len() as u64,
        images: d.images,
        skipped_rows: 0,
        skipped: Vec::new(),
    };
    let one = prepared.finish(&run, input_info);
    // One part is the single-process fold exactly, iteration for iteration.
    let (whole, _) = run_in_parts(spec(&d, &req), parts(&d.obs, 1), input(&d, true)).unwrap();
    assert_same(&one, &whole.calibration, 0.0, true);
    let (out, _) = run_in_parts(spec(&d, &req), parts(&d.obs, 4), input(&d, true)).unwrap();
    // The external stage under the attitude term crawls (the mounting is nearly the
    // attitudes' common part), so the merge's rounding moves where its stopping rule fires
    // (23 iterations in one part, 26 in four here): the solution agrees, not the count.
    assert_same(&one, &out.calibration, 1e-8, false);
    let mine = out.attitudes.unwrap();
    assert_eq!(mine.len(), got.len());
    for (a, b) in mine.iter().zip(&got) {
        assert_eq!((a.image, a.rows), (b.image, b.rows));
        for k in 0..3 {
            assert!((a.correction_arcsec[k] - b.correction_arcsec[k]).abs() < 1e-6);
            assert!((a.sigma_arcsec[k] - b.sigma_arcsec[k]).abs() < 1e-9);
        }
    }
}

#[test]
fn the_accumulator_stepped_over_parts_reaches_the_single_process_solution() {
    let d = data(50, 2);
    let req = CalibrationRequest {
        centroid_sigma_px: Some(0.3),
        ..CalibrationRequest::default()
    };
    let one = single(&d, &req);
    let split = parts(&d.obs, 3);
    let mut acc = PassAccumulator::new(spec(&d, &req), "external".into(), None).unwrap();
    for stage in acc.stages() {
        if stage != acc.stage() {
            acc = acc.next_stage(stage.clone()).unwrap();
        }
        for _ in 0..50 {
            let mut whole = acc.empty();
            for p in &split {
                let mut a = acc.empty();
                a.fold(p.clone(), "part").unwrap();
                whole.merge(&a).unwrap();
            }
            acc = whole.step().unwrap();
            if acc.converged().is_some() {
                break;
            }
        }
        assert!(acc.converged().is_some(), "stage {stage} did not stop");
    }
    let e = &one.external;
    let x = acc.x();
    for (k, want) in [e.pitch_deg, e.roll_deg, e.yaw_deg].into_iter().enumerate() {
        assert!((x[k].to_degrees() - want).abs() < 1e-9, "angle {k}");
    }
    let values = one.internal.values();
    for (k, want) in values.iter().enumerate() {
        assert!(
            (x[3 + k] - want).abs() <= 1e-9 * want.abs().max(1e-3),
            "value {k}"
        );
    }
}

#[test]
fn a_job_asked_out_of_turn_says_so() {
    let d = data(60, 3);
    let req = CalibrationRequest::default();
    let folder = navcal_pipeline::job::PartFolder::new(spec(&d, &req)).unwrap();
    let (_, prepared) = folder.spec().prepare().unwrap();
    let mut job = navcal_pipeline::job::CalibrationJob::start(prepared, input(&d, false)).unwrap();
    let e = job.absorb(Default::default()).unwrap_err().to_string();
    assert!(e.contains("no pass is waiting"), "{e}");
    assert!(matches!(
        job.need().unwrap(),
        navcal_pipeline::job::Need::Pass(_)
    ));
    let e = job.need().unwrap_err().to_string();
    assert!(e.contains("absorb the part"), "{e}");
    // Dropped with a pass outstanding: the worker ends (the test would hang otherwise).
    drop(job);
    // Attitudes need the attitude term, before any pass.
    let (_, prepared) = folder.spec().prepare().unwrap();
    let e = navcal_pipeline::job::CalibrationJob::start(prepared, input(&d, true))
        .unwrap_err()
        .to_string();
    assert!(e.contains("attitude term"), "{e}");
}
