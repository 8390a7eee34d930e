//! What the second newcomer trial (issue 27, session 10) tripped on, through the binary: one
//! range in one message whichever side a value falls, options that silently did nothing or
//! took absurd values, advice that pointed the wrong way, and one-line config errors.

mod common;
use common::{exits_with, fails_with, ok, s, stderr};

use std::path::{Path, PathBuf};

/// A small noisy simulation in `dir/sim`.
fn simulate(dir: &Path) -> PathBuf {
    let sc = dir.join("scenario.toml");
    std::fs::write(
        &sc,
        "seed = 5\nimages = 200\n[catalog]\ncount = 400000\n[noise]\ncentroid_sigma_px = 0.3\nattitude_sigma_arcsec = 3.0\n[check]\nimages = 10\n",
    )
    .unwrap();
    let out = dir.join("sim");
    ok(&["simulate", s(&sc), "--out", s(&out)]);
    out
}

#[test]
fn zero_and_minus_one_get_one_range_in_one_message() {
    let wcs = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../adapters/interop/tests/data/astrometry_net/test01.wcs"
    );
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/experiments/compare-paper.toml"
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "extract",
                "--camera",
                "c.toml",
                "--out",
                "x.csv",
                "i.fits",
                "--min-area",
            ],
            "1 or more",
        ),
        (
            vec![
                "extract",
                "--camera",
                "c.toml",
                "--out",
                "x.csv",
                "i.fits",
                "--background-tile",
            ],
            "8 or more",
        ),
        (vec!["compare", config, "--runs"], "1 or more"),
        (vec!["experiment", "thermal", "--runs"], "1 or more"),
        (
            vec![
                "identify",
                "--camera",
                "c.toml",
                "--stars",
                "s.csv",
                "--catalog",
                "synthetic",
                "--out",
                "o.csv",
                "--min-stars",
            ],
            "3 or more",
        ),
        (
            vec![
                "import",
                "wcs",
                wcs,
                "--out",
                "w.json",
                "--pixel-pitch-mm",
                "0.005",
                "--height",
                "960",
                "--width",
            ],
            "1 or more",
        ),
    ];
    for (args, range) in cases {
        for value in ["0", "-1"] {
            let mut a = args.clone();
            a.push(value);
            let flag = args.last().unwrap();
            let err = fails_with(
                &a,
                &[&format!("{flag} {value}: must be a whole number, {range}")],
            );
            assert_eq!(err.lines().count(), 1, "{err}");
        }
    }
}

#[test]
fn absurd_values_are_refused_naming_their_range() {
    let identify = |flag: &str, value: &str, words: &str| {
        fails_with(
            &[
                "identify",
                "--camera",
                "none.toml",
                "--stars",
                "none.csv",
                "--catalog",
                "synthetic",
                "--out",
                "o.csv",
                flag,
                value,
            ],
            &[words],
        )
    };
    identify("--epoch", "-5000", "[1800, 2300]");
    identify("--mag-limit", "99", "[-2, 25]");
    let calibrate = |extra: &[&str], words: &str| {
        let mut a = vec![
            "calibrate",
            "--camera",
            "none.toml",
            "--obs",
            "none.csv",
            "--out",
            "c.json",
        ];
        a.extend_from_slice(extra);
        fails_with(&a, &[words])
    };
    calibrate(
        &["--threads", "100000"],
        "--threads 100000: must be a whole number from 0 to 1024",
    );
    calibrate(
        &["--robust", "cauchy", "--robust-k", "0.01"],
        "from 0.5 to 50 robust standard deviations",
    );
    // Extraction and identification flags with --obs did nothing, silently.
    let err = calibrate(
        &["--psf-sigma-px", "1.5", "--mag-limit", "8"],
        "only go with --images",
    );
    assert!(
        err.contains("--psf-sigma-px") && err.contains("--mag-limit"),
        "{err}"
    );
    calibrate(
        &["--psf-sigma-px", "1.5"],
        "--psf-sigma-px only goes with --images",
    );
}

