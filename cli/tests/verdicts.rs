//! Verdicts through the real binary (docs/spec.md §10): a solve that stops at its iteration
//! cap exits 3 and names the worst rows or the correlated parameters, a failed solve exits
//! 4, `--allow-unconverged` writes the JSON with its verdict, `--fix`/`--free` change the
//! free sets, rows that cannot be evaluated are excluded under a robust loss and named by
//! line without one, and a plain least-squares solve that absorbed outliers says so.

mod common;
use common::{exits_with, s, stderr};

use std::path::{Path, PathBuf};

use navcal_io::calib_file::Calibration;

/// A noisy simulation of `images` images (seeded) in `dir/sim`.
fn simulate(dir: &Path, images: usize) -> PathBuf {
    let sc = dir.join("scenario.toml");
    std::fs::write(
        &sc,
        format!("seed = 11\nimages = {images}\n[catalog]\ncount = 400000\n[noise]\ncentroid_sigma_px = 0.3\nattitude_sigma_arcsec = 3.0\n[check]\nimages = 20\n"),
    )
    .unwrap();
    let out = dir.join("sim");
    exits_with(&["simulate", s(&sc), "--out", s(&out)], 0, &[]);
    out
}

/// `obs.csv` with `edit` applied to the row at file line `line` (header is line 1).
fn edited(
    sim: &Path,
    name: &str,
    line: usize,
    edit: impl Fn(&mut Vec<String>, &[String]),
) -> PathBuf {
    let text = std::fs::read_to_string(sim.join("obs.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let header: Vec<String> = lines[0].split(',').map(String::from).collect();
    let mut row: Vec<String> = lines[line - 1].split(',').map(String::from).collect();
    edit(&mut row, &header);
    lines[line - 1] = row.join(",");
    let p = sim.join(name);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    p
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

#[test]
fn iteration_cap_is_exit_3_with_the_worst_rows_and_allow_unconverged_writes_the_verdict() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 300);
    let camera = sim.join("camera.toml");
    let bad = edited(&sim, "ra400.csv", 102, |r, h| {
        r[col(h, "ra_deg")] = "400".into()
    });
    let out = tmp.path().join("calib.json");
    let args = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&bad),
        "--out",
        s(&out),
    ];
    exits_with(
        &args,
        3,
        &[
            "iteration cap",
            "line 102",
            "--robust cauchy",
            "no calibration written",
        ],
    );
    assert!(
        !out.exists(),
        "an unconverged run must not leave a calibration"
    );
    let mut allow = args.to_vec();
    allow.push("--allow-unconverged");
    exits_with(&allow, 0, &["warning", "iteration cap", "line 102"]);
    let c = Calibration::read(&out).unwrap();
    let v = c.verdict.expect("verdict recorded");
    assert_eq!(v.status, "not_converged");
    assert_eq!(v.stage.as_deref(), Some("external"));
    // The same data with a robust loss converges and flags the row.
    let mut robust = args.to_vec();
    robust.extend(["--robust", "cauchy"]);
    exits_with(&robust, 0, &[]);
    let c = Calibration::read(&out).unwrap();
    assert_eq!(c.verdict.unwrap().status, "converged");
    assert!(c.flagged.iter().any(|f| f.line == 102), "{:?}", c.flagged);
}

