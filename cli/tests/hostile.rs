//! Hostile files through the real binary (docs/reliability.md, docs/spec.md §10): each crash
//! class and each silent wrong result once found in navcal, with its minimal input checked
//! in under `cli/tests/data/hostile/`; a bad file in a batch is reported and skipped; no
//! temporary or partial file survives any failure, a SIGKILL included; no output overwrites
//! an input; outputs get the umask's permissions.

mod common;
use common::{fails_with, navcal, ok, run, s, stderr};

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use navcal_images::extract::read_stars;

/// A checked-in hostile input.
fn hostile(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/hostile")
        .join(name)
}

/// A pinhole camera file of a `w` x `h` detector in `dir`.
fn camera(dir: &Path, w: usize, h: usize) -> PathBuf {
    let p = dir.join(format!("camera-{w}x{h}.toml"));
    std::fs::write(
        &p,
        format!(
            "[detector]\nwidth = {w}\nheight = {h}\npixel_pitch_mm = 0.0055\n\n[external]\npitch_deg = 0.0\nroll_deg = 0.0\nyaw_deg = 0.0\n\n[internal]\nmodel = \"pinhole\"\nfocal_mm = 50.0\nx0_px = 0.0\ny0_px = 0.0\n"
        ),
    )
    .unwrap();
    p
}

const W: usize = 96;
const H: usize = 80;

/// A 16-bit PNG of three stars on a noisy sky (`common::star_png`).
fn star_image(path: &Path, seed: u64) {
    let stars = [
        (20.3, 15.7, 30_000.0),
        (70.6, 40.1, 12_000.0),
        (40.0, 62.4, 6_000.0),
    ];
    common::star_png(path, W, H, &stars, seed);
}

/// The names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// No temporary or partial file of navcal's in `dir`.
fn no_temporaries(dir: &Path) {
    let left: Vec<String> = listing(dir)
        .into_iter()
        .filter(|n| n.ends_with(".tmp") || n.starts_with('.'))
        .collect();
    assert!(
        left.is_empty(),
        "left behind in {}: {left:?}",
        dir.display()
    );
}

/// Ten good images and one hostile file (last): the batch reports and skips the hostile one,
/// extracts the ten and leaves no temporary file.
fn batch_skips(hostile_file: &Path, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path(), W, H);
    let mut inputs = Vec::new();
    for i in 0..10 {
        let p = dir.path().join(format!("good_{i:02}.png"));
        star_image(&p, i);
        inputs.push(p);
    }
    inputs.push(hostile_file.to_path_buf());
    let out = dir.path().join("stars.csv");
    let mut args = vec![
        "extract",
        "--camera",
        s(&cam),
        "--out",
        s(&out),
        "--psf-sigma-px",
        "1.2",
    ];
    args.extend(inputs.iter().map(|p| s(p)));
    let t = Instant::now();
    let o = run(&args);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(t.elapsed() < Duration::from_secs(60), "{:?}", t.elapsed());
    assert!(err.contains("skipped image 10"), "{err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{err}");
    }
    assert!(
        !err.contains("panicked") && !err.contains("internal error"),
        "{err}"
    );
    let rows = read_stars(&out).unwrap();
    assert_eq!(rows.len(), 30, "three stars in each of the ten good images");
    assert!(rows.iter().all(|r| r.image < 10));
    no_temporaries(dir.path());
}

/// The PNG allocation bomb: a 68-byte PNG whose IHDR declares 200000 x 200000 pixels
/// (80 GB as 16-bit samples) is refused from its header before anything is allocated.
#[test]
fn a_png_declaring_200000_squared_pixels_is_refused_from_its_header() {
    let bomb = hostile("bomb-200000x200000.png");
    assert!(std::fs::metadata(&bomb).unwrap().len() < 100);
    batch_skips(
        &bomb,
        &[
            "bomb-200000x200000.png",
            "the header declares 200000 x 200000 pixels, the camera's detector is 96 x 80",
        ],
    );
}

/// The FITS UTF-8 panic: `COMMENTé` puts a two-byte character across byte 8 of a card.
#[test]
fn a_fits_card_with_a_multibyte_character_is_an_error_naming_file_and_card() {
    batch_skips(
        &hostile("comment-utf8.fits"),
        &[
            "comment-utf8.fits",
            "header card 6",
            "keyword COMMENT",
            "non-ASCII byte 0xc3 in column 8",
        ],
    );
}

