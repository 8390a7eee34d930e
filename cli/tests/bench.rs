//! `navcal bench --quick` end to end: every table row parses, every number is finite and
//! positive, and the runs on 1 and 2 threads, CSV and Arrow agree to 1e-9 relative.

use std::process::Command;

#[test]
fn quick_bench_prints_a_table_of_positive_finite_numbers() {
    let out = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(["bench", "--quick"])
        .output()
        .expect("run navcal bench");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench failed: {stderr}\n{stdout}");
    // The measurements, not navcal's internal targets for them (those are docs/benchmarks.md's).
    assert!(
        !stdout.contains("target"),
        "a target note is printed:\n{stdout}"
    );
    let mut rows = 0;
    let mut sections = 0;
    for line in stdout.lines() {
        if line.starts_with("### ") {
            sections += 1;
        }
        if !line.starts_with("| ") || line.starts_with("| measure ") {
            continue;
        }
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 4, "row {line:?} has {} cells", cells.len());
        let v: f64 = cells[1]
            .parse()
            .unwrap_or_else(|_| panic!("value of {line:?} is not a number"));
        assert!(v.is_finite(), "{line:?}");
        if cells[0].starts_with("largest relative difference") {
            assert!((0.0..=1e-9).contains(&v), "runs disagree: {line:?}");
        } else {
            assert!(v > 0.0, "{line:?} is not positive");
        }
        rows += 1;
    }
    assert_eq!(sections, 5, "expected five tables:\n{stdout}");
    // 4 folds + 9 thread rows + 3 file rows + 5 runs x 4 + 1 agreement + 2 sizes x 2.
    assert_eq!(rows, 4 + 9 + 3 + 20 + 1 + 4, "rows:\n{stdout}");
}

#[test]
fn generate_writes_a_data_set_calibrate_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_navcal");
    let st = Command::new(exe)
        .args(["bench", "--generate"])
        .arg(dir.path())
        .args(["--rows", "3000"])
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(dir.path().join("obs.csv")).unwrap();
    assert_eq!(text.lines().count(), 3001);
    let out = Command::new(exe)
        .arg("calibrate")
        .arg("--camera")
        .arg(dir.path().join("camera.toml"))
        .arg("--obs")
        .arg(dir.path().join("obs.csv"))
        .arg("--out")
        .arg(dir.path().join("calib.json"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The cells of the rows of `bench extract`'s first table (the one per tool).
fn extract_rows(stdout: &str) -> Vec<Vec<String>> {
    stdout
        .lines()
        .skip_while(|l| !l.starts_with("### Star extraction"))
        .filter(|l| l.starts_with("| ") && !l.starts_with("| tool "))
        .take_while(|l| !l.starts_with("| threads "))
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}

#[test]
fn bench_extract_scores_navcal_against_the_rendered_truth() {
    let out = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(["bench", "extract", "--images", "2", "--reps", "1"])
        .output()
        .expect("run navcal bench extract");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = extract_rows(&stdout);
    assert_eq!(rows.len(), 2, "two navcal rows:\n{stdout}");
    for r in &rows {
        assert_eq!(r.len(), 11, "{r:?}");
        for c in [1, 2, 3, 4, 5] {
            let v: f64 = r[c].parse().unwrap();
            assert!(v.is_finite() && v > 0.0, "{r:?}");
        }
        // "99.75 % (390/391)": 2 frames of 196 stars, ~195 of them at SNR ≥ 10 a frame.
        let pct: f64 = r[6].split_whitespace().next().unwrap().parse().unwrap();
        assert!(pct >= 99.0, "completeness {r:?}");
        // "1 in 2 frames": 21 hot pixels and 4 cosmic rays a frame are on.
        let false_det: usize = r[7].split_whitespace().next().unwrap().parse().unwrap();
        assert!(false_det <= 2, "false detections {r:?}");
    }
    // The PSF fit at SNR ≥ 100 (σ 1.2 px): near its bound, ≈ 0.01 px.
    let psf_bright: f64 = rows[0][10].parse().unwrap();
    assert!(psf_bright < 0.02, "{:?}", rows[0]);
    let weighted_faint: f64 = rows[1][8].parse().unwrap();
    let psf_faint: f64 = rows[0][8].parse().unwrap();
    assert!(
        psf_faint < weighted_faint,
        "the PSF fit beats the weighted centroid at SNR 10–30"
    );
    assert!(stdout.contains("| 2 |"), "the threads table:\n{stdout}");
}

#[test]
fn bench_extract_peer_without_its_python_fails_fast_with_the_install_command() {
    let t0 = std::time::Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(["bench", "extract", "--peer", "sep,photutils", "--python"])
        .arg("/nonexistent/python")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("pip install sep photutils astropy numpy"),
        "{err}"
    );
    assert!(t0.elapsed().as_secs_f64() < 5.0, "took {:?}", t0.elapsed());
    let out = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(["bench", "extract", "--peer", "sextractor"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("the peers are sep and photutils"));
}
