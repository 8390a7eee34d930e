//! `navcal track` end to end (docs/spec.md §15 "Tracking"): a small drifting simulation is
//! tracked from its CSV and from its Parquet conversion (the same CSV out), with `--plot`
//! drawing one panel per tracked parameter with its truth; an unwritable plot path is the
//! error naming it, and nothing is left behind.

mod common;

use common::{csv_rows, num, ok, run, s};

const SCENARIO: &str = "images = 60
[check]
images = 0
[drift]
temp_amplitude_k = 10.0
focal_um_per_k = 200.0
mounting_amplitude_arcsec = [20.0, 15.0, 10.0]
";

#[test]
fn track_streams_csv_and_parquet_alike_and_plots_each_parameter_against_its_truth() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("s.toml"), SCENARIO).unwrap();
    let sim = d.join("sim");
    ok(&["simulate", s(&d.join("s.toml")), "--out", s(&sim)]);
    let obs = sim.join("obs.csv");
    let parquet = d.join("obs.parquet");
    ok(&["convert", s(&obs), s(&parquet), "--to", "parquet"]);
    let camera = sim.join("camera.toml");
    let truth = sim.join("truth.json");
    let track = |obs: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "track",
            "--camera",
            s(&camera),
            "--obs",
            s(obs),
            "--out",
            s(out),
            "--truth",
            s(&truth),
            "--batch-images",
            "4",
            "--lambda",
            "0.9",
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let svg = d.join("track.svg");
    let o = track(&obs, &d.join("a.csv"), &["--plot", s(&svg)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = track(&parquet, &d.join("b.csv"), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = std::fs::read_to_string(d.join("a.csv")).unwrap();
    assert_eq!(a, std::fs::read_to_string(d.join("b.csv")).unwrap());
    let rows = csv_rows(&d.join("a.csv"));
    assert_eq!(rows.len(), 15);
    assert_eq!(num(&rows[0], "images"), 4.0);
    // The truth column is the drifting pitch, 20″ cos θ: over 2/3 of an orbit (θ from 0
    // to 240°) it spans most of the 40″ peak to peak, and never more.
    let truth_pitch: Vec<f64> = rows.iter().map(|r| num(r, "pitch_deg_truth")).collect();
    let span = 3600.0
        * (truth_pitch.iter().cloned().fold(f64::MIN, f64::max)
            - truth_pitch.iter().cloned().fold(f64::MAX, f64::min));
    assert!(span > 30.0 && span < 40.0 + 1e-6, "{span}");

    let text = std::fs::read_to_string(&svg).unwrap();
    for f in ["pitch_deg", "roll_deg", "yaw_deg"] {
        assert_eq!(text.matches(&format!(">\n{f}\n</text>")).count(), 1, "{f}");
    }
    assert_eq!(text.matches(">\ntruth\n</text>").count(), 3);

    let bad = d.join("no-such-dir").join("track.svg");
    let o = track(&obs, &d.join("c.csv"), &["--plot", s(&bad)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no-such-dir/track.svg"), "{err}");
    assert!(!d.join("c.csv").exists(), "a failed track leaves no CSV");
}
