//! Replays the fuzz corpora on stable Rust, no fuzzer needed (docs/fuzzing.md): every file of
//! `fuzz/regressions/<target>/` (each input a campaign found, minimized) and of the checked-in
//! seed slice `fuzz/seeds/<target>/`, through the same entry function the fuzz binary calls.
//! No input may panic; a regression input named `bad-*` must be refused by its reader with
//! an error (a clean `Err`), and a seed must be read (`Ok`) unless it is named `bad-*` too.
//!
//! The crashes the campaigns found (docs/fuzzing.md, "Findings") are all fixed at their cause,
//! so every regression input replays here beside the seeds.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use navcal_fuzz_targets::{target, TARGETS};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("fuzz/")
        .to_path_buf()
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(entries) => entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_file())
            .collect(),
        Err(_) => Vec::new(),
    };
    v.sort();
    v
}

/// Replays `file` through target `name`; a failure is described, else `None`.
fn replay(name: &str, file: &Path, must_read: bool) -> Option<String> {
    let data = std::fs::read(file).expect("reading a corpus file");
    let f = target(name).expect("a target of that name");
    let bad = file
        .file_name()
        .and_then(|f| f.to_str())
        .is_some_and(|f| f.starts_with("bad-"));
    match catch_unwind(AssertUnwindSafe(|| f(&data))) {
        Err(_) => Some(format!("{name}: {} panicked", file.display())),
        Ok(Ok(())) if bad => Some(format!(
            "{name}: {} was read, but it is a bad file (named bad-*) that must be refused",
            file.display()
        )),
        Ok(Err(e)) if must_read && !bad => {
            Some(format!("{name}: seed {} was refused: {e}", file.display()))
        }
        Ok(Err(e)) if e.trim().is_empty() => Some(format!(
            "{name}: {} refused with no message",
            file.display()
        )),
        Ok(_) => None,
    }
}

#[test]
fn every_regression_and_seed_input_replays_cleanly() {
    let root = fuzz_dir();
    let mut failures = Vec::new();
    let mut replayed = 0;
    for (name, _) in TARGETS {
        let regressions = files(&root.join("regressions").join(name));
        let seeds = files(&root.join("seeds").join(name));
        assert!(
            !seeds.is_empty(),
            "target {name} has no checked-in seed in fuzz/seeds/{name}/"
        );
        for (file, must_read) in regressions
            .iter()
            .map(|f| (f, false))
            .chain(seeds.iter().map(|f| (f, true)))
        {
            replayed += 1;
            failures.extend(replay(name, file, must_read));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(replayed >= TARGETS.len(), "only {replayed} inputs replayed");
}

#[test]
fn every_target_has_a_fuzz_binary() {
    let root = fuzz_dir();
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).expect("fuzz/Cargo.toml");
    for (name, _) in TARGETS {
        let bin = root.join("fuzz_targets").join(format!("{name}.rs"));
        let text = std::fs::read_to_string(&bin).unwrap_or_default();
        assert!(
            text.contains(&format!("navcal_fuzz_targets::{name}(data)")),
            "{} does not call navcal_fuzz_targets::{name}",
            bin.display()
        );
        assert!(
            manifest.contains(&format!("name = \"{name}\"")),
            "fuzz/Cargo.toml has no [[bin]] {name}"
        );
    }
}