/// Inf pixels (BITPIX −32) and 1e308 pixels (BITPIX −64, beyond f32) gave NaN centroids
/// and inf flux with exit 0; now each image is refused and nothing is written.
#[test]
fn an_image_of_non_finite_pixels_is_an_error_not_nan_stars() {
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path(), 16, 16);
    for (name, first) in [
        ("inf-pixel.fits", "the first at s = 7, l = 5: inf"),
        ("huge-pixels.fits", "the first at s = 0, l = 0: inf"),
    ] {
        let out = dir.path().join("stars.csv");
        let err = fails_with(
            &[
                "extract",
                "--camera",
                s(&cam),
                "--out",
                s(&out),
                s(&hostile(name)),
            ],
            &[name, "not finite numbers", first, "no image could be read"],
        );
        assert!(!err.to_lowercase().contains("nan,"), "{err}");
        assert!(!out.exists());
        no_temporaries(dir.path());
    }
}

/// A camera file with a huge detector: the default polynomial's start fit ran on an 8 px grid
/// of the whole detector (65536² aborted, 40000² hung at 2.7 GB). The fit's grid no longer
/// grows with the detector; a side beyond 65536 px is a clear error.
#[test]
fn a_huge_detector_neither_aborts_nor_hangs() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("obs.csv");
    for name in ["detector-65536x65536.toml", "detector-40000x40000.toml"] {
        let t = Instant::now();
        // The start polynomial is fitted before the observations are opened: reaching the
        // missing file shows the fit finished.
        fails_with(
            &[
                "calibrate",
                "--camera",
                s(&hostile(name)),
                "--obs",
                s(&missing),
                "--out",
                s(&dir.path().join("calib.json")),
            ],
            &["obs.csv"],
        );
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "{name}: {:?}",
            t.elapsed()
        );
    }
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&hostile("detector-4294967295x1024.toml")),
            "--obs",
            s(&missing),
            "--out",
            s(&dir.path().join("calib.json")),
        ],
        &[
            "detector-4294967295x1024.toml",
            "`width` must be a pixel count from 1 to 65536, got 4294967295",
        ],
    );
}

/// A scenario's detector has the camera file's limit too: `simulate` and `render` would
/// size per-pixel work from it.
#[test]
fn a_scenario_detector_beyond_the_limit_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("scenario.toml");
    std::fs::write(
        &sc,
        "seed = 1\nimages = 2\n[camera.detector]\nwidth = 70000\nheight = 512\npixel_pitch_mm = 0.021\n",
    )
    .unwrap();
    fails_with(
        &["simulate", s(&sc), "--out", s(&dir.path().join("sim"))],
        &[
            "camera.detector",
            "from 2 x 2 to 65536 x 65536 px, got 70000 x 512",
        ],
    );
}

/// A small valid observation CSV (no camera needed to convert it).
fn obs_csv(path: &Path, rows: usize) {
    use std::io::Write;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(f, "image,q0,q1,q2,q3,s,l,ra_deg,dec_deg").unwrap();
    for i in 0..rows {
        let s = (i % 500) as f64 + 0.25;
        let l = (i % 300) as f64 + 0.5;
        writeln!(
            f,
            "{},1,0,0,0,{s},{l},{},{}",
            i / 20,
            (i % 360) as f64,
            10.0
        )
        .unwrap();
    }
}

/// The Arrow IPC footer: one changed byte (a record batch's body length) made the reader
/// allocate 4.3 GB; other changes ask for petabytes and abort. The declared sizes are now
/// bounded by the file's length before anything is read.
#[test]
fn an_arrow_footer_declaring_more_than_the_file_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path(), W, H);
    for (name, needle) in [
        ("footer-body-length.arrow", "beyond the"),
        ("footer-length.arrow", "the footer declares"),
    ] {
        let t = Instant::now();
        fails_with(
            &[
                "calibrate",
                "--camera",
                s(&cam),
                "--obs",
                s(&hostile(name)),
                "--out",
                s(&dir.path().join("calib.json")),
            ],
            &[name, "not a valid Arrow IPC file", needle],
        );
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "{name}: {:?}",
            t.elapsed()
        );
    }
    no_temporaries(dir.path());
}

