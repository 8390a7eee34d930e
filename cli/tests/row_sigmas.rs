//! Through the binary: `calibrate --centroid-sigma-from-file` weights each row by its own
//! `sigma_s, sigma_l` (docs/spec.md §4 "Weights", §9). On a seeded simulation whose rows have
//! heteroscedastic centroid noise (σ per row drawn from 0.1–1.0 px, the noise drawn with it,
//! the σ written in the columns) the per-row weighting calibrates the focal plane clearly
//! better than one constant σ (`navcal evaluate` against the truth) and its whitened
//! residual RMS is ≈ 1; a row without σ and no fallback is an error naming its line; the
//! JSON's options record the choice.

mod common;
use common::{exits_with, s};

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A simulation with exact centroids and attitudes (seeded) in `dir/sim`.
fn simulate(dir: &Path, images: usize) -> PathBuf {
    let sc = dir.join("scenario.toml");
    std::fs::write(
        &sc,
        format!("seed = 9\nimages = {images}\n[catalog]\ncount = 400000\n[noise]\ncentroid_sigma_px = 0.0\nattitude_sigma_arcsec = 0.0\n[check]\nimages = 20\n"),
    )
    .unwrap();
    let out = dir.join("sim");
    exits_with(&["simulate", s(&sc), "--out", s(&out)], 0, &[]);
    out
}

/// `obs` with each row's centroid moved by noise of its own σ per axis (drawn from
/// 0.1–1.0 px, seeded) and that σ appended as `sigma_s, sigma_l`; the σ of the data rows
/// whose index is in `without` left empty.
fn heteroscedastic(obs: &Path, out: &Path, seed: u64, without: &[usize]) {
    let text = std::fs::read_to_string(obs).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (cs, cl) = (col("s"), col("l"));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut w = format!("{},sigma_s,sigma_l\n", header.join(","));
    for (k, line) in lines.enumerate() {
        let mut f: Vec<String> = line.split(',').map(String::from).collect();
        let sigma = [rng.gen_range(0.1..1.0), rng.gen_range(0.1..1.0)];
        for (c, sg) in [cs, cl].into_iter().zip(sigma) {
            let n: f64 = StandardNormal.sample(&mut rng);
            let v: f64 = f[c].parse().unwrap();
            f[c] = format!("{:?}", v + sg * n);
        }
        if without.contains(&k) {
            f.extend([String::new(), String::new()]);
        } else {
            f.extend(sigma.map(|v| format!("{v:?}")));
        }
        w.push_str(&f.join(","));
        w.push('\n');
    }
    std::fs::write(out, w).unwrap();
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn per_row_sigmas_weight_each_star_and_beat_one_constant_sigma() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 400);
    let obs = tmp.path().join("obs_sigma.csv");
    heteroscedastic(&sim.join("obs.csv"), &obs, 17, &[]);
    let camera = sim.join("camera.toml");
    let calibrate = |name: &str, extra: &[&str]| -> (PathBuf, serde_json::Value) {
        let out = tmp.path().join(name);
        let mut args = vec![
            "calibrate",
            "--camera",
            s(&camera),
            "--obs",
            s(&obs),
            "--out",
            s(&out),
        ];
        args.extend(extra);
        exits_with(&args, 0, &[]);
        let v = json(&out);
        (out, v)
    };
    let evaluate = |calib: &Path| -> serde_json::Value {
        let o = exits_with(
            &[
                "evaluate",
                "--calib",
                s(calib),
                "--truth",
                s(&sim.join("truth.json")),
                "--check",
                s(&sim.join("check.csv")),
                "--json",
            ],
            0,
            &[],
        );
        serde_json::from_slice(&o.stdout).unwrap()
    };
    // One constant σ: the RMS of a uniform 0.1–1.0 px draw is 0.608 px.
    let (constant, cj) = calibrate("constant.json", &["--centroid-sigma-px", "0.608"]);
    let (per_row, pj) = calibrate("per_row.json", &["--centroid-sigma-from-file"]);
    assert_eq!(cj["options"]["centroid_sigma_from_file"], false);
    assert_eq!(pj["options"]["centroid_sigma_from_file"], true);
    assert!(pj["options"]["centroid_sigma_px"].is_null());
    let whitened = |v: &serde_json::Value| {
        let stages = v["stages"].as_array().unwrap();
        stages.last().unwrap()["summary"]["rms"].as_f64().unwrap()
    };
    let w = whitened(&pj);
    assert!((0.9..1.1).contains(&w), "per-row whitened RMS {w}");
    let (ec, ep) = (evaluate(&constant), evaluate(&per_row));
    let rms = |e: &serde_json::Value| e["map"]["rms_arcsec"].as_f64().unwrap();
    let (rc, rp) = (rms(&ec), rms(&ep));
    eprintln!(
        "focal-plane RMS: constant σ {rc:.4}\", per-row σ {rp:.4}\"; whitened RMS per-row {w:.4}, constant {:.4}",
        whitened(&cj)
    );
    // Weighted least squares with the right weights is the efficient estimator; with σ
    // spread over a factor of 10 it should be clearly better than equal weights.
    assert!(
        rp < 0.8 * rc,
        "per-row {rp}\" is not clearly below constant {rc}\""
    );

    // A row without σ: the first such line is named, exit 1; with a fallback it runs.
    let holes = tmp.path().join("obs_holes.csv");
    heteroscedastic(&sim.join("obs.csv"), &holes, 17, &[3, 7]);
    let out = tmp.path().join("holes.json");
    let base = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&holes),
        "--out",
        s(&out),
        "--centroid-sigma-from-file",
    ];
    exits_with(
        &base,
        1,
        &[
            s(&holes),
            "line 5:",
            "no sigma_s, sigma_l",
            "--centroid-sigma-px",
        ],
    );
    assert!(!out.exists());
    let mut args = base.to_vec();
    args.extend(["--centroid-sigma-px", "0.5"]);
    exits_with(&args, 0, &[]);
    let v = json(&out);
    assert_eq!(v["options"]["centroid_sigma_from_file"], true);
    assert_eq!(v["options"]["centroid_sigma_px"], 0.5);
    let w = whitened(&v);
    assert!(
        (0.9..1.1).contains(&w),
        "whitened RMS with the fallback {w}"
    );
    // With the per-image attitude term: the same weights, the nuisance eliminated image by
    // image. Its three parameters per image (a few stars each, no attitude error
    // simulated) absorb part of the noise, so the whitened RMS after the corrections is
    // below 1, as with a constant σ.
    args.extend(["--attitude-sigma-arcsec", "1"]);
    exits_with(&args, 0, &[]);
    let v = json(&out);
    assert_eq!(v["options"]["attitude_sigma_arcsec"], 1.0);
    let w = whitened(&v);
    assert!(
        (0.5..1.0).contains(&w),
        "whitened RMS after the corrections {w}"
    );
}
