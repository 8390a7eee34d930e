//! Replays the fuzz corpora on stable Rust, no fuzzer needed (docs/fuzzing.md): every file of
//! `fuzz/regressions/<target>/` (each input a campaign found, minimized) and of the checked-in
//! seed slice `fuzz/seeds/<target>/`, through the same entry function the fuzz binary calls.
//! No input may panic; a regression input named `bad-*` must be refused by its reader with
//! an error (a clean `Err`), and a seed must be read (`Ok`) unless it is named `bad-*` too.
//!
//! An input whose fix is still pending on another branch is listed in [`PENDING`]: the main
//! test leaves it out, and the ignored test `pending_inputs_are_refused` replays only those
//! (an allocation failure aborts the whole test process, so they cannot run beside the rest).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use navcal_fuzz_targets::{target, TARGETS};

/// `(target, file name, why)` of regression inputs that crash until a fix elsewhere lands.
const PENDING: &[(&str, &str, &str)] = &[
    (
        "png",
        "bad-ihdr-200000x200000.png",
        "PNG allocation bomb: 40 GB allocated from the header",
    ),
    (
        "png",
        "bad-campaign-ihdr-11599872x64.png",
        "PNG allocation bomb (found by the campaign)",
    ),
    (
        "png_crc",
        "bad-ihdr-200000x200000.png",
        "PNG allocation bomb",
    ),
    (
        "png_crc",
        "bad-campaign-ihdr-large.png",
        "PNG allocation bomb (found by the campaign)",
    ),
    (
        "fits",
        "bad-comment-utf8-across-byte-8.fits",
        "FITS: byte index 8 is not a char boundary",
    ),
    (
        "camera_toml",
        "detector-65536x65536.toml",
        "camera grid allocation grows with width x height",
    ),
    (
        "obs_arrow",
        "bad-footer-byte-5515-ff-4gb.arrow",
        "Arrow IPC footer: 4.3 GB allocation",
    ),
    (
        "obs_arrow",
        "bad-footer-byte-5517-ff-280tb.arrow",
        "Arrow IPC footer: 280 TB allocation",
    ),
    (
        "obs_arrow",
        "bad-campaign-footer-216pb.arrow",
        "Arrow IPC footer: 216 PB (found by the campaign)",
    ),
];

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

fn is_pending(name: &str, file: &Path) -> bool {
    let f = file.file_name().and_then(|f| f.to_str()).unwrap_or("");
    PENDING.iter().any(|(t, p, _)| *t == name && *p == f)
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
            if is_pending(name, file) {
                continue;
            }
            replayed += 1;
            failures.extend(replay(name, file, must_read));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(replayed >= TARGETS.len(), "only {replayed} inputs replayed");
}

#[test]
#[ignore = "inputs whose fix is pending on another branch (PENDING); may abort the process"]
fn pending_inputs_are_refused() {
    let root = fuzz_dir();
    let failures: Vec<String> = PENDING
        .iter()
        .filter_map(|(name, file, _)| {
            replay(name, &root.join("regressions").join(name).join(file), false)
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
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
