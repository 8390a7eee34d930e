//! What the commands print a person, through the real binary: `calibrate`'s stage lines in
//! words with px and arcsec (the same physical RMS whatever the weighting) and its parameter
//! table with 1-σ and units; `simulate`'s image counts; help texts that say what the
//! command does (evaluate's CSV, every output file of compare; a text for every flag of
//! every command is cli/tests/first_use.rs's);
//! `bench` without internal target notes, and `bench --peer` failing before measuring when
//! the peer's Python lacks numpy/scipy.

mod common;
use common::{navcal, noisy_simulation, number_after, ok, s};

use std::path::Path;

/// A noisy simulation (0.3 px centroids, 3" attitude) of `images` images in `dir/sim`.
fn simulate(dir: &Path, images: usize) -> (std::path::PathBuf, String) {
    let (out, o) = noisy_simulation(dir, images, 20, "[catalog]\ncount = 400000\n");
    (out, String::from_utf8_lossy(&o.stderr).into_owned())
}

fn stage_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.contains(": stage ")).collect()
}

#[test]
fn calibrate_prints_stages_in_words_and_units_and_parameters_with_sigma() {
    let tmp = tempfile::tempdir().unwrap();
    let (sim, _) = simulate(tmp.path(), 200);
    let base = |out: &str| {
        vec![
            "calibrate".to_string(),
            "--camera".into(),
            s(&sim.join("camera.toml")).into(),
            "--obs".into(),
            s(&sim.join("obs.csv")).into(),
            "--out".into(),
            s(&tmp.path().join(out)).into(),
        ]
    };
    let plain = base("plain.json");
    let plain = ok(&plain.iter().map(String::as_str).collect::<Vec<_>>());
    let plain = String::from_utf8_lossy(&plain.stderr).into_owned();
    let with = |out: &str, extra: &[&str]| {
        let mut v = base(out);
        v.extend(extra.iter().map(|x| x.to_string()));
        let o = ok(&v.iter().map(String::as_str).collect::<Vec<_>>());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let centroid = with("centroid.json", &["--centroid-sigma-px", "0.3"]);
    let attitude = with(
        "attitude.json",
        &["--centroid-sigma-px", "0.3", "--attitude-sigma-arcsec", "3"],
    );

    for err in [&plain, &centroid, &attitude] {
        assert!(
            !err.contains("Converged {") && !err.contains("IterationCap {"),
            "{err}"
        );
        let stages = stage_lines(err);
        assert_eq!(stages.len(), 2, "two stepwise stages:\n{err}");
        for (line, name) in stages.iter().zip(["external", "internal"]) {
            assert!(
                line.contains(&format!("stage {name}: converged (")),
                "{line}"
            );
            assert!(
                line.contains(" iterations; ") || line.contains(" iteration; "),
                "{line}"
            );
            assert!(line.contains("scaled condition number "), "{line}");
            let px = number_after(line, "rms per axis");
            let arcsec = number_after(line, "px =");
            // The simulated camera: F = 100 000 px, an IFOV of 2.063"/px.
            assert!((2.05..2.07).contains(&(arcsec / px)), "{line}");
        }
    }
    let internal_px = |err: &str| number_after(stage_lines(err)[1], "rms per axis");
    // Uniform σ's do not move the solution: the physical RMS is the same number (to the
    // last printed digit), only the whitened value is new, and it is px / σ.
    assert_eq!(
        internal_px(&plain),
        internal_px(&centroid),
        "{plain}\n{centroid}"
    );
    assert!(!plain.contains("whitened"), "{plain}");
    let wh = number_after(stage_lines(&centroid)[1], "whitened");
    assert!(
        (wh - internal_px(&centroid) / 0.3).abs() < 1e-3,
        "whitened {wh}"
    );
    // Raw residuals: 0.3 px of centroid noise ⊕ 3" of attitude noise (1.45 px) ≈ 1.48 px;
    // after the per-image attitude corrections only the centroid noise, 0.3 px, is left
    // (to 15 %), and its whitened value is ≈ 1.
    let p = internal_px(&plain);
    assert!((1.3..1.7).contains(&p), "unit weights: {p} px");
    let a_line = stage_lines(&attitude)[1];
    assert!(
        a_line.contains("rms per axis after the per-image attitude corrections "),
        "{a_line}"
    );
    let a = number_after(a_line, "attitude corrections");
    assert!(
        (0.255..0.345).contains(&a),
        "with the attitude nuisance: {a} px"
    );
    let wh = number_after(a_line, "whitened");
    assert!((0.85..1.15).contains(&wh), "whitened {wh}");

    // Parameters: external in degrees with σ in arcsec; polynomial coefficients in file units.
    assert!(
        plain.contains("parameters (value ± formal 1-σ):"),
        "{plain}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("plain.json")).unwrap())
            .unwrap();
    let formal = json["formal"]["parameters"].as_array().unwrap();
    for name in ["pitch", "roll", "yaw"] {
        let line = plain
            .lines()
            .find(|l| {
                l.trim_start_matches("navcal:")
                    .trim_start()
                    .starts_with(&format!("{name} "))
            })
            .unwrap_or_else(|| panic!("no {name} line:\n{plain}"));
        assert!(
            line.contains(" deg ± ") && line.ends_with(" arcsec"),
            "{line}"
        );
        // The calibration file's formal σ (degrees), in arcseconds to the printed digits.
        let sd = number_after(line, "±");
        let file_sd = formal
            .iter()
            .find(|f| f["name"] == name)
            .and_then(|f| f["std_dev"].as_f64())
            .unwrap();
        assert!(
            (sd - file_sd * 3600.0).abs() < 1e-3,
            "{line} vs {file_sd} deg"
        );
    }
    let ax0 = plain
        .lines()
        .find(|l| {
            l.trim_start_matches("navcal:")
                .trim_start()
                .starts_with("ax0 ")
        })
        .unwrap_or_else(|| panic!("no ax0 line:\n{plain}"));
    assert!(ax0.contains(" ± "), "{ax0}");
}

#[test]
fn simulate_counts_images_and_images_with_stars() {
    let tmp = tempfile::tempdir().unwrap();
    let (sim, err) = simulate(tmp.path(), 120);
    let text = std::fs::read_to_string(sim.join("obs.csv")).unwrap();
    let mut images: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    images.dedup();
    let want = format!(
        "from 120 images ({} of them with identified stars)",
        images.len()
    );
    assert!(err.contains(&want), "{want:?} not in {err}");
}

fn help(args: &[&str]) -> String {
    let mut a = args.to_vec();
    a.push("--help");
    String::from_utf8_lossy(&ok(&a).stdout).into_owned()
}

#[test]
fn help_texts_say_what_the_commands_do() {
    let ev = help(&["evaluate"]);
    assert!(ev.contains("instead of the default CSV"), "{ev}");
    let cmp = help(&["compare"]);
    for f in [
        "compare.md",
        "compare.json",
        "condition.svg",
        "map-error.svg",
        "correlation-joint-strict.svg",
        "correlation-joint-strict-end.svg",
    ] {
        assert!(cmp.contains(f), "compare --help lacks {f}:\n{cmp}");
    }
    // That every flag of every command has a text: cli/tests/first_use.rs.
}

#[test]
fn bench_peer_without_numpy_fails_before_measuring() {
    let tmp = tempfile::tempdir().unwrap();
    // A Python without numpy, whatever this machine has installed.
    let py = tmp.path().join("python-without-numpy");
    std::fs::write(
        &py,
        "#!/bin/sh\necho \"ModuleNotFoundError: No module named 'numpy'\" >&2\nexit 1\n",
    )
    .unwrap();
    std::process::Command::new("chmod")
        .arg("+x")
        .arg(&py)
        .status()
        .unwrap();
    let peer = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/bench/peer.py");
    let t0 = std::time::Instant::now();
    let o = navcal()
        .args(["bench", "--quick", "--peer", peer, "--python", s(&py)])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("No module named 'numpy'"), "{err}");
    assert!(
        err.contains("pip install -r docs/bench/requirements.txt"),
        "{err}"
    );
    // Nothing measured: no table printed, and well under the quick run's time.
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(t0.elapsed().as_secs_f64() < 5.0, "{:?}", t0.elapsed());
}

/// `navcal los … | head`: a reader that stops early ends navcal as it ends every Unix tool
/// (SIGPIPE), never as a panic reported as an internal error.
#[test]
fn a_closed_pipe_on_stdout_ends_quietly() {
    use std::io::Read;
    use std::process::Stdio;
    let tmp = tempfile::tempdir().unwrap();
    let (sim, _) = simulate(tmp.path(), 20);
    let calib = tmp.path().join("calib.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&calib),
        "--scheme",
        "external-only",
    ]);
    let pixels = tmp.path().join("pixels.csv");
    let mut text = String::from("s,l\n");
    for i in 0..20_000 {
        text.push_str(&format!("{},{}\n", i % 512, (i / 512) % 512));
    }
    std::fs::write(&pixels, text).unwrap();
    let mut child = navcal()
        .args(["los", "--calib", s(&calib), "--pixels", s(&pixels)])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!stderr.contains("internal error"), "{stderr}");
    use std::os::unix::process::ExitStatusExt;
    // SIGPIPE is signal 13 on Linux.
    assert_eq!(status.signal(), Some(13), "{status:?}: {stderr}");
}

