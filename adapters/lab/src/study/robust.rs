//! `navcal study robust`: calibrations on data with misidentified stars (docs/spec.md §9
//! `--robust`) under each robust loss, one seed or many, with their reports.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use navcal_catalogs::Catalog;
use navcal_estimator::RobustLoss;
use navcal_models::Observation;
use navcal_sim::evaluate::MapStats;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::{simulate, Simulation};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{run_e2, StudyError, Weighting};
use crate::stats::SeedStats;

/// Settings of the robust study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustConfig {
    pub seed: u64,
    pub images: usize,
    pub wrong_star_fraction: f64,
    pub wrong_star_radius_deg: f64,
    pub losses: Vec<RobustLoss>,
    pub weighting: Weighting,
    pub degree: u32,
}

impl RobustConfig {
    /// The study's default: 3 % wrong stars within 1°, Huber, Cauchy and clip at `k`, unit weights.
    pub fn misidentified_stars(k: f64) -> Self {
        Self {
            seed: 2016,
            images: 1000,
            wrong_star_fraction: 0.03,
            wrong_star_radius_deg: 1.0,
            losses: vec![
                RobustLoss::Huber { k },
                RobustLoss::Cauchy { k },
                RobustLoss::Clip { k },
            ],
            weighting: Weighting::Unit,
            degree: 3,
        }
    }
}

/// Whether a final robust weight `w` means the row's residual is beyond K robust standard
/// deviations (docs/spec.md §9's definition of a rejected or down-weighted row), inverting each
/// loss's weight function at `z = k`: Huber `w < 1`, Cauchy `w < 1/2`, clip `w = 0`.
/// (Cauchy gives every row some `w < 1`, so "listed with w < 1" is not a flag for it.)
pub fn beyond_k(loss: &RobustLoss, w: f64) -> bool {
    match loss {
        RobustLoss::None => false,
        RobustLoss::Huber { .. } => w < 1.0,
        RobustLoss::Cauchy { .. } => w < 0.5,
        RobustLoss::Clip { .. } => w == 0.0,
    }
}

/// The data a robust-study calibration runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustData {
    /// No wrong stars (same seed: the same noise).
    Clean,
    /// With the wrong stars.
    Bad,
    /// The bad data with the wrong rows deleted: what a perfect outlier rejection gives.
    Oracle,
}

impl RobustData {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Clean => "clean",
            Self::Bad => "bad",
            Self::Oracle => "bad minus wrong rows",
        }
    }
}

/// One calibration of the robust study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustCase {
    /// `none`, `huber`, `cauchy`, `clip`.
    pub loss: String,
    pub k: f64,
    pub data: RobustData,
    pub map: MapStats,
    /// Map max / the clean plain least-squares run's map max.
    pub max_over_clean: f64,
    /// Map max / the oracle run's (bad data minus the wrong rows, plain least squares).
    pub max_over_oracle: f64,
    /// Rows the result lists (final weight < 1).
    pub listed: usize,
    /// Wrong rows flagged (residual beyond K, [`beyond_k`]) and their fraction.
    pub wrong_flagged: usize,
    pub wrong_flagged_fraction: f64,
    /// Good rows flagged and their fraction of the good rows.
    pub good_flagged: usize,
    pub good_flagged_fraction: f64,
    pub mounting_deg: [f64; 3],
    pub seconds: f64,
}

/// Everything `study robust` computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustReport {
    pub config: RobustConfig,
    pub rows: usize,
    pub wrong_rows: usize,
    pub cases: Vec<RobustCase>,
    pub seconds: f64,
}

impl RobustReport {
    /// The case of a loss kind (`none`, `huber`, ...) on some data.
    pub fn case(&self, loss: &str, data: RobustData) -> Option<&RobustCase> {
        self.cases.iter().find(|c| c.loss == loss && c.data == data)
    }
}

fn loss_name(l: &RobustLoss) -> (&'static str, f64) {
    let k = match l {
        RobustLoss::None => 0.0,
        other => other.k(),
    };
    (l.name(), k)
}