#[test]
fn lis_db_build_refuses_a_nan_region_and_an_absurd_epoch() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.db");
    let base = [
        "lis-db",
        "build",
        "--catalog",
        "synthetic:1:2000:7",
        "--fov-deg",
        "8..16",
        "--mag-limit",
        "7",
        "--out",
        s(&out),
    ];
    // `[flag, value]` added, or replacing the base's value of that flag.
    let with = |extra: &[&'static str]| {
        let mut v = base.to_vec();
        match v.iter().position(|a| *a == extra[0]) {
            Some(i) => v[i + 1] = extra[1],
            None => v.extend_from_slice(extra),
        }
        v
    };
    fails_with(
        &with(&["--region", "NaN,20,5"]),
        &["right ascension", "NaN"],
    );
    fails_with(
        &with(&["--region", "400,20,5"]),
        &["right ascension", "400"],
    );
    fails_with(&with(&["--epoch", "1e308"]), &["epoch", "1900", "2200"]);
    fails_with(&with(&["--mag-limit", "NaN"]), &["magnitude limit"]);
    assert!(!out.exists());
    no_temporaries(dir.path());
}

/// Same file under another spelling, a hard link or a symbolic link: each is caught,
/// nothing is written and the input is untouched.
#[test]
fn no_output_overwrites_an_input_of_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let obs = d.join("obs.csv");
    obs_csv(&obs, 40);
    let before = std::fs::read(&obs).unwrap();
    let cam = camera(d, 1024, 1024);
    let dotted = d.join(".").join("obs.csv");
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&cam),
            "--obs",
            s(&obs),
            "--out",
            s(&dotted),
        ],
        &[
            "--out",
            "--obs",
            "is the same file as",
            "never writes over an input",
        ],
    );
    fails_with(
        &[
            "calibrate",
            "--camera",
            s(&cam),
            "--obs",
            s(&obs),
            "--out",
            s(&d.join("calib.json")),
            "--attitude-sigma-arcsec",
            "3",
            "--attitude-out",
            s(&d.join("calib.json")),
        ],
        &["--out", "--attitude-out", "are the same file"],
    );
    fails_with(
        &["convert", s(&obs), s(&obs)],
        &["OUTPUT", "INPUT", "is the same file as"],
    );
    let hard = d.join("hard.arrow");
    std::fs::hard_link(&obs, &hard).unwrap();
    fails_with(
        &["convert", s(&obs), s(&hard)],
        &["OUTPUT", "INPUT", "hard.arrow"],
    );
    let sym = d.join("sym.arrow");
    std::os::unix::fs::symlink(&obs, &sym).unwrap();
    fails_with(
        &["convert", s(&obs), s(&sym)],
        &["OUTPUT", "INPUT", "sym.arrow"],
    );
    fails_with(
        &[
            "extract",
            "--camera",
            s(&cam),
            "--out",
            s(&cam),
            s(&hostile("inf-pixel.fits")),
        ],
        &["--out", "--camera", "is the same file as"],
    );
    fails_with(
        &[
            "evaluate",
            "--calib",
            s(&cam),
            "--truth",
            s(&cam),
            "--check",
            s(&obs),
            "--map-csv",
            s(&obs),
        ],
        &["--map-csv", "--check", "is the same file as"],
    );
    assert_eq!(
        std::fs::read(&obs).unwrap(),
        before,
        "the input is untouched"
    );
    assert!(!d.join("calib.json").exists());
    no_temporaries(d);
}

/// `--out nodir/sub/x.json` names the missing folder, not a temporary file, and says so
/// before any work.
#[test]
fn a_missing_output_folder_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let obs = dir.path().join("obs.csv");
    obs_csv(&obs, 40);
    let cam = camera(dir.path(), 1024, 1024);
    for args in [
        vec!["convert", s(&obs), "nodir/sub/x.arrow"],
        vec![
            "calibrate",
            "--camera",
            s(&cam),
            "--obs",
            s(&obs),
            "--out",
            "nodir/sub/x.json",
        ],
    ] {
        let o = navcal()
            .args(&args)
            .current_dir(dir.path())
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("directory nodir/sub does not exist"), "{err}");
        assert!(!err.contains(".tmp"), "{err}");
    }
    no_temporaries(dir.path());
}