/// `los` says what it ignores and refuses what has no effect (issue 27): attitude columns
/// with `--frame adcs` are a warning (the answer is in the ADCS frame), `--t`/`--temp-c` for
/// a calibration without a time or temperature dependence an error.
#[test]
fn los_warns_about_ignored_attitudes_and_refuses_conditions_it_does_not_use() {
    let dir = tempfile::tempdir().unwrap();
    let (sim, _) = simulate(dir.path(), 30);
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
    let px = dir.path().join("px.csv");
    std::fs::write(&px, "s,l,q0,q1,q2,q3\n100,200,0.5,0.5,0.5,0.5\n").unwrap();
    let o = ok(&["los", "--calib", s(&calib), "--pixels", s(&px)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("q0..q3") && err.contains("ADCS frame"),
        "{err}"
    );
    let o = ok(&[
        "los",
        "--calib",
        s(&calib),
        "--pixels",
        s(&px),
        "--frame",
        "inertial",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).is_empty());
    for flag in ["--t", "--temp-c"] {
        common::fails_with(
            &["los", "--calib", s(&calib), "--pixels", s(&px), flag, "5"],
            &[flag, "calib.json", "dependence", "drop"],
        );
    }
}

/// A unit slip in the camera file (21 µm pixels written as `pixel_pitch_mm = 21`) is a
/// warning at the file that says what to check, not a mystery far downstream (issue 27).
#[test]
fn an_implausible_camera_file_is_a_warning_naming_the_unit() {
    let dir = tempfile::tempdir().unwrap();
    let (sim, _) = simulate(dir.path(), 40);
    let text = std::fs::read_to_string(sim.join("camera.toml")).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("pixel_pitch_mm"))
        .expect("the camera file gives its pixel pitch");
    let slipped = dir.path().join("camera.toml");
    std::fs::write(&slipped, text.replace(line, "pixel_pitch_mm = 21.0")).unwrap();
    let o = common::run(&[
        "calibrate",
        "--camera",
        s(&slipped),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&dir.path().join("c.json")),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("warning")
            && err.contains("pixel_pitch_mm = 21")
            && err.contains("millimetres"),
        "{err}"
    );
    assert!(err.contains("field of"), "{err}");
    // The shipped camera gives no such warning.
    let o = ok(&[
        "calibrate",
        "--camera",
        s(&sim.join("camera.toml")),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&dir.path().join("c.json")),
    ]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("warning: "));
}

