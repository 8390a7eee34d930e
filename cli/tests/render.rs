//! `navcal render` through the real binary: the `--help` example runs, writes its files, and
//! the counts of attitude.csv and stars_truth.csv agree with the images written; a bad
//! `--format` or scenario is a clean error.

use std::path::{Path, PathBuf};
use std::process::Command;

fn navcal() -> Command {
    Command::new(env!("CARGO_BIN_EXE_navcal"))
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn the_help_example_renders_a_small_scenario() {
    let help = navcal().args(["render", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout).to_string();
    let example =
        "navcal render adapters/images/configs/render-small.toml --out render/ --format fits";
    assert!(help.contains(example), "{help}");

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("render");
    for format in ["fits", "png"] {
        let o = navcal()
            .current_dir(repo_root())
            .args([
                "render",
                "adapters/images/configs/render-small.toml",
                "--out",
            ])
            .arg(&out)
            .args(["--format", format])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        // 4 images (the scenario's `images`), one attitude row each.
        let att = std::fs::read_to_string(out.join("attitude.csv")).unwrap();
        let rows: Vec<&str> = att.lines().collect();
        assert_eq!(rows[0], "image,file,q0,q1,q2,q3,t");
        assert_eq!(rows.len(), 1 + 4);
        for (k, r) in rows[1..].iter().enumerate() {
            let file = r.split(',').nth(1).unwrap();
            assert_eq!(file, format!("image_{k:05}.{format}"));
            assert!(out.join(file).is_file(), "{file}");
        }
        let truth = std::fs::read_to_string(out.join("stars_truth.csv")).unwrap();
        let n = truth.lines().count() - 1;
        assert!(
            err.contains(&format!("4 images with {n} stars")),
            "stderr {err} vs {n} rows"
        );
        for f in ["camera.toml", "truth.json", "defects.csv", "scenario.toml"] {
            assert!(out.join(f).is_file(), "{f}");
        }
    }
    // The ground camera is a camera file calibrate reads.
    navcal_io::camera_file::CameraFile::read(out.join("camera.toml")).unwrap();
}

#[test]
fn bad_render_inputs_are_clean_errors() {
    let dir = tempfile::tempdir().unwrap();
    let o = navcal()
        .current_dir(repo_root())
        .args([
            "render",
            "adapters/images/configs/render-small.toml",
            "--out",
        ])
        .arg(dir.path())
        .args(["--format", "jpeg"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--format \"jpeg\": expected fits, tiff or png"),
        "{err}"
    );

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "images = 2\n[render]\nbit_depth = 20\n").unwrap();
    let o = navcal()
        .arg("render")
        .arg(&bad)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("render.bit_depth") && err.contains("1..=16"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}