/// Output files get 0666 & !umask (0644 under 022, 0640 under 027), like every Unix tool's.
#[test]
fn outputs_get_the_permissions_of_the_umask() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let obs = dir.path().join("obs.csv");
    obs_csv(&obs, 40);
    for (umask, mode) in [("022", 0o644), ("027", 0o640), ("077", 0o600)] {
        let out = dir.path().join(format!("obs-{umask}.arrow"));
        let o = std::process::Command::new("sh")
            .arg("-c")
            .arg(format!(
                "umask {umask} && exec \"$0\" convert \"$1\" \"$2\""
            ))
            .arg(env!("CARGO_BIN_EXE_navcal"))
            .arg(&obs)
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let got = std::fs::metadata(&out).unwrap().permissions().mode() & 0o777;
        assert_eq!(got, mode, "umask {umask}: mode {got:o}");
    }
}

/// SIGKILL mid-write: no clean-up code survives it, so the file being written must have no
/// name until it is complete (Linux `O_TMPFILE`). The child is killed while it holds the
/// unnamed output open in the folder; afterwards the folder holds only the input.
#[cfg(target_os = "linux")]
#[test]
fn a_process_killed_mid_write_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let obs = dir.path().join("obs.csv");
    obs_csv(&obs, 400_000);
    let out = dir.path().join("obs.arrow");
    let mut child = navcal()
        .args(["convert", s(&obs), s(&out)])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let fds = PathBuf::from(format!("/proc/{}/fd", child.id()));
    let folder = std::fs::canonicalize(dir.path()).unwrap();
    let writing = || {
        std::fs::read_dir(&fds)
            .into_iter()
            .flatten()
            .flatten()
            .any(|e| {
                std::fs::read_link(e.path()).is_ok_and(|t| {
                    t.parent() == Some(folder.as_path())
                        && t.to_string_lossy().ends_with("(deleted)")
                })
            })
    };
    let t = Instant::now();
    while !writing() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the conversion ended before it was seen writing"
        );
        assert!(t.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert_eq!(listing(dir.path()), vec!["obs.csv".to_string()]);
}

/// `los` validated nothing before writing: a header and the good rows reached stdout, then
/// it failed (a `> los.csv` redirect kept a truncated file). Now a bad row anywhere means
/// nothing on stdout.
#[test]
fn los_writes_nothing_when_any_row_is_bad() {
    let dir = tempfile::tempdir().unwrap();
    let calib = hostile("calib-strict.json");
    let pixels = dir.path().join("pixels.csv");
    std::fs::write(&pixels, "s,l\n10,20\n30,40\n5000,5000\n").unwrap();
    let o = run(&["los", "--calib", s(&calib), "--pixels", s(&pixels)]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        o.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(stderr(&o).contains("pixels.csv:4"), "{}", stderr(&o));
    std::fs::write(&pixels, "s,l\n10,20\n30,40\n").unwrap();
    let o = ok(&["los", "--calib", s(&calib), "--pixels", s(&pixels)]);
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 3);
}