/// `los --frame-column` names the output's frame in a trailing `frame` column, and
/// navcal_io's reader reads both shapes back: the same numbers as the plain `s,l,x,y,z`
/// output (whose contract is unchanged), the frame `None` there and the queried one here.
#[test]
fn the_los_frame_column_names_the_frame_and_reads_back() {
    use navcal_io::los_file::read_los;
    use navcal_io::pixels::Frame;
    let dir = tempfile::tempdir().unwrap();
    let (sim, _) = simulate(dir.path(), 30);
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
    let px = dir.path().join("px.csv");
    std::fs::write(
        &px,
        "s,l,q0,q1,q2,q3\n100,200,0.5,0.5,0.5,0.5\n0.25,511,1,0,0,0\n",
    )
    .unwrap();
    let los = |name: &str, extra: &[&str]| {
        let mut a = vec!["los", "--calib", s(&calib), "--pixels", s(&px)];
        a.extend(extra);
        let path = dir.path().join(name);
        std::fs::write(&path, ok(&a).stdout).unwrap();
        (
            std::fs::read_to_string(&path).unwrap(),
            read_los(&path).unwrap(),
        )
    };
    let (plain_text, plain) = los("plain.csv", &["--frame", "inertial"]);
    assert!(plain_text.starts_with("s,l,x,y,z\n"), "{plain_text}");
    assert!(plain.iter().all(|r| r.frame.is_none()));
    for (frame, want) in [("inertial", Frame::Inertial), ("adcs", Frame::Adcs)] {
        let (text, rows) = los(
            &format!("{frame}.csv"),
            &["--frame", frame, "--frame-column"],
        );
        assert!(text.starts_with("s,l,x,y,z,frame\n"), "{text}");
        assert!(text.lines().nth(1).unwrap().ends_with(&format!(",{frame}")));
        assert_eq!(rows.len(), 2);
        assert_eq!((rows[1].s.as_str(), rows[1].l.as_str()), ("0.25", "511"));
        assert!(rows.iter().all(|r| r.frame == Some(want)), "{rows:?}");
        assert!(rows.iter().all(|r| (r.u.norm() - 1.0).abs() < 1e-12));
        if want == Frame::Inertial {
            // The added column changes no number of the contracted five.
            for (a, b) in rows.iter().zip(&plain) {
                assert_eq!(a.u, b.u);
            }
        } else {
            // A different frame: the quaternion (0.5, 0.5, 0.5, 0.5) turns every direction.
            assert!((rows[0].u - plain[0].u).norm() > 0.1);
        }
    }
    // A frame the reader does not know is an error at its line and column.
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "s,l,x,y,z,frame\n1,2,0,0,1,body\n").unwrap();
    let e = read_los(&bad).unwrap_err().to_string();
    assert!(e.contains(":2:6") && e.contains("body"), "{e}");
}

