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
//!
//! The prose is covered too (`every_command_in_the_prose_runs`): every inline code span of
//! the docs and the README that is a `navcal …` command or a `--flag value`, and every
//! `navcal` line of a fenced block. A bare command name must be a command; a command is run
//! (a `calibrate` or `track` fragment completed with the fixtures' camera, observations and
//! an output); a flag must be one some command has, and a `calibrate` flag with a value is
//! run as `navcal calibrate` on the fixtures. Syntax (placeholders such as `N`, `FILE.svg`,
//! `a|b`, `[…]`) is only checked for its flags. What cannot run here is listed, with the
//! reason, in [`PROSE_NOT_RUN`].

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{command_helps, help, subcommands};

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

/// Every `navcal …` line of every command's help, commands in the order `navcal --help`
/// lists them (nested commands such as `study mc` included).
fn help_examples() -> Vec<Example> {
    let mut out = Vec::new();
    for (path, text) in command_helps() {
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

/// Prose snippets (normalised: `target/release/navcal` is `navcal`, continuation lines
/// joined) that are not run, and why. Everything else command-like in the prose runs.
const PROSE_NOT_RUN: &[(&str, &str)] = &[
    (
        "--out nodir/sub/x.json",
        "meant to fail: docs/reliability.md quotes the error it gives (cli/tests/hostile.rs runs it)",
    ),
    (
        "navcal study mc --seeds 50",
        "the full-size study behind docs/results.md (minutes); `study mc`'s --help example runs",
    ),
    (
        "--seeds 200",
        "the same study at 200 seeds (docs/accuracy.md's numbers)",
    ),
    (
        "--max-rows 10000000",
        "the heavy bench example (HEAVY, run by the --ignored pass)",
    ),
    (
        "navcal bench extract --images 8 --peer sep,photutils",
        "needs SEP and photutils in a venv (docs/benchmarks.md says how)",
    ),
    (
        "navcal bench extract --peer sep,photutils",
        "needs SEP and photutils in a venv",
    ),
    (
        "navcal bench lis --catalog $NAVCAL_HIP2_FILE --images 500 --cedar-python target/cedar-venv/bin/python",
        "needs Hipparcos and cedar-solve",
    ),
    ("navcal bench lis --catalog hip2.dat", "needs Hipparcos (hip2.dat)"),
    (
        "navcal bench --peer docs/bench/peer.py",
        "needs numpy and scipy (docs/bench/requirements.txt)",
    ),
    (
        "navcal bench --generate target/tmp/py-bench --rows 1000000",
        "a benchmark's 10⁶-row data set for python/bench (docs/benchmarks.md)",
    ),
    (
        "navcal calibrate --obs part-0000.parquet",
        "a part file a Spark job writes (docs/distributed.md)",
    ),
    (
        "navcal calibrate --model radial-pinhole",
        "the model docs/extending.md adds (registered in tests/tests/toy, not in the binary)",
    ),
    (
        "--solver dogleg",
        "the solver docs/extending.md shows how to add",
    ),
    (
        "navcal los --t --temp-c",
        "names two flags of `los`, not a command",
    ),
    (
        "--obs calib.obs.csv",
        "the file `calibrate --images` writes (its --help example runs it)",
    ),
    (
        "--attitude-out attitude.csv",
        "needs --attitude-sigma-arcsec, as the sentence says; the README walk-through runs both",
    ),
    (
        "--scheme internal-only --attitude-sigma-arcsec 3600 --fix x0,y0",
        "the real images' flags (pinhole/strict, Hipparcos): cli/tests/real_images.rs runs them",
    ),
    (
        "--truth truth.json",
        "a flag of `track` (and `evaluate`), run in their examples",
    ),
    (
        "navcal experiment images --out out/images --figures docs/img/images",
        "the full-size run that writes docs/img (minutes); the small config runs in the README",
    ),
    (
        "navcal experiment thermal --out out/thermal --figures docs/img/thermal",
        "the full-size run that writes docs/img (minutes); --quick runs in the README",
    ),
    (
        "navcal extract --camera $R/camera.toml --out stars.csv $R/*.tiff --psf-sigma-px 0.7 --saturation 65535",
        "needs Hipparcos: cli/tests/real_images.rs runs exactly these",
    ),
    (
        "navcal identify --camera $R/camera.toml --stars stars.csv --attitude $R/attitude.csv --catalog $NAVCAL_HIP2_FILE --mag-limit 8 --prior per-image --tolerance-px 6 --out ident.csv",
        "needs Hipparcos: cli/tests/real_images.rs runs exactly these",
    ),
    (
        "navcal calibrate --camera $R/camera.toml --obs ident.csv --out calib.json --model pinhole --scheme internal-only --attitude-sigma-arcsec 3600 --fix x0,y0",
        "needs Hipparcos: cli/tests/real_images.rs runs exactly these",
    ),
    (
        "navcal simulate docs/experiments/thermal-scenario.toml --out sim",
        "the 1500-image figure of docs/img/thermal (with the sed line between, a script, not one command); tests/tests/tracking.rs checks the tracker",
    ),
    (
        "navcal calibrate --camera sim/camera-const.toml --obs sim/obs.csv --out const.json --model strict --attitude-sigma-arcsec 3 --centroid-sigma-px 0.3",
        "the same figure's script",
    ),
    (
        "navcal track --camera sim/camera-const.toml --start const.json --obs sim/obs.csv --out track.csv --truth sim/truth.json --lambda 0.95 --batch-images 5 --plot track.svg",
        "the same figure's script",
    ),
];

/// Flags the prose names that belong to other programs, and whose.
const FOREIGN_FLAGS: &[(&str, &str)] = &[
    ("--ignored", "cargo test"),
    ("--archives", "spark-submit"),
    ("--py-files", "spark-submit"),
    ("--sanitizer", "cargo fuzz"),
    ("--codegen-units", "cargo fuzz"),
];

/// A snippet, from the prose or a fenced block.
#[derive(Debug, Clone)]
struct Snippet {
    source: String,
    text: String,
}

/// The inline code spans of a markdown file's prose (paragraphs joined, so a span may break
/// across lines) and the lines of its fenced blocks (continuations joined), command-like
/// ones only: `navcal …` (also `target/release/navcal …`) or `--flag …`.
fn prose_snippets(file: &Path) -> Vec<Snippet> {
    let text = std::fs::read_to_string(file).unwrap();
    let mut out = Vec::new();
    let mut para: Vec<&str> = Vec::new();
    let mut para_start = 0;
    let mut fence = false;
    let mut continued = String::new();
    let keep = |t: &str| {
        let t = t.trim();
        let t = t
            .strip_prefix("target/release/")
            .or_else(|| t.strip_prefix("target/debug/"))
            .unwrap_or(t);
        // `navcal` then a command word (not the crate diagram's `navcal (cli/)`), or a flag.
        let command = t
            .strip_prefix("navcal ")
            .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_lowercase() || c == '<'));
        (command || (t.starts_with("--") && t.len() > 2)).then(|| t.to_string())
    };
    let flush = |para: &mut Vec<&str>, start: usize, out: &mut Vec<Snippet>| {
        let joined = para.iter().map(|l| l.trim()).collect::<Vec<_>>().join(" ");
        for (k, span) in joined.split('`').enumerate() {
            if k % 2 == 1 {
                if let Some(t) = keep(span) {
                    out.push(Snippet {
                        source: format!("{}:{start} (inline)", file.display()),
                        text: t,
                    });
                }
            }
        }
        para.clear();
    };
    for (n, line) in text.lines().enumerate() {
        if line.starts_with("```") {
            flush(&mut para, para_start, &mut out);
            fence = !fence;
            continue;
        }
        if fence {
            let body = line.trim_end();
            match body.strip_suffix('\\') {
                Some(head) => continued.push_str(head),
                None => {
                    continued.push_str(body);
                    let whole = normalise(&continued)
                        .split_whitespace()
                        .collect::<Vec<_>>()
                        .join(" ");
                    if let Some(t) = keep(&whole) {
                        out.push(Snippet {
                            source: format!("{}:{} (fenced)", file.display(), n + 1),
                            text: t,
                        });
                    }
                    continued.clear();
                }
            }
            continue;
        }
        if line.trim().is_empty() || (para.is_empty() && line.starts_with("    ")) {
            flush(&mut para, para_start, &mut out);
            continue;
        }
        if para.is_empty() {
            para_start = n + 1;
        }
        para.push(line);
    }
    flush(&mut para, para_start, &mut out);
    out
}