#[test]
fn a_config_error_is_one_line_naming_line_and_column() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "seed = 11\nimages = \"x\"\n").unwrap();
    let err = fails_with(
        &["simulate", s(&bad), "--out", s(&tmp.path().join("o"))],
        &[
            "bad.toml",
            "line 2, column 10 (`images = \"x\"`): invalid type",
        ],
    );
    assert_eq!(err.lines().count(), 1, "{err}");
}

#[test]
fn advice_points_at_the_likely_cause() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let obs = sim.join("obs.csv");
    // A pixel pitch in µm where mm belong: the camera file, not an outlier.
    let camera = std::fs::read_to_string(sim.join("camera.toml")).unwrap();
    let cam21 = tmp.path().join("cam21.toml");
    std::fs::write(
        &cam21,
        camera.replace("pixel_pitch_mm = 0.021", "pixel_pitch_mm = 21"),
    )
    .unwrap();
    let err = fails_with(
        &[
            "calibrate",
            "--camera",
            s(&cam21),
            "--obs",
            s(&obs),
            "--out",
            s(&tmp.path().join("c.json")),
        ],
        &["cam21.toml looks wrong", "fix the camera file first"],
    );
    let last = err.lines().last().unwrap();
    assert!(!last.contains("rerun with `--robust cauchy`"), "{last}");
    assert_eq!(err.matches("21000.0000 µm").count(), 1, "said once: {err}");
    // Rows' own σ's without the attitude term: the residuals are ~5x them, and the warning
    // names the unmodelled attitude error, not outliers.
    let text = std::fs::read_to_string(&obs).unwrap();
    let mut lines = text.lines();
    let mut with_sigmas = format!("{},sigma_s,sigma_l\n", lines.next().unwrap());
    for l in lines {
        with_sigmas.push_str(&format!("{l},0.3,0.3\n"));
    }
    let sig = tmp.path().join("obs-sigmas.csv");
    std::fs::write(&sig, with_sigmas).unwrap();
    let o = exits_with(
        &[
            "calibrate",
            "--camera",
            s(&sim.join("camera.toml")),
            "--obs",
            s(&sig),
            "--out",
            s(&tmp.path().join("c2.json")),
            "--centroid-sigma-from-file",
        ],
        0,
        &["without --attitude-sigma-arcsec each image's attitude error stays in the residuals"],
    );
    assert!(!stderr(&o).contains("outliers?"), "{}", stderr(&o));
    // With the attitude term the same rows whiten to ~1: no such warning.
    let o = exits_with(
        &[
            "calibrate",
            "--camera",
            s(&sim.join("camera.toml")),
            "--obs",
            s(&sig),
            "--out",
            s(&tmp.path().join("c3.json")),
            "--centroid-sigma-from-file",
            "--attitude-sigma-arcsec",
            "3",
        ],
        0,
        &[],
    );
    assert!(!stderr(&o).contains("the residuals are"), "{}", stderr(&o));
}

/// The rendered small field (0.29° across): its camera, attitudes and extracted stars.
fn rendered(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../adapters/images/configs/render-small.toml"
    );
    let out = dir.join("render");
    ok(&["render", config, "--out", s(&out)]);
    let stars = dir.join("stars.csv");
    ok(&[
        "extract",
        "--camera",
        s(&out.join("camera.toml")),
        "--out",
        s(&stars),
        s(&out),
    ]);
    (out.join("camera.toml"), out.join("attitude.csv"), stars)
}

