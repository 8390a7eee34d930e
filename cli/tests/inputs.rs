//! Inputs through the real `navcal` binary (docs/spec.md §8–§10): the detector's physical
//! extent, attitudes compared up to normalisation and sign, contradictory and negative flag
//! values, the kind of a file given in the wrong place, skipped bad rows, row order, and
//! outputs that appear only when complete.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(args)
        .output()
        .expect("navcal runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(o.status.success(), "navcal {args:?} failed: {}", stderr(&o));
    o
}

/// Exit status 1 (an error navcal reports, docs/spec.md §10), no panic, and stderr has every
/// one of `needles`.
fn fails_with(args: &[&str], needles: &[&str]) -> String {
    let o = run(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "exit status of {args:?}: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("internal error"),
        "{err}"
    );
    for n in needles {
        assert!(err.contains(n), "stderr of {args:?} lacks {n:?}:\n{err}");
    }
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A small noise-free simulation (40 images) in `dir/sim`.
fn simulate(dir: &Path) -> PathBuf {
    let sc = dir.join("scenario.toml");
    std::fs::write(
        &sc,
        "seed = 11\nimages = 40\n[catalog]\ncount = 400000\n[noise]\ncentroid_sigma_px = 0.0\nattitude_sigma_arcsec = 0.0\n[check]\nimages = 5\n",
    )
    .unwrap();
    let out = dir.join("sim");
    ok(&["simulate", s(&sc), "--out", s(&out)]);
    out
}

/// An observation CSV as a header and rows of fields, to edit.
struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(p: &Path) -> Self {
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines = text.lines();
        let split = |l: &str| l.split(',').map(str::to_string).collect::<Vec<_>>();
        let header = split(lines.next().unwrap());
        Self {
            header,
            rows: lines.filter(|l| !l.is_empty()).map(split).collect(),
        }
    }

    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap()
    }

    fn get(&self, row: usize, name: &str) -> f64 {
        self.rows[row][self.col(name)].parse().unwrap()
    }

    fn set(&mut self, row: usize, name: &str, v: impl ToString) {
        let c = self.col(name);
        self.rows[row][c] = v.to_string();
    }

    fn write(&self, p: &Path) {
        let mut t = self.header.join(",");
        t.push('\n');
        for r in &self.rows {
            t.push_str(&r.join(","));
            t.push('\n');
        }
        std::fs::write(p, t).unwrap();
    }

    /// The first row followed by another row of its image.
    fn two_of_one_image(&self) -> usize {
        let c = self.col("image");
        (0..self.rows.len() - 1)
            .find(|&r| self.rows[r + 1][c] == self.rows[r][c])
            .expect("an image with two stars")
    }
}

fn calibrate<'a>(sim: &'a Path, obs: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec![
        "calibrate",
        "--camera",
        s_static(sim.join("camera.toml")),
        "--obs",
        s(obs),
        "--out",
        s(out),
    ]
}

/// A path as a `&'static str` (test processes are short-lived).
fn s_static(p: PathBuf) -> &'static str {
    Box::leak(p.into_os_string().into_string().unwrap().into_boxed_str())
}

