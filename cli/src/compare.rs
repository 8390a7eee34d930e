//! `compare`: joint versus stepwise over a matrix of schemes, models and solvers with Monte
//! Carlo runs (docs/spec.md §4 "Joint solve"); the work is `navcal_lab::compare`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use navcal_lab::compare::{compare_markdown, run_compare, write_compare_outputs, CompareConfig};

use crate::sim::Progress;

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal compare docs/experiments/compare-paper.toml --runs 1   # into out/compare/compare-paper/
One Monte Carlo run per combination takes seconds; without --runs the config's 20 runs (the
table of docs/joint-vs-stepwise.md) take minutes in a release build.
Prints the markdown table and writes into the output directory: compare.md (the table),
compare.json (every run), condition.svg and map-error.svg (bars per combination) and, when the
config has a joint strict combination, correlation-joint-strict.svg (correlations at the
ground values) and correlation-joint-strict-end.svg (at the solution).")]
pub struct CompareArgs {
    /// Compare config (TOML): runs, [scenario], [[matrix]] entries of schemes × models × solvers.
    pub config: PathBuf,
    /// Output directory (default out/compare/CONFIG, CONFIG the config file's name without
    /// .toml, relative to the current directory: each config its own folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Monte Carlo runs per combination, instead of the config's `runs` (e.g. 1 for a quick look).
    #[arg(long, value_parser = crate::at_least(1))]
    pub runs: Option<usize>,
}

pub fn compare_cmd(a: CompareArgs) -> Result<()> {
    let mut cfg = CompareConfig::read(&a.config)?;
    let out = crate::default_out(&a.out, "compare", &a.config);
    if let Some(runs) = a.runs {
        cfg.runs = runs;
    }
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = cfg
        .scenario
        .catalog
        .build()
        .context("building the synthetic catalog")?;
    let report = run_compare(&cfg, &catalog, &|m| progress.say(m))?;
    progress.say("writing the report");
    let files = write_compare_outputs(&report, &out)?;
    drop(progress);
    println!("{}", compare_markdown(&report));
    eprintln!(
        "navcal: {} combinations × {} runs in {:.1} s; {} files written to {}",
        report.results.len(),
        report.runs,
        report.seconds,
        files.len(),
        out.display()
    );
    Ok(())
}