/// Whether a word is syntax rather than a value: an upper-case placeholder (`N`, `FILE.svg`,
/// `ATT.csv`), alternatives, optional parts, `<…>` or an ellipsis.
fn is_placeholder(word: &str) -> bool {
    let head = word.split('.').next().unwrap_or(word);
    (!head.is_empty() && head.chars().all(|c| c.is_ascii_uppercase() || c == '_'))
        || word.contains(['|', '[', ']', '<', '>'])
        || word.contains("...")
        || word.contains('…')
}

/// Every long flag a help text lists.
fn flags_of(help: &str) -> Vec<String> {
    help.lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = t
                .strip_prefix("-h, ")
                .or_else(|| t.strip_prefix("-V, "))
                .unwrap_or(t);
            t.starts_with("--")
                .then(|| t.split([' ', '=', ',']).next().unwrap().to_string())
        })
        .collect()
}

/// Every command path (`calibrate`, `study mc`, `lis-db build`) with its flags.
fn command_flags() -> Vec<(String, Vec<String>)> {
    command_helps()
        .into_iter()
        .map(|(path, text)| (path.join(" "), flags_of(&text)))
        .collect()
}

/// A `calibrate` or `track` fragment completed with the fixtures: the camera, the
/// observations and an output file it lacks.
fn completed(words: &[&str], out: &str) -> String {
    let has = |f: &str| words.contains(&f);
    let mut cmd = words.join(" ");
    if let Some(sub) = words.get(1).filter(|s| ["calibrate", "track"].contains(s)) {
        if !has("--camera") {
            cmd.push_str(" --camera camera.toml");
        }
        if !has("--obs") && !has("--images") {
            cmd.push_str(" --obs obs.csv");
        }
        if !has("--out") {
            let ext = if *sub == "calibrate" { "json" } else { "csv" };
            cmd.push_str(&format!(" --out {out}.{ext}"));
        }
    }
    cmd
}