#[test]
fn lost_in_space_against_a_database_of_another_field_says_so_and_writes_its_report() {
    let tmp = tempfile::tempdir().unwrap();
    let (camera, _, stars) = rendered(tmp.path());
    let db = tmp.path().join("wide.lis");
    ok(&[
        "lis-db",
        "build",
        "--catalog",
        "synthetic",
        "--fov-deg",
        "8..16",
        "--mag-limit",
        "6",
        "--out",
        s(&db),
    ]);
    let out = tmp.path().join("ident.csv");
    let report = tmp.path().join("ident.identify.csv");
    let err = fails_with(
        &[
            "identify",
            "--camera",
            s(&camera),
            "--stars",
            s(&stars),
            "--catalog",
            "synthetic",
            "--lis-db",
            s(&db),
            "--out",
            s(&out),
        ],
        &[
            "horizontal field is 0.29",
            "outside the database's 8..16°",
            "--fov-deg 0.2",
            "solved none of the 4 images",
        ],
    );
    // Said once: the warning, then an error that points at it.
    assert_eq!(err.matches("horizontal field is").count(), 1, "{err}");
    assert!(err.contains(&report.display().to_string()), "{err}");
    // The report is written (it says why, image by image); the observations are not.
    let text = std::fs::read_to_string(&report).unwrap();
    assert_eq!(text.lines().count(), 5, "{text}");
    assert!(!out.exists());
}

#[test]
fn stars_off_the_detector_are_refused_naming_their_line() {
    let tmp = tempfile::tempdir().unwrap();
    let (camera, attitude, stars) = rendered(tmp.path());
    let text = std::fs::read_to_string(&stars).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let s_col = lines[0].split(',').position(|c| c == "s").unwrap();
    let mut row: Vec<String> = lines[2].split(',').map(String::from).collect();
    row[s_col] = "9999".into();
    lines[2] = row.join(",");
    let edited = tmp.path().join("edited.csv");
    std::fs::write(&edited, lines.join("\n") + "\n").unwrap();
    fails_with(
        &[
            "identify",
            "--camera",
            s(&camera),
            "--stars",
            s(&edited),
            "--attitude",
            s(&attitude),
            "--catalog",
            "synthetic",
            "--out",
            s(&tmp.path().join("o.csv")),
        ],
        &[
            "edited.csv:3",
            "s = 9999 is off the camera's 512 x 512 detector",
        ],
    );
}

#[test]
fn a_start_from_a_calibration_with_a_dependence_says_what_it_drops() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::write(
        d.join("s.toml"),
        "images = 200\n[check]\nimages = 0\n[drift]\ntemp_amplitude_k = 10.0\nfocal_um_per_k = 200.0\nmounting_amplitude_arcsec = [20.0, 15.0, 10.0]\n",
    )
    .unwrap();
    let sim = d.join("sim");
    ok(&["simulate", s(&d.join("s.toml")), "--out", s(&sim)]);
    let obs = sim.join("obs.csv");
    let first = d.join("c.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&obs),
        "--out",
        s(&first),
        "--model",
        "strict",
        "--centroid-sigma-px",
        "0.3",
        "--attitude-sigma-arcsec",
        "3",
    ]);
    let camera = std::fs::read_to_string(sim.join("camera.toml")).unwrap();
    let plain = d.join("plain.toml");
    std::fs::write(&plain, &camera[..camera.find("[dependence]").unwrap()]).unwrap();
    let o = exits_with(
        &[
            "calibrate",
            "--camera",
            s(&plain),
            "--from",
            s(&first),
            "--obs",
            s(&obs),
            "--out",
            s(&d.join("c2.json")),
            "--model",
            "strict",
        ],
        0,
        &[
            "c.json has a dependence (pitch.cos1",
            "f.temp1) that the camera file does not declare",
            "estimates constants",
        ],
    );
    // The same camera file with its dependence: nothing dropped, nothing said.
    let o2 = exits_with(
        &[
            "calibrate",
            "--camera",
            s(&sim.join("camera.toml")),
            "--from",
            s(&first),
            "--obs",
            s(&obs),
            "--out",
            s(&d.join("c3.json")),
            "--model",
            "strict",
        ],
        0,
        &[],
    );
    assert!(!stderr(&o2).contains("has a dependence"), "{}", stderr(&o2));
    drop(o);
}

