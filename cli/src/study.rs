//! `navcal study`: the statistical studies — `mc` (Monte Carlo of the paper's
//! E2 setup against the Cramér-Rao bound) and `robust` (misidentified stars). The work is
//! in `navcal_lab::study`; this parses, runs and prints.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use navcal_lab::study::{
    mc_markdown, monte_carlo, robust_markdown, robust_seeds, robust_seeds_markdown, robust_study,
    write_mc_report, write_robust_report, McConfig, RobustConfig, Weighting,
};
use navcal_pipeline::robust_by_name;
use navcal_sim::scenario::Scenario;

use crate::progress::Progress;

#[derive(Args, Debug)]
pub struct StudyArgs {
    #[command(subcommand)]
    pub what: StudyCommand,
}

#[derive(Subcommand, Debug)]
pub enum StudyCommand {
    /// Monte Carlo of E2: attitude-aware versus unit weights, beside the Cramér-Rao bound.
    Mc(McArgs),
    /// Misidentified stars: plain least squares versus Huber, Cauchy and clip.
    Robust(RobustArgs),
}

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal study mc --seeds 50 --images 1000 --out out/study-mc
Writes mc.md, mc.json, mc-rms.svg and mc-max.svg; prints mc.md.")]
pub struct McArgs {
    /// Scenario (TOML); without it the paper's setup (docs/spec.md §7).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Noise seeds (scenario.seed = first-seed, first-seed + 1, ...).
    #[arg(long, default_value_t = 50, value_parser = crate::at_least(1))]
    pub seeds: usize,
    /// First noise seed.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Calibration images per run.
    #[arg(long, default_value_t = 1000, value_parser = crate::at_least(1))]
    pub images: usize,
    /// Polynomial degree (1-5).
    #[arg(long, default_value_t = 3, value_parser = navcal_pipeline::request::degree_parser())]
    pub degree: u32,
    /// Skip the accuracy-versus-images curves.
    #[arg(long)]
    pub no_curve: bool,
    /// Parameter draws behind the expected-maximum predictions.
    #[arg(long, default_value_t = 2000)]
    pub draws: usize,
    /// Output directory for mc.md, mc.json and the plots (relative to the current directory).
    #[arg(long, default_value = "out/study-mc")]
    pub out: PathBuf,
}

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal study robust --images 1000 --robust-k 5 --out out/study-robust")]
pub struct RobustArgs {
    /// Scenario (TOML); without it the paper's setup (docs/spec.md §7).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Noise seed of the (first) run.
    #[arg(long, default_value_t = 2016)]
    pub seed: u64,
    /// Repeat over this many consecutive seeds and summarise.
    #[arg(long, default_value_t = 1, value_parser = crate::at_least(1))]
    pub seeds: usize,
    /// Calibration images per run.
    #[arg(long, default_value_t = 1000, value_parser = crate::at_least(1))]
    pub images: usize,
    /// Fraction of rows given a wrong catalog star.
    #[arg(long, default_value_t = 0.03)]
    pub wrong_fraction: f64,
    /// The wrong star is another catalog star within this radius.
    #[arg(long, default_value_t = 1.0)]
    pub wrong_radius_deg: f64,
    /// Robust threshold K (robust standard deviations).
    #[arg(long, default_value_t = 5.0)]
    pub robust_k: f64,
    /// Use navcal's attitude-aware weighting (the scenario's noise) instead of unit weights.
    #[arg(long)]
    pub weighted: bool,
    /// Output directory for robust.md and robust.json (with --seeds > 1 also robust-seeds.md,
    /// robust-seeds.json), relative to the current directory.
    #[arg(long, default_value = "out/study-robust")]
    pub out: PathBuf,
}

fn scenario(path: &Option<PathBuf>) -> Result<Scenario> {
    Ok(match path {
        Some(p) => Scenario::read(p)?,
        None => Scenario::paper(),
    })
}

pub fn study_cmd(a: StudyArgs) -> Result<()> {
    match a.what {
        StudyCommand::Mc(a) => mc_cmd(a),
        StudyCommand::Robust(a) => robust_cmd(a),
    }
}

fn mc_cmd(a: McArgs) -> Result<()> {
    let s = scenario(&a.scenario)?;
    let mut cfg = McConfig::paper(&s);
    cfg.seeds = a.seeds;
    cfg.first_seed = a.first_seed;
    cfg.images = a.images;
    cfg.degree = a.degree;
    cfg.curve = !a.no_curve;
    cfg.draws = a.draws;
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = s.catalog.build()?;
    let report = monte_carlo(&s, &catalog, &cfg, &|m| progress.say(m))?;
    write_mc_report(&report, &a.out)?;
    drop(progress);
    println!("{}", mc_markdown(&report));
    eprintln!("navcal: study written to {}", a.out.display());
    Ok(())
}

fn robust_cmd(a: RobustArgs) -> Result<()> {
    let s = scenario(&a.scenario)?;
    if !(0.0..=1.0).contains(&a.wrong_fraction) {
        bail!(
            "--wrong-fraction must be in [0, 1], got {}",
            a.wrong_fraction
        );
    }
    let k = a.robust_k;
    let mut cfg = RobustConfig::misidentified_stars(k);
    cfg.losses = ["huber", "cauchy", "clip"]
        .iter()
        .map(|n| robust_by_name(n, k))
        .collect::<Result<_, _>>()?;
    cfg.seed = a.seed;
    cfg.images = a.images;
    cfg.wrong_star_fraction = a.wrong_fraction;
    cfg.wrong_star_radius_deg = a.wrong_radius_deg;
    if a.weighted {
        cfg.weighting = Weighting::AttitudeAware {
            centroid_sigma_px: s.noise.centroid_sigma_px,
            attitude_sigma_arcsec: s.noise.attitude_sigma_arcsec,
        };
    }
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = s.catalog.build()?;
    if a.seeds > 1 {
        let many = robust_seeds(&s, &catalog, &cfg, a.seeds, &|m| progress.say(m))?;
        write_robust_report(&many.per_seed[0], &a.out)?;
        let text = robust_seeds_markdown(&many);
        let p = a.out.join("robust-seeds.md");
        navcal_io::atomic::write_atomic(&p, &text)
            .with_context(|| format!("writing {}", p.display()))?;
        let p = a.out.join("robust-seeds.json");
        navcal_io::atomic::write_atomic(&p, serde_json::to_string_pretty(&many)?)
            .with_context(|| format!("writing {}", p.display()))?;
        drop(progress);
        println!("{}", robust_markdown(&many.per_seed[0]));
        println!("{text}");
    } else {
        let report = robust_study(&s, &catalog, &cfg, &|m| progress.say(m))?;
        write_robust_report(&report, &a.out)?;
        drop(progress);
        println!("{}", robust_markdown(&report));
    }
    eprintln!("navcal: study written to {}", a.out.display());
    Ok(())
}

// ---- `navcal experiment thermal` (registered in sim.rs's `experiment_cmd`) ----
