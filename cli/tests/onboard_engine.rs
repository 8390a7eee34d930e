//! `navcal calibrate --engine onboard` through the real binary (docs/onboard.md): on the
//! paper's simulation (`navcal simulate`) it writes the calibration JSON the host engine
//! writes — the same fields, stages, iterations and verdict, and a focal-plane map equal to
//! 1e-9″ — for the stepwise (E2), internal-only and external-only (E3-like, from E2's result)
//! schemes, with and without the attitude term; anything it does not support is exit 1
//! naming it.

mod common;
use common::{exits_with, fails_with, s};

use std::path::Path;

use navcal_io::calib_file::Calibration;
use navcal_sim::evaluate::focal_plane_map;

/// The paper's setup, simulated once per test into `dir/sim`.
fn simulate(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("sim");
    exits_with(&["simulate", "--out", s(&out), "--quiet"], 0, &[]);
    out
}

/// `calibrate` of the simulation's camera and observations into `out` with `engine`.
fn calibrate_args<'a>(
    camera: &'a Path,
    obs: &'a Path,
    out: &'a Path,
    engine: &'a str,
) -> Vec<&'a str> {
    let files = ["--camera", s(camera), "--obs", s(obs), "--out", s(out)];
    let mut args = vec!["calibrate"];
    args.extend_from_slice(&files);
    args.extend_from_slice(&["--engine", engine]);
    args
}

/// Runs both engines with `flags`; the calibrations written.
fn both(sim: &Path, name: &str, flags: &[&str]) -> (Calibration, Calibration) {
    let mut out = Vec::new();
    let (camera, obs) = (sim.join("camera.toml"), sim.join("obs.csv"));
    for engine in ["host", "onboard"] {
        let json = sim.join(format!("{name}.{engine}.json"));
        let mut args = calibrate_args(&camera, &obs, &json, engine);
        args.extend_from_slice(flags);
        exits_with(&args, 0, &[]);
        out.push(Calibration::read(&json).unwrap());
    }
    let o = out.pop().unwrap();
    (out.pop().unwrap(), o)
}

/// The JSON of both as values, with every number replaced by 0: what must be identical.
fn shape(c: &Calibration) -> serde_json::Value {
    fn zero(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Number(_) => *v = 0.into(),
            serde_json::Value::Array(a) => a.iter_mut().for_each(zero),
            serde_json::Value::Object(m) => {
                // The reason quotes the last (rounding-level) step size.
                m.remove("reason");
                m.values_mut().for_each(zero);
            }
            _ => {}
        }
    }
    let mut v = serde_json::to_value(c).unwrap();
    zero(&mut v);
    v
}

fn agree(name: &str, h: &Calibration, o: &Calibration) {
    let truth = h.internal.as_ref();
    let map = focal_plane_map(
        o.internal.as_ref(),
        &o.mounting(),
        truth,
        &h.mounting(),
        1e-5,
        8,
    )
    .unwrap();
    println!(
        "{name}: focal-plane map difference {:.3e} arcsec",
        map.stats.max_arcsec
    );
    assert!(
        map.stats.max_arcsec <= 1e-9,
        "{name}: {:e}",
        map.stats.max_arcsec
    );
    assert_eq!(
        shape(h),
        shape(o),
        "{name}: the two JSON files differ beyond numbers"
    );
    for (hs, os) in h.stages.iter().zip(&o.stages) {
        assert_eq!(
            hs.summary.iterations, os.summary.iterations,
            "{name}/{}",
            hs.stage
        );
        let (a, b) = (hs.summary.final_cost, os.summary.final_cost);
        assert!((a - b).abs() <= 1e-9 * a, "{name}/{}: {a} vs {b}", hs.stage);
    }
}

#[test]
fn the_onboard_engine_writes_the_hosts_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(dir.path());
    let (h, o) = both(&sim, "e2", &[]);
    agree("E2 (stepwise)", &h, &o);
    let (h, o) = both(
        &sim,
        "e2n",
        &["--attitude-sigma-arcsec", "3", "--centroid-sigma-px", "0.3"],
    );
    agree("E2 with the attitude term", &h, &o);
    let (h, o) = both(&sim, "e1", &["--scheme", "internal-only", "--degree", "4"]);
    agree("internal-only, degree 4", &h, &o);
    let e2 = sim.join("e2.host.json");
    let (h, o) = both(&sim, "e3", &["--scheme", "external-only", "--from", s(&e2)]);
    agree("external-only from E2", &h, &o);
}

#[test]
fn the_onboard_engine_names_what_it_does_not_support() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate(dir.path());
    let camera = sim.join("camera.toml");
    let obs = sim.join("obs.csv");
    let out = dir.path().join("c.json");
    let base = calibrate_args(&camera, &obs, &out, "onboard");
    let ck = dir.path().join("ck");
    for (extra, needle) in [
        (vec!["--scheme", "joint"], "scheme `joint`"),
        (vec!["--model", "strict"], "model `strict`"),
        (vec!["--solver", "lm"], "solver `"),
        (vec!["--robust", "cauchy"], "--robust cauchy"),
        (vec!["--fix", "ax0"], "--fix/--free are not supported"),
        (vec!["--checkpoint", s(&ck)], "--checkpoint"),
        (vec!["--threads", "2"], "--threads"),
    ] {
        let mut args = base.clone();
        args.extend_from_slice(&extra);
        fails_with(&args, &["--engine onboard", needle]);
        assert!(!out.exists(), "{extra:?} wrote a calibration");
    }
}