#[test]
fn centroids_in_the_edge_half_pixels_are_on_the_detector_for_every_command() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let mut csv = Csv::read(&sim.join("obs.csv"));
    let out = tmp.path().join("calib.json");
    // Before: `calibrate` rejected s = 511.3 and l = −0.2 as off [0, 511] x [0, 511].
    csv.set(0, "s", 511.3);
    csv.set(1, "l", -0.2);
    let edge = tmp.path().join("edge.csv");
    csv.write(&edge);
    ok(&calibrate(&sim, &edge, &out));

    csv.set(0, "s", 511.6);
    let off = tmp.path().join("off.csv");
    csv.write(&off);
    let extent = "off the 512 x 512 detector ([-0.5, 511.5] x [-0.5, 511.5])";
    fails_with(
        &calibrate(&sim, &off, &out),
        &["off.csv:2:6 (column `s`)", extent],
    );
    fails_with(
        &[
            "convert",
            s(&off),
            s(&tmp.path().join("o.arrow")),
            "--camera",
            s(&sim.join("camera.toml")),
        ],
        &["off.csv:2:6", extent],
    );

    let pixels = tmp.path().join("pixels.csv");
    std::fs::write(&pixels, "s,l\n-0.5,511.5\n511.3,-0.2\n").unwrap();
    ok(&["los", "--calib", s(&out), "--pixels", s(&pixels)]);
    std::fs::write(&pixels, "s,l\n3,511.6\n").unwrap();
    fails_with(
        &["los", "--calib", s(&out), "--pixels", s(&pixels)],
        &["pixels.csv:2:2 (column `l`)", extent],
    );
}

#[test]
fn attitudes_of_one_image_are_compared_normalised_and_up_to_sign() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let mut csv = Csv::read(&sim.join("obs.csv"));
    let r = csv.two_of_one_image();
    let q: Vec<f64> = ["q0", "q1", "q2", "q3"]
        .iter()
        .map(|c| csv.get(r, c))
        .collect();
    // Row r+1: −q with norm 1 + 1e-6, the attitude of row r.
    for (k, c) in ["q0", "q1", "q2", "q3"].iter().enumerate() {
        csv.set(r + 1, c, -q[k] * (1.0 + 1e-6));
    }
    let same = tmp.path().join("same.csv");
    csv.write(&same);
    let out = tmp.path().join("calib.json");
    ok(&calibrate(&sim, &same, &out));

    // A real disagreement: 1e-5 on q1 turns the attitude by ~4 arcsec.
    csv.set(r + 1, "q1", -q[1] + 1e-5);
    let differs = tmp.path().join("differs.csv");
    csv.write(&differs);
    let (line, first) = (
        format!("differs.csv:{}:2 (column `q0`)", r + 3),
        format!("from the one on line {}", r + 2),
    );
    let err = fails_with(
        &calibrate(&sim, &differs, &out),
        &[&line, &first, "arcsec", "up to sign"],
    );
    assert!(err.contains("attitude is 4."), "{err}");
}

#[test]
fn contradictory_and_negative_flag_values_are_errors_about_the_value() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let obs = sim.join("obs.csv");
    let out = tmp.path().join("calib.json");
    let base = calibrate(&sim, &obs, &out);
    let with = |extra: &[&'static str]| -> Vec<&str> {
        let mut a = base.clone();
        a.extend_from_slice(extra);
        a
    };
    // Before: clap's `unexpected argument '-3'` (status 2).
    fails_with(
        &with(&["--attitude-sigma-arcsec", "-3"]),
        &["--attitude-sigma-arcsec -3: must be a positive number of arcseconds"],
    );
    fails_with(
        &with(&["--centroid-sigma-px", "-0.3"]),
        &["--centroid-sigma-px -0.3: must be a positive number of pixels"],
    );
    // Before: silently ignored.
    fails_with(
        &with(&["--robust-k", "3"]),
        &[
            "--robust-k has no effect without a robust loss",
            "--robust huber|cauchy|clip",
        ],
    );
    fails_with(
        &with(&["--model", "pinhole", "--degree", "4"]),
        &["--degree 4: model `pinhole` has no degree", "polynomial"],
    );
    fails_with(
        &with(&["--robust", "huber", "--robust-k", "-1"]),
        &["--robust-k -1: must be a positive"],
    );
    assert!(!out.exists());
    ok(&with(&[
        "--model",
        "polynomial",
        "--degree",
        "2",
        "--robust",
        "huber",
        "--robust-k",
        "4",
    ]));
}