#[test]
fn every_command_in_the_prose_runs() {
    let commands = command_flags();
    let all_flags: Vec<&str> = commands
        .iter()
        .flat_map(|(_, f)| f.iter().map(String::as_str))
        .collect();
    let flags_of_command = |name: &str| &commands.iter().find(|(c, _)| c == name).unwrap().1;
    // Calibrate's flags that also run with --obs: the extraction and identification flags it
    // shares with `extract` and `identify` go with --images only (and are refused with
    // --obs), so a span of them is theirs, not calibrate's.
    let front_half: Vec<&String> = ["extract", "identify"]
        .iter()
        .flat_map(|c| flags_of_command(c).iter())
        .filter(|f| !["--camera", "--out", "--quiet", "--help"].contains(&f.as_str()))
        .collect();
    let calibrate_flags: Vec<String> = flags_of_command("calibrate")
        .iter()
        .filter(|f| !front_half.contains(f))
        .cloned()
        .collect();
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        // The spec gives syntax and error examples (`--scheme sideways`), not commands.
        .filter(|p| p.extension().is_some_and(|e| e == "md") && !p.ends_with("spec.md"))
        .collect();
    files.sort();
    files.push(repo().join("README.md"));
    let snippets: Vec<Snippet> = files.iter().flat_map(|f| prose_snippets(f)).collect();
    assert!(snippets.len() >= 60, "found only {snippets:?}");
    let dir = scratch();
    help_fixtures(dir.path());
    let mut skipped_used = Vec::new();
    let (mut ran, mut named) = (0, 0);
    for (k, sn) in snippets.iter().enumerate() {
        let words: Vec<&str> = sn.text.split_whitespace().collect();
        for w in words.iter().filter(|w| w.starts_with("--")) {
            let flag = w.split('=').next().unwrap();
            assert!(
                all_flags.contains(&flag) || FOREIGN_FLAGS.iter().any(|(f, _)| *f == flag),
                "{}: `{}` names {flag}, which no navcal command has",
                sn.source,
                sn.text
            );
        }
        if let Some((_, _why)) = PROSE_NOT_RUN.iter().find(|(t, _)| *t == sn.text) {
            skipped_used.push(sn.text.clone());
            continue;
        }
        if words.iter().any(|w| is_placeholder(w)) || words.len() == 1 {
            continue; // syntax, or a lone flag: its name is checked above
        }
        let run_it = |cmd: String| {
            run(
                dir.path(),
                &Example {
                    source: sn.source.clone(),
                    command: cmd,
                },
            )
        };
        if words[0] == "navcal" {
            // `navcal calibrate`, `navcal bench lis`: a command, or a command with arguments.
            let path: Vec<&str> = words[1..]
                .iter()
                .take_while(|w| !w.starts_with('-'))
                .copied()
                .collect();
            let named_command = commands.iter().any(|(c, _)| *c == path.join(" "));
            if named_command && path.len() + 1 == words.len() {
                named += 1;
                continue;
            }
            assert!(
                commands.iter().any(|(c, _)| c == path[0]),
                "{}: `{}` is not a navcal command",
                sn.source,
                sn.text
            );
            run_it(completed(&words, &format!("prose-{k}")));
            ran += 1;
        } else if words
            .iter()
            .filter(|w| w.starts_with("--"))
            .all(|w| calibrate_flags.iter().any(|f| f == w))
        {
            // `--scheme stepwise-x2`: what the prose says calibrate accepts, it accepts.
            let mut full = vec!["navcal", "calibrate"];
            full.extend(&words);
            run_it(completed(&full, &format!("prose-{k}")));
            ran += 1;
        }
    }
    assert!(ran >= 8 && named >= 20, "ran {ran}, named {named}");
    for (t, why) in PROSE_NOT_RUN {
        assert!(
            skipped_used.iter().any(|u| u == t),
            "`{t}` ({why}) is no longer in the docs: remove it from PROSE_NOT_RUN"
        );
    }
}

#[test]
fn prose_snippets_join_lines_and_fenced_continuations() {
    let dir = tempfile::tempdir().unwrap();
    let md = dir.path().join("x.md");
    std::fs::write(
        &md,
        "Run `navcal\nbench extract` and `--scheme stepwise-x2`, not `cargo test`.\n\n    navcal indented --skipped\n\n```\nnavcal calibrate --camera c.toml \\\n    --obs o.csv  # why\n```\n",
    )
    .unwrap();
    let got: Vec<String> = prose_snippets(&md).into_iter().map(|s| s.text).collect();
    assert_eq!(
        got,
        vec![
            "navcal bench extract",
            "--scheme stepwise-x2",
            "navcal calibrate --camera c.toml --obs o.csv",
        ]
    );
    assert!(is_placeholder("FILE.svg") && is_placeholder("N") && is_placeholder("a|b"));
    assert!(!is_placeholder("obs.csv") && !is_placeholder("0.3") && !is_placeholder("x0,y0"));
}
