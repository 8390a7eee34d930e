//! Every example a user is shown runs: the `Example:` lines of every command's `--help`,
//! every command of the README's "Using it" walk-through (in order, as a new user would type
//! them), and the `navcal …` / `cargo run --release -- …` lines in the code blocks of the
//! docs. Each is run through `bash -c` with the binary under test first on `PATH`, in a
//! scratch directory where `docs/` is the repository's, and must exit 0.
//!
//! The examples are read from the help texts and files themselves, so a new example is
//! tested without editing this file. Two runs are too large for the default pass (a 1.6 GB
//! CSV; the 20-run comparison that takes minutes): they are `#[ignore]`d here and run by the
//! README's test command (`scripts/test.sh`) with `--ignored`, so they are never skipped.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Examples run only by the `--ignored` pass (exact text, after the `navcal` prefix is
/// normalised and comments are dropped), and why.
const HEAVY: &[(&str, &str)] = &[
    (
        "navcal bench --max-rows 10000000",
        "writes and streams a 1.6 GB CSV",
    ),
    (
        "navcal compare docs/experiments/compare-paper.toml --out out/compare",
        "20 Monte Carlo runs per combination: minutes",
    ),
];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("cli/ is in the repository")
        .to_path_buf()
}

fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_navcal"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// One example: where it was found and the command line.
#[derive(Debug, Clone)]
struct Example {
    source: String,
    command: String,
}

/// Drop a trailing `# comment` (the examples put two or more spaces before it) and
/// surrounding blanks; `cargo run --release -- X` is the same as `navcal X`.
fn normalise(line: &str) -> String {
    let mut cmd = line.trim().to_string();
    if let Some(at) = cmd.find("  #") {
        cmd.truncate(at);
    }
    let cmd = cmd.trim();
    match cmd.strip_prefix("cargo run --release -- ") {
        Some(rest) => format!("navcal {rest}"),
        None => cmd.to_string(),
    }
}

fn is_heavy(cmd: &str) -> bool {
    HEAVY.iter().any(|(h, _)| *h == cmd)
}

fn help(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(args)
        .arg("--help")
        .output()
        .expect("navcal runs");
    assert!(o.status.success(), "navcal {args:?} --help failed");
    String::from_utf8(o.stdout).unwrap()
}

/// The subcommand names of a help text's `Commands:` list (without `help`).
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect()
}

/// Every `navcal …` line of every command's help, commands in the order `navcal --help`
/// lists them (nested commands such as `study mc` included).
fn help_examples() -> Vec<Example> {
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
        for line in text.lines() {
            if line.trim_start().starts_with("navcal ") {
                out.push(Example {
                    source: format!("navcal {} --help", path.join(" ")),
                    command: normalise(line),
                });
            }
        }
    }
    out
}

/// The command lines of the indented code blocks of a markdown section (or the whole file).
fn code_lines(file: &Path, section: Option<&str>) -> Vec<Example> {
    let text = std::fs::read_to_string(file).unwrap();
    let mut inside = section.is_none();
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if let Some(s) = section {
            if line.starts_with("## ") {
                inside = line.trim() == s;
            }
        }
        if inside && line.starts_with("    ") && !line.trim().is_empty() {
            out.push(Example {
                source: format!("{}:{}", file.display(), n + 1),
                command: normalise(line),
            });
        }
    }
    out
}

/// A scratch directory for running examples, with the repository's `docs/` and `adapters/`
/// (the configs the examples name) in it.
fn scratch() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for d in ["docs", "adapters"] {
        std::os::unix::fs::symlink(repo().join(d), dir.path().join(d)).unwrap();
    }
    dir
}

