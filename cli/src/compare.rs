//! `compare`: joint versus stepwise over a matrix of schemes, models and solvers with Monte
//! Carlo runs (docs/spec.md §4 "Joint solve"); the work is `navcal_lab::compare`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use navcal_lab::compare::{compare_markdown, run_compare, write_compare_outputs, CompareConfig};

use crate::sim::Progress;

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal compare docs/experiments/compare-paper.toml --out out/compare
Prints the markdown table and writes compare.md, compare.json, condition.svg, map-error.svg
and correlation-joint-strict.svg into the output directory.")]
pub struct CompareArgs {
    /// Compare config (TOML): runs, [scenario], [[matrix]] entries of schemes × models × solvers.
    pub config: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
}

pub fn compare_cmd(a: CompareArgs) -> Result<()> {
    let cfg = CompareConfig::read(&a.config)?;
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = cfg
        .scenario
        .catalog
        .build()
        .context("building the synthetic catalog")?;
    let report = run_compare(&cfg, &catalog, &|m| progress.say(m))?;
    progress.say("writing the report");
    let files = write_compare_outputs(&report, &a.out)?;
    drop(progress);
    println!("{}", compare_markdown(&report));
    eprintln!(
        "navcal: {} combinations × {} runs in {:.1} s; {} files written to {}",
        report.results.len(),
        report.runs,
        report.seconds,
        files.len(),
        a.out.display()
    );
    Ok(())
}