#[test]
fn strict_model_default_free_set_is_determined_and_fix_free_change_it() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 300);
    let (camera, obs) = (sim.join("camera.toml"), sim.join("obs.csv"));
    let out = tmp.path().join("calib.json");
    let base = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&out),
        "--model",
        "strict",
    ];
    // Default: φ, ω held; the internal stage is well conditioned (measured 2.4e1 on the
    // default simulation; < 1e3 asserted).
    exits_with(&base, 0, &[]);
    let c = Calibration::read(&out).unwrap();
    let internal = &c.stages[1].summary;
    assert!(
        !internal.free.contains(&"phi".to_string()),
        "{:?}",
        internal.free
    );
    assert!(
        internal.free.contains(&"p1".to_string()),
        "{:?}",
        internal.free
    );
    let cond = internal
        .diagnostics
        .as_ref()
        .unwrap()
        .scaled_condition_number;
    assert!(cond < 1e3, "scaled condition {cond}");
    // --fix takes names away from every stage.
    let mut fix = base.to_vec();
    fix.extend(["--fix", "k1,yaw"]);
    exits_with(&fix, 0, &[]);
    let c = Calibration::read(&out).unwrap();
    assert_eq!(c.stages[0].summary.free, ["pitch", "roll"]);
    assert!(!c.stages[1].summary.free.contains(&"k1".to_string()));
    // Freeing the tilts again is the old singular internal stage: exit 4, with a --fix hint.
    let mut free = base.to_vec();
    free.extend(["--free", "phi,omega"]);
    exits_with(&free, 4, &["singular", "--fix"]);
    // ... and the joint LM solve with everything free stops at its cap: exit 3.
    let mut joint = free.clone();
    joint.extend(["--scheme", "joint", "--solver", "lm"]);
    exits_with(&joint, 3, &["iteration cap"]);
    // Unknown names list the model's names; a name both fixed and freed is contradictory.
    let mut unknown = base.to_vec();
    unknown.extend(["--fix", "skew"]);
    exits_with(
        &unknown,
        1,
        &["`skew` is not a parameter", "x0, y0, f, phi"],
    );
    let mut both = base.to_vec();
    both.extend(["--fix", "k1", "--free", "k1"]);
    exits_with(&both, 1, &["--fix and --free both name `k1`"]);
}

#[test]
fn a_row_behind_the_camera_is_excluded_under_a_robust_loss_and_named_without_one() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 300);
    let camera = sim.join("camera.toml");
    // The antipode of the star at line 57: behind the camera for any nearby angles.
    let bad = edited(&sim, "behind.csv", 57, |r, h| {
        let (a, d) = (col(h, "ra_deg"), col(h, "dec_deg"));
        let ra: f64 = r[a].parse().unwrap();
        let dec: f64 = r[d].parse().unwrap();
        r[a] = format!("{}", (ra + 180.0) % 360.0);
        r[d] = format!("{}", -dec);
    });
    let out = tmp.path().join("calib.json");
    let args = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&bad),
        "--out",
        s(&out),
    ];
    exits_with(
        &args,
        1,
        &["line 57", "not in front of the camera", "--robust cauchy"],
    );
    let mut robust = args.to_vec();
    robust.extend(["--robust", "cauchy"]);
    exits_with(&robust, 0, &["excluded 1 rows", "lines 57"]);
    let c = Calibration::read(&out).unwrap();
    let f = c
        .flagged
        .iter()
        .find(|f| f.line == 57)
        .expect("line 57 listed");
    assert_eq!(f.weight, 0.0);
    assert!(f.reason.is_some());
}

#[test]
fn plain_least_squares_warns_when_many_rows_sit_beyond_5_sigma() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 300);
    let (camera, obs) = (sim.join("camera.toml"), sim.join("obs.csv"));
    // Misidentify 3 % of the rows: a neighbouring star 0.05° away.
    let text = std::fs::read_to_string(sim.join("obs.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let header: Vec<String> = lines[0].split(',').map(String::from).collect();
    let d = col(&header, "dec_deg");
    let n = lines.len() - 1;
    for i in (1..=n).step_by(33) {
        let mut row: Vec<String> = lines[i].split(',').map(String::from).collect();
        let dec: f64 = row[d].parse().unwrap();
        row[d] = format!("{}", dec + if dec > 0.0 { -0.05 } else { 0.05 });
        lines[i] = row.join(",");
    }
    let bad = sim.join("misid.csv");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let out = tmp.path().join("calib.json");
    let args = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&bad),
        "--out",
        s(&out),
    ];
    exits_with(
        &args,
        0,
        &["warning", "beyond 5 robust σ", "--robust cauchy"],
    );
    let c = Calibration::read(&out).unwrap();
    let sc = c.screening.expect("screening recorded");
    assert!(sc.fraction > 0.005, "{sc:?}");
    assert!(sc.warning.is_some());
    // The clean file: no warning.
    let clean = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&out),
    ];
    let err = stderr(&exits_with(&clean, 0, &[]));
    assert!(!err.contains("warning"), "{err}");
}