/// The robust study: plain least squares on clean data, on data with
/// misidentified stars and on that data with the wrong rows deleted (the oracle); then each
/// robust loss on the bad data and on the clean data (what it costs when nothing is wrong).
pub fn robust_study(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    cfg: &RobustConfig,
    progress: &dyn Fn(&str),
) -> Result<RobustReport, StudyError> {
    let t0 = Instant::now();
    progress("simulating clean and misidentified data");
    let sets = RobustSets::simulate(scenario, catalog, cfg)?;
    let jobs = robust_jobs(cfg);
    progress(&format!("{} calibrations", jobs.len()));
    let results: Vec<Outcome> = jobs
        .par_iter()
        .map(|&(loss, data)| sets.calibrate(cfg, loss, data))
        .collect::<Result<_, StudyError>>()?;
    let max_of = |d: RobustData| {
        results
            .iter()
            .find(|r| r.loss == RobustLoss::None && r.data == d)
            .map(|r| r.map.max_arcsec)
            .expect("the plain runs are jobs")
    };
    let (clean_max, oracle_max) = (max_of(RobustData::Clean), max_of(RobustData::Oracle));
    let cases = results
        .into_iter()
        .map(|o| sets.case(o, clean_max, oracle_max))
        .collect();
    Ok(RobustReport {
        config: cfg.clone(),
        rows: sets.bad_obs.len(),
        wrong_rows: sets.wrong.len(),
        cases,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The plain least-squares runs on the three data sets, then each loss on the bad and the
/// clean data.
fn robust_jobs(cfg: &RobustConfig) -> Vec<(RobustLoss, RobustData)> {
    let mut jobs: Vec<(RobustLoss, RobustData)> = vec![
        (RobustLoss::None, RobustData::Clean),
        (RobustLoss::None, RobustData::Bad),
        (RobustLoss::None, RobustData::Oracle),
    ];
    for l in &cfg.losses {
        jobs.push((*l, RobustData::Bad));
        jobs.push((*l, RobustData::Clean));
    }
    jobs
}

/// One calibration's outcome, before it is compared with the plain runs.
struct Outcome {
    loss: RobustLoss,
    data: RobustData,
    map: MapStats,
    /// The rows the result lists, with their final weights.
    flagged: Vec<(u64, f64)>,
    mounting_deg: [f64; 3],
    seconds: f64,
}

/// The study's data: the clean and the bad simulation (same seed), and the bad data
/// without its wrong rows.
struct RobustSets {
    clean: Simulation,
    bad: Simulation,
    clean_obs: Vec<Observation>,
    bad_obs: Vec<Observation>,
    oracle_obs: Vec<Observation>,
    check: Vec<Observation>,
    /// The lines of the bad data that name a wrong star.
    wrong: std::collections::HashSet<u64>,
}

impl RobustSets {
    fn simulate(
        scenario: &Scenario,
        catalog: &dyn Catalog,
        cfg: &RobustConfig,
    ) -> Result<Self, StudyError> {
        let mut clean_s = *scenario;
        clean_s.seed = cfg.seed;
        clean_s.images = cfg.images;
        clean_s.wrong_star_fraction = 0.0;
        let mut bad_s = clean_s;
        bad_s.wrong_star_fraction = cfg.wrong_star_fraction;
        bad_s.wrong_star_radius_deg = cfg.wrong_star_radius_deg;
        let sim = |s: &Scenario| {
            simulate(s, catalog).map_err(|source| StudyError::Simulation {
                seed: s.seed,
                source,
            })
        };
        let clean = sim(&clean_s)?;
        let bad = sim(&bad_s)?;
        let clean_obs = clean.calibration_observations();
        let bad_obs = bad.calibration_observations();
        let check = clean.check_observations();
        let wrong: std::collections::HashSet<u64> =
            bad.truth.misidentified_lines().into_iter().collect();
        let oracle_obs: Vec<Observation> = bad_obs
            .iter()
            .filter(|o| !wrong.contains(&o.line))
            .copied()
            .collect();
        Ok(Self {
            clean,
            bad,
            clean_obs,
            bad_obs,
            oracle_obs,
            check,
            wrong,
        })
    }

    /// One calibration of the study: `loss` on `data`.
    fn calibrate(
        &self,
        cfg: &RobustConfig,
        loss: RobustLoss,
        data: RobustData,
    ) -> Result<Outcome, StudyError> {
        let t = Instant::now();
        let (s, obs) = match data {
            RobustData::Clean => (&self.clean, &self.clean_obs),
            RobustData::Bad => (&self.bad, &self.bad_obs),
            RobustData::Oracle => (&self.bad, &self.oracle_obs),
        };
        let c = cfg.weighting.config(cfg.degree, loss);
        let (map, _, run) =
            run_e2(s, obs, &self.check, &c).map_err(|source| StudyError::Calibration {
                what: format!("{} on {} data", loss_name(&loss).0, data.name()),
                seed: cfg.seed,
                source,
            })?;
        // What the result file lists: the last stage's flags (the pipeline's rule).
        let flagged = run
            .summary
            .stages
            .last()
            .map(|(_, st)| st.flagged.clone())
            .unwrap_or_default();
        Ok(Outcome {
            loss,
            data,
            map,
            flagged,
            mounting_deg: run.mounting.degrees(),
            seconds: t.elapsed().as_secs_f64(),
        })
    }

    /// The case of an outcome: its errors against the clean and the oracle plain runs', and
    /// the wrong and good rows it flagged.
    fn case(&self, o: Outcome, clean_max: f64, oracle_max: f64) -> RobustCase {
        let wrong = &self.wrong;
        let rows = self.bad_obs.len();
        let (name, k) = loss_name(&o.loss);
        let has_wrong = o.data == RobustData::Bad;
        let n_wrong = if has_wrong { wrong.len() } else { 0 };
        let n_good = match o.data {
            RobustData::Clean => self.clean_obs.len(),
            RobustData::Bad => rows - n_wrong,
            RobustData::Oracle => self.oracle_obs.len(),
        };
        let count = |want_wrong: bool| {
            o.flagged
                .iter()
                .filter(|(line, w)| {
                    beyond_k(&o.loss, *w) && (has_wrong && wrong.contains(line)) == want_wrong
                })
                .count()
        };
        let frac = |c: usize, n: usize| if n == 0 { 0.0 } else { c as f64 / n as f64 };
        let (wf, gf) = (count(true), count(false));
        RobustCase {
            loss: name.into(),
            k,
            data: o.data,
            map: o.map,
            max_over_clean: o.map.max_arcsec / clean_max,
            max_over_oracle: o.map.max_arcsec / oracle_max,
            listed: o.flagged.len(),
            wrong_flagged: wf,
            wrong_flagged_fraction: frac(wf, n_wrong),
            good_flagged: gf,
            good_flagged_fraction: frac(gf, n_good),
            mounting_deg: o.mounting_deg,
            seconds: o.seconds,
        }
    }
}

/// The robust report as markdown.
pub fn robust_markdown(r: &RobustReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Robust study: seed {}, {} images, {} rows of which {} ({:.2} %) name a wrong star within {}°; weighting: {}; flagged = residual beyond K robust σ (Huber w < 1, Cauchy w < 1/2, clip w = 0); {:.1} s.\n",
        r.config.seed,
        r.config.images,
        r.rows,
        r.wrong_rows,
        100.0 * r.wrong_rows as f64 / r.rows.max(1) as f64,
        r.config.wrong_star_radius_deg,
        r.config.weighting.name(),
        r.seconds
    );
    let _ = writeln!(s, "| loss | k | data | map max \" | max / clean | max / oracle | map RMS \" | rows listed in the result | wrong flagged | good flagged | s |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for c in &r.cases {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} ({:.2} %) | {} ({:.3} %) | {:.2} |",
            c.loss,
            c.k,
            c.data.name(),
            c.map.max_arcsec,
            c.max_over_clean,
            c.max_over_oracle,
            c.map.rms_arcsec,
            c.listed,
            c.wrong_flagged,
            100.0 * c.wrong_flagged_fraction,
            c.good_flagged,
            100.0 * c.good_flagged_fraction,
            c.seconds
        );
    }
    s
}

/// Writes `robust.json` and `robust.md` into `dir`.
pub fn write_robust_report(r: &RobustReport, dir: &Path) -> Result<(), StudyError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| StudyError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let p = dir.join("robust.json");
    navcal_io::atomic::write_atomic(
        &p,
        navcal_io::nonfinite::to_string_pretty(r).expect("reports serialise"),
    )
    .map_err(io(&p))?;
    let p = dir.join("robust.md");
    navcal_io::atomic::write_atomic(&p, robust_markdown(r)).map_err(io(&p))?;
    Ok(())
}

