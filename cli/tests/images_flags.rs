//! `navcal calibrate --images` takes the extraction and identification flags of `navcal
//! extract` and `navcal identify` (one shared definition): with non-default flags its stars,
//! observation and report files are those the two commands write with the same flags, and
//! differ from the defaults'; a bad flag value is refused before any image is read.

use std::path::Path;
use std::process::Command;

fn navcal(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("navcal runs")
}

fn ok(args: &[&str], dir: &Path) {
    let o = navcal(args, dir);
    assert!(
        o.status.success(),
        "navcal {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn calibrate_images_passes_the_extract_and_identify_flags() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../adapters/images/configs/render-small.toml");
    ok(&["render", config.to_str().unwrap(), "--out", "r"], d);
    let calibrate = |out: &str, flags: &[&str]| {
        let mut args = vec![
            "calibrate",
            "--camera",
            "r/camera.toml",
            "--images",
            "r/",
            "--attitude",
            "r/attitude.csv",
            "--catalog",
            "synthetic",
            "--out",
            out,
            "--model",
            "pinhole",
            "--scheme",
            "external-only",
            "--quiet",
        ];
        args.extend_from_slice(flags);
        navcal(&args, d)
    };
    let extract_flags = ["--psf-sigma-px", "0.7", "--threshold-sigma", "8"];
    let identify_flags = ["--tolerance-px", "6", "--min-stars", "5"];
    let flags: Vec<&str> = extract_flags
        .iter()
        .chain(&identify_flags)
        .copied()
        .collect();
    let o = calibrate("flags.json", &flags);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = calibrate("default.json", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut extract = vec![
        "extract",
        "--camera",
        "r/camera.toml",
        "--out",
        "stars.csv",
        "r/",
    ];
    extract.extend_from_slice(&extract_flags);
    ok(&extract, d);
    let mut identify = vec![
        "identify",
        "--camera",
        "r/camera.toml",
        "--stars",
        "stars.csv",
        "--attitude",
        "r/attitude.csv",
        "--catalog",
        "synthetic",
        "--out",
        "obs.csv",
        "--report",
        "report.csv",
    ];
    identify.extend_from_slice(&identify_flags);
    ok(&identify, d);
    let read = |f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert_eq!(read("flags.stars.csv"), read("stars.csv"));
    assert_eq!(read("flags.obs.csv"), read("obs.csv"));
    assert_eq!(read("flags.identify.csv"), read("report.csv"));
    // The flags changed something: a higher threshold finds fewer stars.
    let rows = |f: &str| read(f).lines().count();
    assert!(
        rows("flags.stars.csv") < rows("default.stars.csv"),
        "{} vs {} stars",
        rows("flags.stars.csv"),
        rows("default.stars.csv")
    );

    let o = calibrate("bad.json", &["--psf-sigma-px", "0"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("psf-sigma-px"), "{err}");
    assert!(!d.join("bad.stars.csv").exists());
}