/// `--max-iterations` (new with the one option schema; Python's `max_iterations`) caps each
/// stage: a cap of 1 is exit 3 naming the cap, 0 is a flag value error (exit 1).
#[test]
fn max_iterations_caps_each_stage() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(dir.path(), 60);
    let out = dir.path().join("calib.json");
    let (camera, obs) = (sim.join("camera.toml"), sim.join("obs.csv"));
    let base = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&out),
    ];
    let with = |n: &'static str| {
        let mut v = base.to_vec();
        v.extend(["--max-iterations", n]);
        v
    };
    exits_with(&with("1"), 3, &["iteration cap"]);
    assert!(!out.exists());
    exits_with(
        &with("0"),
        1,
        &["--max-iterations 0: must be a whole number, 1 or more"],
    );
    exits_with(&with("50"), 0, &[]);
    assert!(out.exists());
}

/// The `--fix` advice of an ill-conditioned joint solve names a parameter for every weak
/// combination at once, and holding exactly those is enough: one rerun, not one failed run
/// per parameter (issue 27).
#[test]
fn the_fix_advice_names_every_parameter_to_hold_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let (sim, _) = common::noisy_simulation(tmp.path(), 200, 5, "");
    let (camera, obs) = (sim.join("camera.toml"), sim.join("obs.csv"));
    let out = tmp.path().join("calib.json");
    let base = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&out),
        "--scheme",
        "joint",
    ];
    let advised = |err: &str| -> Vec<String> {
        let at = err
            .find("together: `--fix ")
            .unwrap_or_else(|| panic!("{err}"))
            + 17;
        let names = &err[at..at + err[at..].find('`').unwrap()];
        names.split(',').map(str::to_string).collect()
    };
    // Pinhole, joint: the principal point moves the stars as pitch and roll do (measured:
    // scaled condition number 1.4e9, the iteration cap). Both coordinates are named.
    let mut pinhole = base.to_vec();
    pinhole.extend(["--model", "pinhole"]);
    let err = stderr(&exits_with(&pinhole, 3, &["2 combinations"]));
    let fix = advised(&err);
    assert_eq!(fix, ["y0", "x0"], "{err}");
    let joined = fix.join(",");
    pinhole.extend(["--fix", &joined]);
    exits_with(&pinhole, 0, &["stage joint: converged"]);
    // Strict, joint: singular with four unseen combinations, all four named.
    let mut strict = base.to_vec();
    strict.extend(["--model", "strict"]);
    let err = stderr(&exits_with(&strict, 4, &["4 combinations"]));
    assert_eq!(advised(&err).len(), 4, "{err}");
}

/// A loose attitude prior leaves the mounting to the prior alone (a common rotation of
/// every image is a common attitude error): the run converges, and says the mounting was not
/// measured, with its σ; with the ADCS's real σ it says nothing (a newcomer's trial found
/// a 36000″ prior "converged" with a ±1486″ mounting and no word).
#[test]
fn a_mounting_only_the_attitude_prior_determines_is_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 300);
    let run = |sigma: &str| {
        let out = tmp.path().join(format!("calib-{sigma}.json"));
        let o = exits_with(
            &[
                "calibrate",
                "--camera",
                s(&sim.join("camera.toml")),
                "--obs",
                s(&sim.join("obs.csv")),
                "--out",
                s(&out),
                "--centroid-sigma-px",
                "0.3",
                "--attitude-sigma-arcsec",
                sigma,
            ],
            0,
            &[],
        );
        stderr(&o)
    };
    let loose = run("36000");
    let line = loose
        .lines()
        .find(|l| l.contains("the mounting is not determined by the stars"))
        .unwrap_or_else(|| panic!("no mounting warning:\n{loose}"));
    // σ ≈ 36000″/√300 ≈ 2078″ per angle (the prior's mean); within a factor 2.
    let pitch: f64 = line
        .split("pitch ± ")
        .nth(1)
        .and_then(|r| r.split('″').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    assert!((1000.0..4200.0).contains(&pitch), "{line}");
    assert!(line.contains("--fix pitch,roll,yaw"), "{line}");
    let tight = run("3");
    assert!(!tight.contains("mounting is not determined"), "{tight}");
}