#[test]
fn convert_says_what_it_reads_and_los_names_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let parquet = tmp.path().join("obs.parquet");
    ok(&["convert", s(&sim.join("obs.csv")), s(&parquet)]);
    // A Parquet input was read as CSV and refused for "missing required columns".
    let err = fails_with(
        &["convert", s(&parquet), s(&tmp.path().join("o.arrow"))],
        &["obs.parquet is a Parquet file: convert reads a CSV observation file"],
    );
    assert!(!err.contains("missing required columns"), "{err}");
    assert!(!tmp.path().join("o.arrow").exists());

    // A calibration with a time and a temperature dependence: --temp-c given, `t` missing.
    let d = tmp.path();
    std::fs::write(
        d.join("drift.toml"),
        "images = 200\n[check]\nimages = 0\n[drift]\ntemp_amplitude_k = 10.0\nfocal_um_per_k = 200.0\nmounting_amplitude_arcsec = [20.0, 15.0, 10.0]\n",
    )
    .unwrap();
    let drift = d.join("drift");
    ok(&["simulate", s(&d.join("drift.toml")), "--out", s(&drift)]);
    let calib = d.join("c.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&drift.join("camera.toml")),
        "--obs",
        s(&drift.join("obs.csv")),
        "--out",
        s(&calib),
        "--model",
        "strict",
    ]);
    let px = d.join("px.csv");
    std::fs::write(&px, "s,l\n100,100\n").unwrap();
    let err = fails_with(
        &[
            "los",
            "--calib",
            s(&calib),
            "--pixels",
            s(&px),
            "--temp-c",
            "25",
        ],
        &["the row has no `t`", "or `los --t SECONDS`"],
    );
    assert!(!err.contains("--temp-c`"), "{err}");
    for absurd in ["-500", "1e6"] {
        fails_with(
            &[
                "los",
                "--calib",
                s(&calib),
                "--pixels",
                s(&px),
                "--t",
                "0",
                "--temp-c",
                absurd,
            ],
            &[
                &format!("--temp-c {}", absurd.parse::<f64>().unwrap()),
                "from -273.15 to 1000 °C",
            ],
        );
    }
    let o = ok(&[
        "los",
        "--calib",
        s(&calib),
        "--pixels",
        s(&px),
        "--t",
        "0",
        "--temp-c",
        "25",
    ]);
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 2);
}

/// The third trial (session 11): a tracker started from another camera, an unbounded
/// tolerance and round count, a --to that contradicts the file name, σ's far too large.
#[test]
fn third_trial_findings() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let (camera, obs) = (sim.join("camera.toml"), sim.join("obs.csv"));
    // A start calibration of another detector.
    let other = tmp.path().join("other.toml");
    let text = std::fs::read_to_string(&camera).unwrap();
    std::fs::write(&other, text.replace("width = 512", "width = 1024")).unwrap();
    let other_obs = tmp.path().join("other.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&other_obs),
    ]);
    fails_with(
        &[
            "track",
            "--camera",
            s(&other),
            "--obs",
            s(&obs),
            "--start",
            s(&other_obs),
            "--out",
            s(&tmp.path().join("t.csv")),
        ],
        &[
            "--start",
            "its detector (512 x 512",
            "differs from the camera file's (1024 x 512",
        ],
    );
    fails_with(
        &[
            "identify",
            "--camera",
            "c.toml",
            "--stars",
            "s.csv",
            "--attitude",
            "a.csv",
            "--catalog",
            "synthetic",
            "--out",
            "o.csv",
            "--tolerance-px",
            "1e9",
        ],
        &["from 0 to 100 pixels"],
    );
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&obs),
            "--out",
            s(&tmp.path().join("x.json")),
            "--scheme",
            "stepwise-x1000",
        ],
        &["stepwise-xN (N from 1 to 100)"],
    );
    let err = fails_with(
        &[
            "convert",
            s(&obs),
            s(&tmp.path().join("x.parquet")),
            "--to",
            "arrow",
        ],
        &["--to arrow would write Arrow IPC under a name that says parquet"],
    );
    assert!(!tmp.path().join("x.parquet").exists(), "{err}");
    let o = exits_with(
        &[
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&obs),
            "--out",
            s(&tmp.path().join("big.json")),
            "--centroid-sigma-px",
            "300",
        ],
        0,
        &["the σ's are too large"],
    );
    drop(o);
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&obs),
            "--out",
            s(&tmp.path().join("k.json")),
            "--robust",
            "cauchy",
            "--robust-k",
            "0",
        ],
        &["--robust-k 0: must be from 0.5 to 50"],
    );
}

