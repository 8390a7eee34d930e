//! End-to-end checks through the real `navcal` binary: simulate → calibrate → los recovers a
//! known calibration; every bad input ends with a non-zero exit and a message that says what
//! and where; a calibration JSON round-trips; `--checkpoint` resumes after a kill to the
//! identical result.

mod common;
use common::{fails_with, navcal, ok, s};

use std::path::{Path, PathBuf};

use navcal_io::calib_file::Calibration;
use navcal_sim::simulate::Truth;

/// A small scenario (few images, small catalog: fast) written to `dir`.
fn small_scenario(dir: &Path, images: usize, noise: bool) -> PathBuf {
    let (c, a) = if noise { (0.3, 3.0) } else { (0.0, 0.0) };
    let text = format!(
        "seed = 7\nimages = {images}\n[catalog]\ncount = 400000\n[noise]\ncentroid_sigma_px = {c}\nattitude_sigma_arcsec = {a}\n[check]\nimages = 20\n"
    );
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn simulate(dir: &Path, images: usize, noise: bool) -> PathBuf {
    let sc = small_scenario(dir, images, noise);
    let out = dir.join("sim");
    ok(&["simulate", s(&sc), "--out", s(&out)]);
    out
}

#[test]
fn simulate_calibrate_los_recovers_a_noise_free_calibration() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 300, false);
    let calib = tmp.path().join("calib.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&calib),
    ]);
    // Pixels over the detector, through `los`, against the true line of sight.
    let pixels = tmp.path().join("pixels.csv");
    let mut text = String::from("s,l\n");
    for l in [0.0, 100.5, 255.5, 400.0, 511.0] {
        for sm in [0.0, 77.25, 255.5, 300.0, 511.0] {
            text.push_str(&format!("{sm},{l}\n"));
        }
    }
    std::fs::write(&pixels, text).unwrap();
    let o = ok(&["los", "--calib", s(&calib), "--pixels", s(&pixels)]);
    let out = String::from_utf8(o.stdout).unwrap();
    let mut lines = out.lines();
    assert_eq!(lines.next(), Some("s,l,x,y,z"));
    let truth = Truth::read(&sim.join("truth.json")).unwrap();
    let mt = truth.true_mounting().matrix().transpose();
    let mut n = 0;
    for line in lines {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(f.len(), 5);
        // At least 15 significant digits.
        let z_text = line.split(',').nth(4).unwrap();
        assert!(
            z_text
                .trim_start_matches('-')
                .replace(['.', 'e', '-', '+'], "")
                .len()
                >= 15,
            "{line}"
        );
        let u = nalgebra::Vector3::new(f[2], f[3], f[4]);
        assert!((u.norm() - 1.0).abs() < 1e-14);
        use navcal_models::CameraModel;
        let v = mt * truth.true_camera.line_of_sight(f[0], f[1]);
        let err = u.cross(&v).norm().atan2(u.dot(&v)).to_degrees() * 3600.0;
        assert!(err < 1e-4, "pixel ({}, {}): {err} arcsec", f[0], f[1]);
        n += 1;
    }
    assert_eq!(n, 25);
    // The inertial frame: a quaternion column set rotates the same answer by A(q)ᵀ.
    let pq = tmp.path().join("pixq.csv");
    std::fs::write(&pq, "s,l,q0,q1,q2,q3\n10,20,1,0,0,0\n10,20,0,1,0,0\n").unwrap();
    let o = ok(&[
        "los",
        "--calib",
        s(&calib),
        "--pixels",
        s(&pq),
        "--frame",
        "inertial",
    ]);
    let rows: Vec<Vec<f64>> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // q = (0,1,0,0) is 180° about x: A = diag(1,-1,-1).
    approx::assert_relative_eq!(rows[1][2], rows[0][2], epsilon = 1e-15);
    approx::assert_relative_eq!(rows[1][3], -rows[0][3], epsilon = 1e-15);
    approx::assert_relative_eq!(rows[1][4], -rows[0][4], epsilon = 1e-15);

    // `evaluate` agrees: the calibration is essentially exact.
    let o = ok(&[
        "evaluate",
        "--calib",
        s(&calib),
        "--truth",
        s(&sim.join("truth.json")),
        "--check",
        s(&sim.join("check.csv")),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["map"]["max_arcsec"].as_f64().unwrap() < 1e-4, "{v}");
}