/// Extreme finite coefficients (`k1 = 1e308`, `pixel_pitch_mm = 1e308`) printed NaN or a
/// `0,0,0` line of sight with exit 0; now an error naming the row and the parameter.
#[test]
fn los_refuses_a_calibration_whose_numbers_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let pixels = dir.path().join("pixels.csv");
    std::fs::write(&pixels, "s,l\n10,20\n").unwrap();
    for (name, param) in [
        ("calib-k1-1e308.json", "k1 = 1e308"),
        ("calib-pitch-1e308.json", "pixel_pitch_mm = 1e308"),
    ] {
        let o = run(&["los", "--calib", s(&hostile(name)), "--pixels", s(&pixels)]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(
            o.stdout.is_empty(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(err.contains("pixels.csv:2"), "{err}");
        assert!(err.contains("gives no line of sight"), "{err}");
        assert!(err.contains(param), "{name}: {err}");
    }
}

/// `calibrate --images` over a rendered batch with the PNG bomb and the FITS card among its
/// images: both are reported and skipped, the calibration is written, nothing else is left.
#[test]
fn calibrate_images_skips_hostile_images_and_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../adapters/images/configs/render-small.toml");
    let r = d.join("r");
    ok(&["render", s(&config), "--out", s(&r)]);
    for name in ["bomb-200000x200000.png", "comment-utf8.fits"] {
        std::fs::copy(hostile(name), r.join(format!("zz_{name}"))).unwrap();
    }
    let out = d.join("calib.json");
    let o = ok(&[
        "calibrate",
        "--camera",
        s(&r.join("camera.toml")),
        "--images",
        s(&r),
        "--attitude",
        s(&r.join("attitude.csv")),
        "--catalog",
        "synthetic",
        "--out",
        s(&out),
        "--model",
        "pinhole",
        "--scheme",
        "external-only",
        "--quiet",
    ]);
    let err = stderr(&o);
    for n in [
        "zz_bomb-200000x200000.png",
        "zz_comment-utf8.fits",
        "non-ASCII byte",
    ] {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{err}");
    }
    assert!(err.contains("skipped image"), "{err}");
    assert!(out.exists());
    no_temporaries(d);
    no_temporaries(&r);
}

/// `export` and `import` refuse an `--out` that is their own input, as every command does:
/// before, `export --calib calib.json --out calib.json` turned the calibration into a FITS
/// header with exit 0.
#[test]
fn export_and_import_never_write_over_their_input() {
    let dir = tempfile::tempdir().unwrap();
    let calib = dir.path().join("calib.json");
    std::fs::write(&calib, "{}").unwrap();
    let before = std::fs::read(&calib).unwrap();
    for to in ["fits-wcs", "opencv"] {
        fails_with(
            &[
                "export",
                "--calib",
                s(&calib),
                "--to",
                to,
                "--attitude",
                "1,0,0,0",
                "--out",
                s(&calib),
            ],
            &["--out", "--calib", "is the same file as"],
        );
    }
    let wcs = dir.path().join("p.wcs");
    std::fs::write(&wcs, "SIMPLE  =                    T").unwrap();
    fails_with(
        &[
            "import",
            "wcs",
            s(&wcs),
            "--pixel-pitch-mm",
            "0.021",
            "--out",
            s(&wcs),
        ],
        &["--out", "FILES", "is the same file as"],
    );
    fails_with(
        &["import", "spice", s(&calib), s(&wcs), "--out", s(&wcs)],
        &["--out", "FILES", "is the same file as"],
    );
    assert_eq!(std::fs::read(&calib).unwrap(), before);
}

/// `export --to spice --out FILE` onto an existing file says a SPICE export is a folder, not
/// "File exists (os error 17)", and a write error names its path once (issue 27).
#[test]
fn export_errors_say_what_to_do_and_name_the_path_once() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    ok(&["simulate", "--out", s(&sim)]);
    let calib = dir.path().join("calib.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&calib),
    ]);
    let file = dir.path().join("k.tf");
    std::fs::write(&file, "mine").unwrap();
    let err = fails_with(
        &[
            "export",
            "--calib",
            s(&calib),
            "--to",
            "spice",
            "--out",
            s(&file),
        ],
        &["k.tf is a file", "folder"],
    );
    assert!(!err.contains("os error 17"), "{err}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    // A folder where the file should go: refused by the atomic writer, said once.
    let folder = dir.path().join("cam.xml");
    std::fs::create_dir(&folder).unwrap();
    let err = fails_with(
        &[
            "export",
            "--calib",
            s(&calib),
            "--to",
            "opencv",
            "--allow-residual",
            "--out",
            s(&folder),
        ],
        &["cam.xml", "directory"],
    );
    assert!(err.matches("cam.xml").count() <= 2, "{err}");
    assert!(err.matches("cannot write").count() <= 1, "{err}");
    // A calibration given to `import tetra3` is named for what it is.
    fails_with(
        &[
            "import",
            "tetra3",
            s(&calib),
            "--camera",
            s(&sim.join("camera.toml")),
            "--out",
            s(&dir.path().join("t3.csv")),
        ],
        &["calib.json", "this is a calibration result", "not a tetra3"],
    );
}