#[test]
fn nothing_identified_still_writes_the_report_that_says_why() {
    let tmp = tempfile::tempdir().unwrap();
    let (camera, attitude, stars) = rendered(tmp.path());
    let out = tmp.path().join("i.csv");
    let report = tmp.path().join("i.identify.csv");
    // Another catalog (seed 7) than the one rendered: no image matches.
    let err = fails_with(
        &[
            "identify",
            "--camera",
            s(&camera),
            "--stars",
            s(&stars),
            "--attitude",
            s(&attitude),
            "--catalog",
            "synthetic:7",
            "--out",
            s(&out),
        ],
        &[
            "no star was identified in the 4 images",
            "each image's reason is in",
        ],
    );
    assert!(err.contains(&report.display().to_string()), "{err}");
    assert_eq!(std::fs::read_to_string(&report).unwrap().lines().count(), 5);
    assert!(!out.exists());
}

#[test]
fn lost_in_space_flags_with_attitudes_and_directories_as_files_are_said_plainly() {
    let tmp = tempfile::tempdir().unwrap();
    let (camera, attitude, stars) = rendered(tmp.path());
    for flag in [
        ["--fov-deg", "8..16"],
        ["--lis-mag-limit", "9"],
        ["--false-match-threshold", "1e-6"],
    ] {
        let o = exits_with(
            &[
                "identify",
                "--camera",
                s(&camera),
                "--stars",
                s(&stars),
                "--attitude",
                s(&attitude),
                "--catalog",
                "synthetic",
                "--out",
                s(&tmp.path().join("o.csv")),
                flag[0],
                flag[1],
            ],
            2,
            &["cannot be used with", "--attitude"],
        );
        drop(o);
    }
    // A directory as the camera file.
    let err = fails_with(
        &[
            "calibrate",
            "--camera",
            s(tmp.path()),
            "--obs",
            s(&stars),
            "--out",
            s(&tmp.path().join("c.json")),
        ],
        &["it is a directory, not a file"],
    );
    assert!(!err.contains("os error 21"), "{err}");
    // A directory as the output: the reason once.
    let err = fails_with(
        &[
            "extract",
            "--camera",
            s(&camera),
            "--out",
            s(tmp.path()),
            s(&tmp.path().join("render")),
        ],
        &["it is a directory, not a file"],
    );
    assert_eq!(err.matches("directory").count(), 1, "{err}");
    fails_with(
        &[
            "track",
            "--camera",
            s(&camera),
            "--obs",
            s(&stars),
            "--out",
            s(&tmp.path().join("t.csv")),
            "--lambda",
            "0",
        ],
        &["--lambda 0: must be in (0, 1]"],
    );
}

#[test]
fn import_wcs_holds_the_solution_to_its_own_image_size_and_pitch_units() {
    let tmp = tempfile::tempdir().unwrap();
    let wcs = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../adapters/interop/tests/data/astrometry_net/test01.wcs"
    );
    let out = tmp.path().join("w.json");
    fails_with(
        &[
            "import",
            "wcs",
            wcs,
            "--pixel-pitch-mm",
            "0.00465",
            "--width",
            "640",
            "--height",
            "480",
            "--out",
            s(&out),
        ],
        &["a 1280 x 960 px image (IMAGEW, IMAGEH), the detector given is 640 x 480 px"],
    );
    fails_with(
        &[
            "import",
            "wcs",
            wcs,
            "--pixel-pitch-mm",
            "4.65",
            "--out",
            s(&out),
        ],
        &[
            "--pixel-pitch-mm 4.65 is 4650 µm",
            "0.00465 for 4.65 µm pixels",
        ],
    );
    assert!(!out.exists());
    ok(&[
        "import",
        "wcs",
        wcs,
        "--pixel-pitch-mm",
        "0.00465",
        "--max-error-px",
        "0.05",
        "--out",
        s(&out),
    ]);
}
