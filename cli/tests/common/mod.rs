//! Helpers the CLI's tests share: running the binary, checking how it exits, and reading the
//! CSV files it writes. Each test file uses a part of them, hence the `dead_code` allowance.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Output};

/// The `navcal` binary under test, as a command to add arguments to.
pub fn navcal() -> Command {
    Command::new(env!("CARGO_BIN_EXE_navcal"))
}

/// Runs the `navcal` binary under test.
pub fn run(args: &[&str]) -> Output {
    navcal().args(args).output().expect("navcal runs")
}

/// A run's standard error, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit status `code`, no panic or internal error, and stderr mentions every one of
/// `needles` (the exit codes of docs/spec.md §10).
pub fn exits_with(args: &[&str], code: i32, needles: &[&str]) -> Output {
    let o = run(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "navcal {args:?}: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("internal error"),
        "{err}"
    );
    for n in needles {
        assert!(err.contains(n), "stderr of {args:?} lacks {n:?}:\n{err}");
    }
    o
}

/// An error navcal reports (exit status 1) mentioning every one of `needles`; its stderr.
pub fn fails_with(args: &[&str], needles: &[&str]) -> String {
    stderr(&exits_with(args, 1, needles))
}

/// Runs it and asserts success, with its stderr in the message.
pub fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(
        o.status.success(),
        "navcal {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Rows of a CSV file as name → text maps.
pub fn csv_rows(p: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

/// A number of a CSV row, by column name.
pub fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|e| panic!("{key} = {:?}: {e}", row[key]))
}

/// A 16-bit PNG of `stars` (s, l, flux in ADU; Gaussian PSF σ 1.2 px) on a 1000 ADU sky with
/// seeded Gaussian noise of σ 8 ADU, `w` x `h` pixels.
pub fn star_png(path: &Path, w: usize, h: usize, stars: &[(f64, f64, f64)], seed: u64) {
    use navcal_images::extract::psf::pixel_fraction;
    use navcal_images::formats::{write_image, Format, SampleType, WriteOptions};
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = rand_distr::Normal::new(0.0, 8.0).unwrap();
    let mut px = Vec::with_capacity(w * h);
    for l in 0..h {
        for s in 0..w {
            let mut v = 1000.0 + noise.sample(&mut rng);
            for &(s0, l0, f) in stars {
                v += f * pixel_fraction(s as f64, l as f64, s0, l0, 1.2);
            }
            px.push(v.round().clamp(0.0, 65535.0) as f32);
        }
    }
    let img = navcal_images::Image::new(w, h, px).unwrap();
    write_image(path, &img, Format::Png, &WriteOptions::new(SampleType::U16)).unwrap();
}

/// `navcal ARGS --help`, which must succeed: its text.
pub fn help(args: &[&str]) -> String {
    let o = navcal()
        .args(args)
        .arg("--help")
        .output()
        .expect("navcal runs");
    assert!(o.status.success(), "navcal {args:?} --help failed");
    String::from_utf8(o.stdout).unwrap()
}

/// The subcommand names of a help text's `Commands:` list (without `help`).
pub fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect()
}

/// Every command of the binary (`calibrate`, `study`, `study mc`, …) with its help text, in
/// the order `navcal --help` lists them, each followed by its subcommands.
pub fn command_helps() -> Vec<(Vec<String>, String)> {
    let mut out = Vec::new();
    let mut queue: Vec<Vec<String>> = subcommands(&help(&[]))
        .into_iter()
        .map(|c| vec![c])
        .collect();
    while !queue.is_empty() {
        let path = queue.remove(0);
        let args: Vec<&str> = path.iter().map(String::as_str).collect();
        let text = help(&args);
        for (i, sub) in subcommands(&text).into_iter().enumerate() {
            let mut p = path.clone();
            p.push(sub);
            queue.insert(i, p);
        }
        out.push((path, text));
    }
    out
}

/// A noisy simulation (0.3 px centroids, 3″ attitude, seed 7) of `images` calibration and
/// `check` check images in `dir/sim`, with `sections` of scenario text added (`[catalog]`,
/// `[drift]`, …): its directory and `simulate`'s output.
pub fn noisy_simulation(
    dir: &Path,
    images: usize,
    check: usize,
    sections: &str,
) -> (std::path::PathBuf, Output) {
    let sc = dir.join("scenario.toml");
    std::fs::write(
        &sc,
        format!(
            "seed = 7\nimages = {images}\n{sections}[noise]\ncentroid_sigma_px = 0.3\nattitude_sigma_arcsec = 3.0\n[check]\nimages = {check}\n"
        ),
    )
    .unwrap();
    let out = dir.join("sim");
    let o = ok(&["simulate", s(&sc), "--out", s(&out)]);
    (out, o)
}

/// The first number after `key` in `line` ("rms per axis 0.3012 px" → 0.3012 for key
/// "rms per axis"; words between the key and the number are skipped, and a trailing
/// `,`, `;`, `)` or `"` of the number's word).
pub fn number_after(line: &str, key: &str) -> f64 {
    let at = line
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} in {line:?}"));
    line[at + key.len()..]
        .split_whitespace()
        .find_map(|w| {
            w.trim_end_matches(|c: char| !c.is_ascii_digit())
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("number after {key:?} in {line:?}"))
}