#[test]
fn calibration_json_round_trips() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 120, true);
    for (scheme, model) in [
        ("stepwise", "polynomial"),
        ("joint", "strict"),
        ("internal-only", "pinhole"),
    ] {
        let calib = tmp.path().join(format!("{scheme}.json"));
        ok(&[
            "calibrate",
            "--camera",
            s(&sim.join("camera.toml")),
            "--obs",
            s(&sim.join("obs.csv")),
            "--out",
            s(&calib),
            "--scheme",
            scheme,
            "--model",
            model,
            "--solver",
            "lm",
        ]);
        let c = Calibration::read(&calib).unwrap();
        assert_eq!(c.scheme, scheme);
        assert_eq!(c.internal.kind(), model);
        let again = tmp.path().join("again.json");
        c.write(&again).unwrap();
        let c2 = Calibration::read(&again).unwrap();
        assert_eq!(c.internal.values(), c2.internal.values());
        assert_eq!(c.external, c2.external);
        assert_eq!(
            std::fs::read_to_string(&calib).unwrap(),
            std::fs::read_to_string(&again).unwrap()
        );
    }
}

#[test]
fn external_only_from_an_earlier_calibration() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 150, true);
    let first = tmp.path().join("first.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&first),
    ]);
    let second = tmp.path().join("second.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&second),
        "--scheme",
        "external-only",
        "--from",
        s(&first),
    ]);
    let a = Calibration::read(&first).unwrap();
    let b = Calibration::read(&second).unwrap();
    // Same data, same internal model: the angles barely move.
    assert_eq!(a.internal.values(), b.internal.values());
    assert!((a.external.pitch_deg - b.external.pitch_deg).abs() < 1e-3);
}

#[test]
fn bad_inputs_fail_with_what_and_where() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 60, true);
    let camera = sim.join("camera.toml");
    let obs = sim.join("obs.csv");
    let out = tmp.path().join("out.json");
    let cal = |cam: &Path, o: &Path, needles: &[&str]| {
        fails_with(
            &[
                "calibrate",
                "--camera",
                s(cam),
                "--obs",
                s(o),
                "--out",
                s(&out),
            ],
            needles,
        )
    };
    // Missing file.
    cal(&tmp.path().join("nope.toml"), &obs, &["nope.toml"]);
    cal(&camera, &tmp.path().join("nope.csv"), &["nope.csv"]);
    // Bad TOML, a misspelled key, a missing key.
    let cam_text = std::fs::read_to_string(&camera).unwrap();
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "[detector\nwidth = 512\n").unwrap();
    cal(&bad, &obs, &["bad.toml:1"]);
    std::fs::write(&bad, cam_text.replace("focal_mm", "focal_mmm")).unwrap();
    cal(&bad, &obs, &["bad.toml", "focal_mmm"]);
    let no_width: String = cam_text
        .lines()
        .filter(|l| !l.starts_with("width"))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&bad, no_width).unwrap();
    cal(&bad, &obs, &["bad.toml", "width"]);

    // CSV problems, each on line 3 (the second data row).
    let text = std::fs::read_to_string(&obs).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let header: Vec<String> = lines[0].split(',').map(String::from).collect();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let with_field = |name: &str, value: &str| {
        let mut ls = lines.clone();
        let mut f: Vec<String> = ls[2].split(',').map(String::from).collect();
        f[col(name)] = value.to_string();
        ls[2] = f.join(",");
        ls.join("\n") + "\n"
    };
    let bad_csv = tmp.path().join("bad.csv");
    let s_col = format!("{}", col("s") + 1);
    for (field, value, needles) in [
        ("s", "abc", vec!["bad.csv:3:", "`s`", "abc"]),
        ("s", "NaN", vec!["bad.csv:3:", "`s`"]),
        ("l", "inf", vec!["bad.csv:3:", "`l`"]),
        ("s", "600", vec!["bad.csv:3", "off the"]),
        ("q0", "1.5", vec!["bad.csv:3", "quaternion"]),
    ] {
        std::fs::write(&bad_csv, with_field(field, value)).unwrap();
        cal(&camera, &bad_csv, &needles);
    }
    std::fs::write(&bad_csv, with_field("s", "abc")).unwrap();
    cal(&camera, &bad_csv, &[&format!("bad.csv:3:{s_col}")]);
    // A missing column and a short row.
    let dec = col("dec_deg");
    let no_dec: String = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l
                .split(',')
                .enumerate()
                .filter(|(i, _)| *i != dec)
                .map(|x| x.1)
                .collect();
            f.join(",") + "\n"
        })
        .collect();
    std::fs::write(&bad_csv, no_dec).unwrap();
    cal(&camera, &bad_csv, &["bad.csv", "dec_deg"]);
    lines[3] = "1,2,3".into();
    std::fs::write(&bad_csv, lines.join("\n") + "\n").unwrap();
    cal(&camera, &bad_csv, &["bad.csv:4", "fields"]);
    // Too few stars for the parameters asked (20 polynomial coefficients from 3 stars).
    let few: String = text.lines().take(4).map(|l| format!("{l}\n")).collect();
    std::fs::write(&bad_csv, few).unwrap();
    cal(&camera, &bad_csv, &["too few"]);
    // Bad flags.
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&obs),
            "--out",
            s(&out),
            "--scheme",
            "sideways",
        ],
        &["sideways"],
    );
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&obs),
            "--out",
            s(&out),
            "--degree",
            "9",
        ],
        &["degree"],
    );
    // `los` with a missing quaternion for the inertial frame, and a broken calibration.
    let calib = tmp.path().join("calib.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&calib),
    ]);
    let px = tmp.path().join("px.csv");
    std::fs::write(&px, "s,l\n1,2\n").unwrap();
    fails_with(
        &[
            "los",
            "--calib",
            s(&calib),
            "--pixels",
            s(&px),
            "--frame",
            "inertial",
        ],
        &["px.csv"],
    );
    std::fs::write(&px, "s,l\n1,x\n").unwrap();
    fails_with(
        &["los", "--calib", s(&calib), "--pixels", s(&px)],
        &["px.csv:2"],
    );
    let broken = tmp.path().join("broken.json");
    std::fs::write(&broken, "{\"format\": \"navcal-calibration\",").unwrap();
    fails_with(
        &["los", "--calib", s(&broken), "--pixels", s(&px)],
        &["broken.json"],
    );
}