#[test]
fn convert_of_a_bad_csv_leaves_no_output_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let mut csv = Csv::read(&sim.join("obs.csv"));
    let last = csv.rows.len() - 1;
    csv.set(last, "s", "abc");
    let dir = tmp.path().join("conv");
    std::fs::create_dir(&dir).unwrap();
    let bad = dir.join("bad.csv");
    csv.write(&bad);
    let arrow = dir.join("bad.arrow");
    fails_with(&["convert", s(&bad), s(&arrow)], &["not a number"]);
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(left, vec!["bad.csv".to_string()], "only the input is left");
    // A good file converts and is then complete.
    ok(&["convert", s(&sim.join("obs.csv")), s(&arrow)]);
    let out = tmp.path().join("calib.json");
    ok(&calibrate(&sim, &arrow, &out));
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
}

#[test]
fn a_near_miss_of_an_optional_column_is_warned_about() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let mut csv = Csv::read(&sim.join("obs.csv"));
    for c in ["vx_km_s", "vy_km_s", "VZ_KMS"] {
        csv.header.push(c.to_string());
        for r in &mut csv.rows {
            r.push("7.5".to_string());
        }
    }
    let obs = tmp.path().join("near.csv");
    csv.write(&obs);
    let out = tmp.path().join("calib.json");
    // Before: accepted silently, without aberration correction.
    let err = stderr(&ok(&calibrate(&sim, &obs, &out)));
    for (got, meant) in [
        ("vx_km_s", "vx_kms"),
        ("vy_km_s", "vy_kms"),
        ("VZ_KMS", "vz_kms"),
    ] {
        let w = format!("near.csv: column `{got}` is not used; did you mean `{meant}`?");
        assert!(err.contains(&w), "{err}");
    }
    // The simulator's own columns draw no warning.
    let err = stderr(&ok(&calibrate(&sim, &sim.join("obs.csv"), &out)));
    assert!(!err.contains("warning"), "{err}");
}

/// A file given to the wrong flag is named for what it is (docs/spec.md §10), instead of
/// failing deep in the parser with "missing field `format`" or "expected value"; a pixels
/// file with a wrong header is told the pixels header, not the observation one.
#[test]
fn a_file_of_another_kind_is_named_for_what_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(dir.path());
    let calib = dir.path().join("calib.json");
    let camera = sim.join("camera.toml");
    let obs = sim.join("obs.csv");
    ok(&[
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&calib),
    ]);
    let pixels = dir.path().join("pixels.csv");
    std::fs::write(&pixels, "s,l\n1,2\n").unwrap();

    let err = fails_with(
        &[
            "los",
            "--calib",
            s(&sim.join("truth.json")),
            "--pixels",
            s(&pixels),
        ],
        &[
            "truth.json",
            "this is a simulation truth file",
            "not a calibration result",
        ],
    );
    assert!(!err.contains("missing field"), "{err}");
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&obs),
            "--out",
            s(&dir.path().join("c2.json")),
            "--from",
            s(&camera),
        ],
        &[
            "camera.toml",
            "this is a camera description",
            "not a calibration result",
        ],
    );
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&calib),
            "--obs",
            s(&obs),
            "--out",
            s(&dir.path().join("c3.json")),
        ],
        &[
            "calib.json",
            "this is a calibration result",
            "not a camera description",
        ],
    );
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&pixels),
            "--out",
            s(&dir.path().join("c4.json")),
        ],
        &[
            "pixels.csv:1",
            "this is a pixels file",
            "not an observation file",
        ],
    );
    let wrong = dir.path().join("wrong.csv");
    std::fs::write(&wrong, "x,l\n1,2\n").unwrap();
    let err = fails_with(
        &["los", "--calib", s(&calib), "--pixels", s(&wrong)],
        &[
            "wrong.csv:1",
            "missing column(s) `s`",
            "the header of a pixels file is `s,l`",
        ],
    );
    assert!(
        !err.contains("ra_deg"),
        "told the observation header: {err}"
    );
}