/// One loss over many seeds (its runs on the bad data).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustSummary {
    pub loss: String,
    pub k: f64,
    pub seeds: usize,
    pub max_over_clean: SeedStats,
    /// Seeds whose map max is within 10 % of the clean run's (ratio ≤ 1.1).
    pub within_10_percent_of_clean: usize,
    pub max_over_oracle: SeedStats,
    /// Lowest fraction of wrong rows flagged over the seeds.
    pub worst_wrong_flagged_fraction: f64,
    /// Highest fraction of good rows flagged over the seeds.
    pub worst_good_flagged_fraction: f64,
}

/// The robust study over `seeds` consecutive seeds from `cfg.seed`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustSeedsReport {
    pub per_seed: Vec<RobustReport>,
    pub summary: Vec<RobustSummary>,
    pub seconds: f64,
}

/// [`robust_study`] for seeds `cfg.seed .. cfg.seed + seeds`, summarised per loss.
pub fn robust_seeds(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    cfg: &RobustConfig,
    seeds: usize,
    progress: &dyn Fn(&str),
) -> Result<RobustSeedsReport, StudyError> {
    if seeds == 0 {
        return Err(StudyError::Config("need at least one seed".into()));
    }
    let t0 = Instant::now();
    let mut per_seed = Vec::with_capacity(seeds);
    for k in 0..seeds as u64 {
        let mut c = cfg.clone();
        c.seed = cfg.seed + k;
        progress(&format!("seed {}", c.seed));
        per_seed.push(robust_study(scenario, catalog, &c, &|_| {})?);
    }
    let mut losses = vec![RobustLoss::None];
    losses.extend(cfg.losses.iter().copied());
    let summary = losses
        .iter()
        .map(|l| {
            let (name, k) = loss_name(l);
            let cases: Vec<&RobustCase> = per_seed
                .iter()
                .filter_map(|r| r.case(name, RobustData::Bad))
                .collect();
            let col = |f: fn(&RobustCase) -> f64| cases.iter().map(|c| f(c)).collect::<Vec<_>>();
            RobustSummary {
                loss: name.into(),
                k,
                seeds: cases.len(),
                max_over_clean: SeedStats::of(&col(|c| c.max_over_clean)),
                within_10_percent_of_clean: cases
                    .iter()
                    .filter(|c| c.max_over_clean <= 1.1)
                    .count(),
                max_over_oracle: SeedStats::of(&col(|c| c.max_over_oracle)),
                worst_wrong_flagged_fraction: col(|c| c.wrong_flagged_fraction)
                    .into_iter()
                    .fold(f64::INFINITY, f64::min),
                worst_good_flagged_fraction: col(|c| c.good_flagged_fraction)
                    .into_iter()
                    .fold(0.0, f64::max),
            }
        })
        .collect();
    Ok(RobustSeedsReport {
        per_seed,
        summary,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The many-seed summary as markdown.
pub fn robust_seeds_markdown(r: &RobustSeedsReport) -> String {
    let mut s = String::new();
    let first = &r.per_seed[0];
    let _ = writeln!(
        s,
        "Robust study over {} seeds ({}..{}), {} images each, {}; {:.1} s. Runs on the data with wrong stars:\n",
        r.per_seed.len(),
        first.config.seed,
        first.config.seed + r.per_seed.len() as u64 - 1,
        first.config.images,
        first.config.weighting.name(),
        r.seconds
    );
    let _ = writeln!(s, "| loss | k | max / clean: mean | range | seeds ≤ 1.1 | max / oracle: mean | range | wrong flagged (worst seed) | good flagged (worst seed) |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for c in &r.summary {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.3} – {:.3} | {} / {} | {:.3} | {:.3} – {:.3} | {:.2} % | {:.3} % |",
            c.loss,
            c.k,
            c.max_over_clean.mean,
            c.max_over_clean.min,
            c.max_over_clean.max,
            c.within_10_percent_of_clean,
            c.seeds,
            c.max_over_oracle.mean,
            c.max_over_oracle.min,
            c.max_over_oracle.max,
            100.0 * c.worst_wrong_flagged_fraction,
            100.0 * c.worst_good_flagged_fraction
        );
    }
    s
}