fn run(dir: &Path, ex: &Example) {
    let path = format!(
        "{}:{}",
        bin_dir().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let o = Command::new("bash")
        .arg("-c")
        .arg(&ex.command)
        .current_dir(dir)
        .env("PATH", path)
        .output()
        .expect("bash runs");
    assert!(
        o.status.success(),
        "example from {} failed (exit {:?}): {}\nstderr:\n{}",
        ex.source,
        o.status.code(),
        ex.command,
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The files the help examples name (`camera.toml`, `obs.csv`, …), from a small simulation,
/// and the images of the small rendering (`render/`) and their stars (`stars.csv`), so each
/// example runs as written.
fn help_fixtures(dir: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args([
            "render",
            "adapters/images/configs/render-small.toml",
            "--out",
            "render",
        ])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args([
            "extract",
            "--camera",
            "render/camera.toml",
            "--out",
            "stars.csv",
            "render/",
        ])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sim = dir.join("fixture-sim");
    let o = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(["simulate", "--out"])
        .arg(&sim)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::copy(sim.join("camera.toml"), dir.join("camera.toml")).unwrap();
    std::fs::copy(sim.join("obs.csv"), dir.join("obs.csv")).unwrap();
    std::fs::copy(sim.join("obs.csv"), dir.join("obs2.csv")).unwrap();
    std::fs::write(dir.join("pixels.csv"), "s,l\n0,0\n255.5,255.5\n511,511\n").unwrap();
    std::fs::write(
        dir.join("pixq.csv"),
        "s,l,q0,q1,q2,q3\n0,0,1,0,0,0\n255.5,255.5,0.5,0.5,0.5,0.5\n",
    )
    .unwrap();
}

#[test]
fn every_help_example_runs() {
    let examples = help_examples();
    // Guard against the extraction silently finding nothing (a changed help layout).
    assert!(examples.len() >= 15, "found only {examples:?}");
    let dir = scratch();
    help_fixtures(dir.path());
    for ex in examples.iter().filter(|e| !is_heavy(&e.command)) {
        run(dir.path(), ex);
    }
}

#[test]
fn the_readme_walk_through_runs_in_order() {
    let examples = code_lines(&repo().join("README.md"), Some("## Using it"));
    assert!(examples.len() >= 10, "found only {examples:?}");
    let dir = scratch();
    // The walk-through starts by installing the binary; the one under test stands in for it.
    for ex in examples
        .iter()
        .filter(|e| e.command != "cargo install --path cli")
    {
        assert!(!is_heavy(&ex.command), "README examples must stay small");
        run(dir.path(), ex);
    }
}

#[test]
fn every_command_in_the_docs_runs() {
    let commands = subcommands(&help(&[]));
    let is_command = |c: &str| {
        c.strip_prefix("navcal ")
            .and_then(|rest| rest.split_whitespace().next())
            .is_some_and(|sub| commands.iter().any(|k| k == sub))
    };
    let mut examples = Vec::new();
    for entry in std::fs::read_dir(repo().join("docs")).unwrap() {
        let p = entry.unwrap().path();
        // The spec gives syntax (CAMERA.toml, [--frame adcs|inertial]), not examples.
        if p.extension().is_some_and(|e| e == "md") && !p.ends_with("spec.md") {
            examples.extend(
                code_lines(&p, None)
                    .into_iter()
                    .filter(|e| is_command(&e.command)),
            );
        }
    }
    examples.sort_by(|a, b| a.source.cmp(&b.source));
    assert!(examples.len() >= 5, "found only {examples:?}");
    let dir = scratch();
    for ex in examples.iter().filter(|e| !is_heavy(&e.command)) {
        run(dir.path(), ex);
    }
}

#[test]
#[ignore = "heavy examples (a 1.6 GB CSV, a minutes-long comparison); scripts/test.sh runs them with --ignored"]
fn the_heavy_examples_run() {
    let mut found = Vec::new();
    let dir = scratch();
    help_fixtures(dir.path());
    let mut all = help_examples();
    for entry in std::fs::read_dir(repo().join("docs")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "md") {
            all.extend(code_lines(&p, None));
        }
    }
    for ex in all.iter().filter(|e| is_heavy(&e.command)) {
        if !found.contains(&ex.command) {
            run(dir.path(), ex);
            found.push(ex.command.clone());
        }
    }
    for (h, why) in HEAVY {
        assert!(
            found.iter().any(|f| f == h),
            "heavy example `{h}` ({why}) is no longer shown anywhere: remove it from HEAVY"
        );
    }
}

#[test]
fn normalise_drops_comments_and_the_cargo_prefix() {
    assert_eq!(
        normalise("  navcal bench --quick                      # smoke run"),
        "navcal bench --quick"
    );
    assert_eq!(
        normalise("    cargo run --release -- experiment paper"),
        "navcal experiment paper"
    );
    assert_eq!(
        normalise("    printf 's,l\\n0,0\\n' > pixels.csv"),
        "printf 's,l\\n0,0\\n' > pixels.csv"
    );
}
