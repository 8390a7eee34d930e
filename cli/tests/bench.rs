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