/// Without `--out`, `run` and `compare` write into `out/COMMAND/CONFIG` under the current
/// directory (each config its own folder, say so, and name it in `--help`); the studies'
/// defaults are distinct from them and from each other (issue 27).
#[test]
fn default_output_folders_are_distinct_per_command_and_config() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = |name: &str, seed: u32| {
        let text = format!(
            "name = \"{name}\"\n[scenario]\nseed = {seed}\nimages = 40\n[scenario.catalog]\ncount = 400000\n\
             [calibration]\nmodel = {{ kind = \"pinhole\" }}\nstart = \"ground\"\n\
             [calibration.scheme]\nname = \"external\"\n[[calibration.scheme.stages]]\nname = \"external\"\nfree = [\"external\"]\n\
             [calibration.solver]\nkind = \"gauss_newton\"\n"
        );
        let p = d.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        p
    };
    let (a, b) = (cfg("first", 3), cfg("second", 4));
    for c in [&a, &b] {
        let o = navcal()
            .current_dir(d)
            .args(["run", s(c)])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        let stem = c.file_stem().unwrap().to_str().unwrap();
        let want = std::path::Path::new("out").join("run").join(stem);
        assert!(
            err.contains(&format!("written to {}", want.display())),
            "{err}"
        );
        assert!(d.join(&want).join("results.json").is_file());
    }
    let first = std::fs::read_to_string(d.join("out/run/first/results.json")).unwrap();
    let second = std::fs::read_to_string(d.join("out/run/second/results.json")).unwrap();
    assert_ne!(first, second, "the second run overwrote the first");
    let help_of = |args: &[&str]| {
        let mut a = args.to_vec();
        a.push("--help");
        String::from_utf8(ok(&a).stdout).unwrap()
    };
    assert!(help_of(&["run"]).contains("default out/run/CONFIG"));
    assert!(help_of(&["compare"]).contains("default out/compare/CONFIG"));
    let mc = help_of(&["study", "mc"]);
    let robust = help_of(&["study", "robust"]);
    assert!(mc.contains("[default: out/study-mc]"), "{mc}");
    assert!(robust.contains("[default: out/study-robust]"), "{robust}");
}
