//! Inputs through the real `navcal` binary (docs/spec.md §8–§10): the detector's physical
//! extent, attitudes compared up to normalisation and sign, contradictory and negative flag
//! values, the kind of a file given in the wrong place, skipped bad rows, row order, and
//! outputs that appear only when complete.

mod common;
use common::{fails_with, ok, s, stderr};

use std::path::{Path, PathBuf};

/// A small noise-free simulation (40 images) in `dir/sim`.
fn simulate(dir: &Path) -> PathBuf {
    simulate_with_noise(dir, 0.0, 0.0)
}

/// A small simulation (40 images, seed 11) with centroid and attitude noise, in `dir/sim`.
fn simulate_with_noise(dir: &Path, centroid_px: f64, attitude_arcsec: f64) -> PathBuf {
    let sc = dir.join("scenario.toml");
    std::fs::write(
        &sc,
        format!("seed = 11\nimages = 40\n[catalog]\ncount = 400000\n[noise]\ncentroid_sigma_px = {centroid_px:?}\nattitude_sigma_arcsec = {attitude_arcsec:?}\n[check]\nimages = 5\n"),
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
        &["--robust-k -1: must be from 0.5 to 50"],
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

/// The calibrated numbers of a calibration JSON: the three angles, then every internal
/// parameter that is a number or a list of numbers, in the file's key order.
/// `--from` a calibration of another detector names both detectors as a person reads them
/// (before, the message showed Rust's `Detector { width: 512, … }`).
#[test]
fn a_start_from_another_detector_names_both_detectors() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(dir.path());
    let camera = sim.join("camera.toml");
    let obs = sim.join("obs.csv");
    let calib = dir.path().join("calib.json");
    ok(&calibrate(&sim, &obs, &calib));
    let text = std::fs::read_to_string(&camera).unwrap();
    let wider = dir.path().join("wider.toml");
    std::fs::write(&wider, text.replacen("width = 512", "width = 1024", 1)).unwrap();
    assert_ne!(
        std::fs::read_to_string(&wider).unwrap(),
        text,
        "the width was changed"
    );
    let err = fails_with(
        &[
            "calibrate",
            "--camera",
            s(&wider),
            "--obs",
            s(&obs),
            "--out",
            s(&dir.path().join("c.json")),
            "--from",
            s(&calib),
        ],
        &[
            "calib.json: its detector (512 x 512 px of 0.021 mm)",
            "camera file's (1024 x 512 px of 0.021 mm)",
        ],
    );
    assert!(!err.contains("Detector {"), "{err}");
}

fn calibrated_numbers(p: &Path) -> Vec<f64> {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    let mut out: Vec<f64> = ["pitch_deg", "roll_deg", "yaw_deg"]
        .iter()
        .map(|k| v["external"][k].as_f64().unwrap())
        .collect();
    for (k, x) in v["internal"].as_object().unwrap() {
        match x {
            serde_json::Value::Number(n) if k != "degree" => out.push(n.as_f64().unwrap()),
            serde_json::Value::Array(a) => out.extend(a.iter().map(|n| n.as_f64().unwrap())),
            _ => {}
        }
    }
    out
}

/// Every number of `a` within `rel` (relative, floor 1e-12 absolute) of `b`'s.
fn assert_same_calibration(a: &Path, b: &Path, rel: f64) {
    let (x, y) = (calibrated_numbers(a), calibrated_numbers(b));
    assert_eq!(x.len(), y.len());
    assert!(x.len() > 3, "{x:?}");
    for (i, (p, q)) in x.iter().zip(&y).enumerate() {
        assert!(
            (p - q).abs() <= rel * p.abs().max(q.abs()) + 1e-12,
            "number {i}: {p} vs {q} ({} vs {})",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn rows_may_come_in_any_order_and_the_attitude_term_groups_them() {
    let tmp = tempfile::tempdir().unwrap();
    // Attitude noise: a wrong grouping (an image's rows given two corrections) would move the
    // answer far beyond the tolerances below.
    let sim = simulate_with_noise(tmp.path(), 0.3, 3.0);
    let obs = sim.join("obs.csv");
    let mut csv = Csv::read(&obs);
    // A fixed permutation (7919 is prime, so i -> 7919 i mod n is one unless n is a multiple):
    // every image's rows end up scattered through the file.
    let n = csv.rows.len();
    assert_ne!(n % 7919, 0);
    let rows = std::mem::take(&mut csv.rows);
    csv.rows = (0..n).map(|i| rows[i * 7919 % n].clone()).collect();
    let shuffled = tmp.path().join("shuffled.csv");
    csv.write(&shuffled);
    // The first row of an image that comes back after rows of other images.
    let ic = csv.col("image");
    let again = (1..n)
        .find(|&i| {
            let im = &csv.rows[i][ic];
            im != &csv.rows[i - 1][ic] && csv.rows[..i - 1].iter().any(|r| &r[ic] == im)
        })
        .unwrap()
        + 2;
    let out = |name: &str| tmp.path().join(name);
    let out_path = |name: &str| s_static(out(name));
    let out_path = |name: &str| -> &'static Path { Path::new(out_path(name)) };

    // Without the attitude term: the same calibration (sums in another order: rounding).
    ok(&calibrate(&sim, &obs, &out("sorted.json")));
    ok(&calibrate(&sim, &shuffled, &out("shuffled.json")));
    assert_same_calibration(&out("sorted.json"), &out("shuffled.json"), 1e-9);

    // With it: grouped through the scratch file, the sorted file's calibration, said on stderr.
    let att = ["--attitude-sigma-arcsec", "3", "--centroid-sigma-px", "0.3"];
    let mut a = calibrate(&sim, &obs, out_path("sorted-att.json"));
    a.extend(att);
    ok(&a);
    let mut a = calibrate(&sim, &shuffled, out_path("shuffled-att.json"));
    a.extend(att);
    let err = stderr(&ok(&a));
    let said = format!("shuffled.csv:{again}: image");
    assert!(
        err.contains(&said) && err.contains("grouped by image"),
        "{err}"
    );
    assert_same_calibration(&out("sorted-att.json"), &out("shuffled-att.json"), 1e-9);
    // The attitude term changes the answer (the comparison above is not the one before).
    let (p, q) = (
        calibrated_numbers(&out("sorted.json")),
        calibrated_numbers(&out("sorted-att.json")),
    );
    assert!(p
        .iter()
        .zip(&q)
        .any(|(p, q)| (p - q).abs() > 1e-6 * p.abs()));

    // Arrow: the same.
    let arrow = tmp.path().join("shuffled.arrow");
    ok(&["convert", s(&shuffled), s(&arrow)]);
    let mut a = calibrate(&sim, &arrow, out_path("arrow-att.json"));
    a.extend(att);
    ok(&a);
    assert_same_calibration(&out("sorted-att.json"), &out("arrow-att.json"), 1e-9);

    // No scratch file to sort: an error at the first reappearing row saying why and how.
    let mut a = calibrate(&sim, &shuffled, out_path("no.json"));
    a.extend(att);
    a.push("--no-spill");
    let at = format!("shuffled.csv:{again}:1 (column `image`)");
    fails_with(
        &a,
        &[
            &at,
            "reappears after rows of other images",
            "one correction per image from all of its rows",
            "sort -t, -k1,1n -s",
        ],
    );
    assert!(!out("no.json").exists());
}

#[test]
fn bad_rows_are_an_error_or_skipped_listed_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path());
    let mut csv = Csv::read(&sim.join("obs.csv"));
    let good = csv.rows.clone();
    // Three different bad rows (data rows 4, 11 and a later second row of an image, r+1).
    let r = (12..csv.rows.len() - 1)
        .find(|&i| csv.rows[i + 1][csv.col("image")] == csv.rows[i][csv.col("image")])
        .unwrap();
    csv.set(4, "ra_deg", "12.x");
    csv.rows[11].pop();
    let q1 = csv.get(r + 1, "q1");
    csv.set(r + 1, "q1", q1 + 1e-4); // ~40 arcsec from its image's attitude
    let bad = tmp.path().join("bad.csv");
    csv.write(&bad);
    let (l1, l2, l3) = (6, 13, r + 3);
    let ra = csv.col("ra_deg") + 1;
    let out = tmp.path().join("calib.json");

    // Strict: the first bad row is the error.
    fails_with(
        &calibrate(&sim, &bad, &out),
        &[
            &format!("bad.csv:{l1}:{ra} (column `ra_deg`)"),
            "not a number",
        ],
    );
    assert!(!out.exists());

    // Skipping: each listed with line (and column), counted in the JSON.
    let mut a = calibrate(&sim, &bad, &out);
    a.push("--skip-bad-rows");
    let err = stderr(&ok(&a));
    for needle in [
        "skipped 3 bad rows of".to_string(),
        format!("bad.csv:{l1}:{ra}: column `ra_deg`: not a number"),
        format!("bad.csv:{l2}: expected {} fields", csv.header.len()),
        format!("bad.csv:{l3}:2: column `q0`: image"),
    ] {
        assert!(err.contains(&needle), "stderr lacks {needle:?}:\n{err}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["input"]["skipped_rows"], 3);
    assert_eq!(
        v["input"]["rows"].as_u64().unwrap() as usize,
        good.len() - 3
    );
    let lines: Vec<u64> = v["input"]["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["line"].as_u64().unwrap())
        .collect();
    assert_eq!(lines, [l1 as u64, l2 as u64, l3 as u64]);
    assert_eq!(v["input"]["skipped"][0]["column"], ra);

    // The calibration of the file without those rows.
    csv.rows = good
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != 4 && i != 11 && i != r + 1)
        .map(|(_, row)| row.clone())
        .collect();
    let without = tmp.path().join("without.csv");
    csv.write(&without);
    let out2 = tmp.path().join("without.json");
    ok(&calibrate(&sim, &without, &out2));
    assert_same_calibration(&out, &out2, 1e-12);

    // convert: strict fails, skipping writes the good rows, which calibrate the same.
    let arrow = tmp.path().join("bad.arrow");
    fails_with(
        &["convert", s(&bad), s(&arrow)],
        &[&format!("bad.csv:{l1}:{ra}")],
    );
    assert!(!arrow.exists());
    let err = stderr(&ok(&["convert", s(&bad), s(&arrow), "--skip-bad-rows"]));
    assert!(
        err.contains("skipped 3 bad rows") && err.contains(&format!("bad.csv:{l2}:")),
        "{err}"
    );
    let out3 = tmp.path().join("arrow.json");
    ok(&calibrate(&sim, &arrow, &out3));
    assert_same_calibration(&out, &out3, 1e-12);
}