fn calibrate_args<'a>(sim: &'a Path, out: &'a Path, ckpt: &'a Path) -> Vec<String> {
    [
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(out),
        "--attitude-sigma-arcsec",
        "3",
        "--centroid-sigma-px",
        "0.3",
        "--checkpoint",
        s(ckpt),
    ]
    .iter()
    .map(|v| v.to_string())
    .collect()
}

#[test]
fn checkpoint_resumes_after_a_kill_to_the_identical_result() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 400, true);
    // Uninterrupted reference.
    let reference = tmp.path().join("ref.json");
    let a = calibrate_args(&sim, &reference, &tmp.path().join("ck-ref"));
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    // Killed right after its 1st, 2nd, 3rd save, then resumed.
    for k in 1..=3 {
        let out = tmp.path().join(format!("out{k}.json"));
        let ck = tmp.path().join(format!("ck{k}"));
        let args = calibrate_args(&sim, &out, &ck);
        let o = navcal()
            .args(&args)
            .env("NAVCAL_CHECKPOINT_ABORT_AFTER", k.to_string())
            .output()
            .unwrap();
        assert!(!o.status.success(), "run {k} should have been killed");
        assert!(!out.exists());
        let o = ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(String::from_utf8_lossy(&o.stderr).contains("resuming"));
        let a = Calibration::read(&reference).unwrap();
        let b = Calibration::read(&out).unwrap();
        assert_eq!(
            a.internal.values(),
            b.internal.values(),
            "kill after save {k}"
        );
        assert_eq!(a.external, b.external);
        assert_eq!(
            serde_json::to_value(&a.stages).unwrap(),
            serde_json::to_value(&b.stages).unwrap()
        );
    }
    // A checkpoint of another run is refused.
    let other = tmp.path().join("other.json");
    let mut args = calibrate_args(&sim, &other, &tmp.path().join("ck1"));
    args.extend(["--robust".to_string(), "huber".to_string()]);
    fails_with(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        &["different run"],
    );
}

#[test]
fn checkpoint_survives_sigkill_part_way() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 1500, true);
    let reference = tmp.path().join("ref.json");
    let a = calibrate_args(&sim, &reference, &tmp.path().join("ck-ref"));
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let out = tmp.path().join("out.json");
    let ck = tmp.path().join("ck");
    let args = calibrate_args(&sim, &out, &ck);
    let mut child = navcal().args(&args).spawn().unwrap();
    // Kill as soon as the first state is on disk (or let it finish if it is faster).
    let state = ck.join("state.json");
    let t0 = std::time::Instant::now();
    while !state.exists() && t0.elapsed().as_secs() < 60 {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let _ = child.kill(); // SIGKILL on Unix
    let _ = child.wait();
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let a = Calibration::read(&reference).unwrap();
    let b = Calibration::read(&out).unwrap();
    assert_eq!(a.internal.values(), b.internal.values());
    assert_eq!(a.external, b.external);
}

