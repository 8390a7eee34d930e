//! Helpers the identification tests share: running the binary, and reading the CSV files it
//! writes. Each test file uses a part of them, hence the `dead_code` allowance.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Output};

/// Runs the `navcal` binary under test.
pub fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(args)
        .output()
        .expect("navcal runs")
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