/// `navcal compare` through the binary on a small matrix: the joint strict solve's
/// condition number is ≥ 1e4 × the stepwise one's and table 1's pairs are named, in the
/// markdown table it writes; a config with an unknown key is refused naming the file.
#[test]
fn compare_command_writes_the_table_and_names_table_one_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("small.toml");
    std::fs::write(
        &cfg,
        r#"
name = "small"
runs = 1
pairs = [["pitch", "x0"], ["roll", "y0"]]

[scenario]
seed = 11
images = 120
[scenario.check]
images = 20

[[matrix]]
schemes = ["stepwise", "joint"]
models = ["strict"]
solvers = ["gauss-newton", "lm"]
fix = ["phi", "omega", "kappa", "scale", "p1", "p2"]
tag = "table-1 set"
"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    ok(&[
        "compare",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let report: navcal_lab::compare::CompareReport =
        navcal_io::nonfinite::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap())
            .unwrap();
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(md.contains("pitch~x0") && md.contains("roll~y0"), "{md}");
    let kappa = |label: &str| {
        let c = report
            .result(label)
            .unwrap_or_else(|| panic!("{label} not in {md}"));
        c.max_start_scaled_condition.max(c.max_scaled_condition)
    };
    // Where the joint solve starts (the ground values) against the stepwise solve of the
    // same parameters anywhere.
    let joint = report
        .result("joint · strict · lm · table-1 set")
        .unwrap()
        .max_start_scaled_condition;
    let step = kappa("stepwise · strict · gauss-newton · table-1 set");
    assert!(joint >= 1e4 * step, "joint κ {joint:e}, stepwise {step:e}");
    let (_, top) = &report
        .result("joint · strict · lm · table-1 set")
        .unwrap()
        .start_top_correlations;
    for (a, b) in [("pitch", "x0"), ("roll", "y0")] {
        assert!(
            top.iter().any(|c| c.a == a && c.b == b),
            "{a}~{b} not among the most correlated pairs of the joint solve"
        );
    }

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nruns = 1\nnot_a_key = 3\n").unwrap();
    fails_with(
        &[
            "compare",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["bad.toml", "not_a_key"],
    );
}

/// A corrupt Arrow file on which arrow-ipc's decoder panics (found by corrupting a real file
/// with a fixed recipe until the reader reports a caught decoder panic) ends through the
/// binary like any bad input: exit 1, one error naming the file, no "internal error" line.
#[test]
fn arrow_file_that_panics_the_decoder_is_a_clean_error() {
    use navcal_io::observations::arrow::ArrowObservationFile;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    ok(&["bench", "--generate", d, "--rows", "2000"]);
    let csv = dir.path().join("obs.csv");
    let camera = dir.path().join("camera.toml");
    let good = dir.path().join("obs.arrow");
    ok(&[
        "convert",
        csv.to_str().unwrap(),
        good.to_str().unwrap(),
        "--camera",
        camera.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&good).unwrap();
    let bad = dir.path().join("mangled.arrow");
    // Bursts of pseudo-random bytes (a fixed LCG), as in adapters/tests/arrow.rs.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1);
        state >> 33
    };
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut found = false;
    for _ in 0..2000 {
        let mut b = bytes.clone();
        for _ in 0..4 {
            let i = next() as usize % b.len();
            b[i] = next() as u8;
        }
        std::fs::write(&bad, &b).unwrap();
        let detector = navcal_models::frames::paper_detector();
        let r = ArrowObservationFile::open(&bad, detector).and_then(|f| f.read_all());
        if let Err(e) = r {
            let msg = e.to_string();
            if msg.contains("corrupt metadata") || msg.contains("corrupt record batch") {
                found = true;
                break;
            }
        }
    }
    std::panic::set_hook(hook);
    assert!(found, "no corruption made the decoder panic");
    let out = dir.path().join("calib.json");
    fails_with(
        &[
            "calibrate",
            "--camera",
            camera.to_str().unwrap(),
            "--obs",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["mangled.arrow", "corrupt"],
    );
}
