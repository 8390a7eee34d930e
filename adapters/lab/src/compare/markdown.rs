//! The comparison's tables (compare.md), its JSON and its figures.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use navcal_estimator::Correlation;

use super::results::{CombinationResult, CompareReport, StageSummary};
use super::CompareError;
use crate::plots::{plot_bars, plot_matrix_heatmap};

/// A condition number for a table: `3.2e14`, `∞`, `—` (not computed).
pub fn fmt_condition(k: f64) -> String {
    if k.is_nan() {
        "—".into()
    } else if k.is_infinite() {
        "∞".into()
    } else {
        format!("{k:.1e}")
    }
}

/// A correlation with enough digits to tell how close to ±1 it is.
pub fn fmt_correlation(c: f64) -> String {
    if !c.is_finite() {
        return "—".into();
    }
    let gap = 1.0 - c.abs();
    let digits = if gap <= 0.0 {
        12
    } else {
        ((-gap.log10()).ceil() as usize + 1).clamp(2, 12)
    };
    format!("{c:+.digits$}")
}

fn fmt_num(v: f64, prec: usize) -> String {
    if v.is_finite() {
        format!("{v:.prec$}")
    } else {
        "—".into()
    }
}

fn fmt_sci(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    let a = v.abs();
    if a == 0.0 || (1e-2..1e4).contains(&a) {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

/// The short form of a failure for a table cell.
fn short_failure(reason: &str) -> String {
    if reason.contains("singular") {
        "singular normal matrix".into()
    } else if reason.starts_with("evaluation of observation") {
        // A residual could not be evaluated at the iterate: the solve ran away.
        "diverged (invalid iterate)".into()
    } else {
        let mut s: String = reason.chars().take(60).collect();
        if reason.chars().count() > 60 {
            s.push('…');
        }
        s
    }
}

/// What happened in the runs of a combination that did not converge, counted by kind:
/// `17× singular normal matrix, 3× diverged (invalid iterate)`.
fn outcome_note(r: &CombinationResult) -> String {
    let mut kinds: Vec<(String, usize)> = Vec::new();
    for run in &r.runs {
        let kind = match &run.failure {
            Some(f) => short_failure(f),
            None if !run.converged() => "iteration cap".into(),
            None => continue,
        };
        match kinds.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, n)) => *n += 1,
            None => kinds.push((kind, 1)),
        }
    }
    kinds
        .iter()
        .map(|(k, n)| format!("{n}× {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The report as markdown: the main table, the correlation table, formal σ against Monte
/// Carlo scatter, and the failures with their full diagnostic reasons.
pub fn compare_markdown(report: &CompareReport) -> String {
    let mut md = String::new();
    intro_section(&mut md, report);
    results_table(&mut md, report);
    correlation_section(&mut md, report);
    scatter_section(&mut md, report);
    failures_section(&mut md, report);
    let _ = writeln!(md, "\nTotal time {:.1} s.", report.seconds);
    md
}

/// The title and the paragraph saying what was run and how to read the tables.
fn intro_section(md: &mut String, report: &CompareReport) {
    let sc = &report.scenario;
    let rows = if report.rows_per_run.is_empty() {
        0.0
    } else {
        report.rows_per_run.iter().sum::<usize>() as f64 / report.rows_per_run.len() as f64
    };
    let _ = writeln!(
        md,
        "# Joint versus stepwise{}\n\n{} Monte Carlo run(s) (seeds {}), {} calibration images per run \
         (mean {:.0} stars), {} check images; noise {} px centroid, {}\" attitude per image; unit \
         weights (the paper's estimator); every solve starts from table 2's initial values. \
         Angles in arcseconds. κ is λmax/λmin of the Jacobi-scaled normal matrix of each stage \
         (median over runs) where the stage started and where it ended. Δ angles are estimate \
         minus truth; tilt and twist split the mounting error into its part across the \
         boresight and its part about it. Errors are means over the runs that produced a \
         calibration; \"ok\" counts those, \"conv.\" those whose every stage met its \
         stopping rule.\n",
        if report.name.is_empty() { String::new() } else { format!(": {}", report.name) },
        report.runs,
        report
            .seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        sc.images,
        rows,
        sc.check.images,
        sc.noise.centroid_sigma_px,
        sc.noise.attitude_sigma_arcsec,
    );
}

/// The main table: one row per combination.
fn results_table(md: &mut String, report: &CompareReport) {
    let _ = writeln!(
        md,
        "| combination | ok | conv. | iterations | κ at start | κ at end | Δpitch \" | Δroll \" | Δyaw \" | tilt \" | twist \" | map RMS \" | map max \" | check mean \" | solve s | note |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in &report.results {
        md.push_str(&result_row(r));
    }
}

/// `f` of each stage, alternation rounds (`external#2`) listed after their stage:
/// `external 4/2/2`.
fn per_stage(r: &CombinationResult, f: &dyn Fn(&StageSummary) -> String) -> String {
    let mut groups: Vec<(&str, Vec<String>)> = Vec::new();
    for s in &r.stages {
        let base = s.name.split('#').next().unwrap_or(&s.name);
        match groups.iter_mut().find(|(b, _)| *b == base) {
            Some((_, v)) => v.push(f(s)),
            None => groups.push((base, vec![f(s)])),
        }
    }
    groups
        .iter()
        .map(|(b, v)| format!("{b} {}", v.join("/")))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The errors a row of the main table shows, arcsec.
struct RowErrors {
    external: [f64; 3],
    tilt_twist: [f64; 2],
    map_rms: f64,
    map_max: f64,
    check_mean: f64,
    /// The numbers are where the failed solves stopped, shown in parentheses.
    endpoint: bool,
}

impl RowErrors {
    /// A row with no calibration shows, in parentheses, what its failed end point gives.
    fn of(r: &CombinationResult) -> Self {
        match (&r.external_error_arcsec, &r.endpoint) {
            (Some(e), _) => Self {
                external: *e,
                tilt_twist: r.mounting_tilt_twist_arcsec.unwrap_or([f64::NAN; 2]),
                map_rms: r.map_rms_arcsec,
                map_max: r.map_max_arcsec,
                check_mean: r.check_mean_arcsec,
                endpoint: false,
            },
            (None, Some(p)) => Self {
                external: p.external_error_arcsec,
                tilt_twist: p.mounting_tilt_twist_arcsec,
                map_rms: p.map_rms_arcsec,
                map_max: p.map_max_arcsec,
                check_mean: p.check_mean_arcsec,
                endpoint: true,
            },
            (None, None) => Self {
                external: [f64::NAN; 3],
                tilt_twist: [f64::NAN; 2],
                map_rms: f64::NAN,
                map_max: f64::NAN,
                check_mean: f64::NAN,
                endpoint: false,
            },
        }
    }

    fn cell(&self, v: f64, prec: usize) -> String {
        let t = fmt_num(v, prec);
        if self.endpoint && v.is_finite() {
            format!("({t})")
        } else {
            t
        }
    }
}

/// The note column: the failed runs by kind and what their end points give.
fn row_note(r: &CombinationResult, endpoint_shown: bool) -> String {
    let mut note = outcome_note(r);
    if let Some(p) = &r.endpoint {
        if endpoint_shown {
            note.push_str(&format!("; (…) = where {} failed solve(s) stopped", p.runs));
        } else {
            note.push_str(&format!(
                "; the {} failed runs' end points: map RMS {}\"",
                p.runs,
                fmt_num(p.map_rms_arcsec, 3)
            ));
        }
    }
    note
}

/// One combination's row of the main table.
fn result_row(r: &CombinationResult) -> String {
    let its = per_stage(r, &|s| format!("{:.0}", s.iterations));
    let conds = per_stage(r, &|s| fmt_condition(s.scaled_condition));
    let start_conds = per_stage(r, &|s| fmt_condition(s.start_scaled_condition));
    let e = RowErrors::of(r);
    format!(
        "| {} | {}/{} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
        r.combination.label,
        r.succeeded,
        r.runs.len(),
        r.converged,
        r.runs.len(),
        its,
        start_conds,
        conds,
        e.cell(e.external[0], 1),
        e.cell(e.external[1], 1),
        e.cell(e.external[2], 1),
        e.cell(e.tilt_twist[0], 1),
        e.cell(e.tilt_twist[1], 1),
        e.cell(e.map_rms, 3),
        e.cell(e.map_max, 3),
        e.cell(e.check_mean, 3),
        fmt_num(r.seconds, 3),
        row_note(r, e.endpoint)
    )
}

/// The three largest correlations of a stage: `stage: a~b +0.99, …`.
fn top3((stage, v): &(String, Vec<Correlation>)) -> String {
    if v.is_empty() {
        return "—".to_string();
    }
    let list = v
        .iter()
        .take(3)
        .map(|c| format!("{}~{} {}", c.a, c.b, fmt_correlation(c.correlation)))
        .collect::<Vec<_>>()
        .join(", ");
    format!("{stage}: {list}")
}

/// "Correlations": one column per configured pair that some combination freed together.
fn correlation_section(md: &mut String, report: &CompareReport) {
    let mut pair_cols: Vec<(String, String)> = Vec::new();
    for r in &report.results {
        for p in &r.pairs {
            if !pair_cols.iter().any(|(a, b)| *a == p.a && *b == p.b) {
                pair_cols.push((p.a.clone(), p.b.clone()));
            }
        }
    }
    let _ = writeln!(
        md,
        "\n## Correlations\n\nTable 1's pairs where one stage freed both (mean over runs), as \
         `at end (at start)`: at the stage's solution and at the point it started from (the \
         ground values for a first stage). Then the three largest correlations of the \
         worst-conditioned stage, at its end and at its start (first run).\n"
    );
    let mut head = String::from("| combination |");
    let mut rule = String::from("|---|");
    for (a, b) in &pair_cols {
        let _ = write!(head, " {a}~{b} |");
        rule.push_str("---|");
    }
    head.push_str(" largest at end | largest at start |");
    rule.push_str("---|---|");
    let _ = writeln!(md, "{head}\n{rule}");
    for r in &report.results {
        let mut line = format!("| {} |", r.combination.label);
        for (a, b) in &pair_cols {
            let c = r
                .pairs
                .iter()
                .find(|p| &p.a == a && &p.b == b)
                .map(|p| {
                    format!(
                        "{} ({})",
                        fmt_correlation(p.correlation),
                        fmt_correlation(p.start_correlation)
                    )
                })
                .unwrap_or_else(|| "—".into());
            let _ = write!(line, " {c} |");
        }
        let _ = writeln!(
            line,
            " {} | {} |",
            top3(&r.top_correlations),
            top3(&r.start_top_correlations)
        );
        md.push_str(&line);
    }
}

/// "Formal σ against Monte Carlo scatter": one row per combination and parameter.
fn scatter_section(md: &mut String, report: &CompareReport) {
    let _ = writeln!(
        md,
        "\n## Formal σ against Monte Carlo scatter\n\nFormal σ: mean over the runs of \
         σ0²·N⁻¹'s diagonal from the last stage that freed the parameter (unit weights, so \
         it assumes independent errors per star). Monte Carlo σ: sample standard deviation \
         of the estimates over the runs that succeeded. Mean error: mean estimate minus the \
         true (strict-model) value, where there is one.\n"
    );
    let _ = writeln!(
        md,
        "| combination | parameter | unit | formal σ | MC σ | MC / formal | mean error |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for r in &report.results {
        for s in &r.scatter {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} |",
                r.combination.label,
                s.name,
                s.unit,
                fmt_sci(s.formal_sd),
                fmt_sci(s.monte_carlo_sd),
                fmt_num(s.monte_carlo_sd / s.formal_sd, 2),
                s.mean_error.map(fmt_sci).unwrap_or_else(|| "—".into())
            );
        }
    }
}

/// "Failures", when a combination had any: its full diagnostic reason.
fn failures_section(md: &mut String, report: &CompareReport) {
    let failures: Vec<&CombinationResult> = report
        .results
        .iter()
        .filter(|r| r.failure.is_some())
        .collect();
    if !failures.is_empty() {
        let _ = writeln!(md, "\n## Failures\n");
        for r in failures {
            let _ = writeln!(
                md,
                "- **{}** ({} of {} runs failed): {}",
                r.combination.label,
                r.runs.len() - r.succeeded,
                r.runs.len(),
                r.failure.as_deref().unwrap_or("")
            );
        }
    }
}

/// Write `compare.md`, `compare.json`, `condition.svg`, `map-error.svg` and, for the
/// combination drawn, `correlation-joint-strict.svg` (at the ground values the solve starts
/// from) and `correlation-joint-strict-end.svg` (at its end) into `dir`; returns the files.
pub fn write_compare_outputs(
    report: &CompareReport,
    dir: &Path,
) -> Result<Vec<PathBuf>, CompareError> {
    let write = |path: PathBuf, text: String| -> Result<PathBuf, CompareError> {
        navcal_io::atomic::write_atomic(&path, text).map_err(|source| CompareError::Write {
            path: path.display().to_string(),
            source,
        })?;
        Ok(path)
    };
    std::fs::create_dir_all(dir).map_err(|source| CompareError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let mut files = vec![
        write(dir.join("compare.md"), compare_markdown(report))?,
        write(
            dir.join("compare.json"),
            navcal_io::nonfinite::to_string_pretty(report).expect("report serialises"),
        )?,
    ];
    let labels: Vec<String> = report
        .results
        .iter()
        .map(|r| r.combination.label.clone())
        .collect();
    let cond: Vec<f64> = report
        .results
        .iter()
        .map(|r| r.max_scaled_condition)
        .collect();
    let p = dir.join("condition.svg");
    plot_bars(
        &labels,
        &cond,
        true,
        "scaled condition number (worst stage, at its end)",
        "Condition number of the scaled normal matrix per combination (n/a: infinite)",
        &p,
    )?;
    files.push(p);
    let map: Vec<f64> = report.results.iter().map(|r| r.map_rms_arcsec).collect();
    let p = dir.join("map-error.svg");
    // Log scale: sub-arcsecond differences sit beside diverged solves at 100".
    plot_bars(
        &labels,
        &map,
        true,
        "focal-plane map RMS error (arcsec, log scale)",
        "Focal-plane line-of-sight error per combination (mean over runs; n/a: no calibration)",
        &p,
    )?;
    files.push(p);
    if let Some(h) = &report.heatmap {
        if let Some(start) = &h.start {
            let p = dir.join("correlation-joint-strict.svg");
            plot_matrix_heatmap(
                &h.names,
                start,
                &format!("At the ground values: {}", h.label),
                &p,
            )?;
            files.push(p);
        }
        let p = dir.join("correlation-joint-strict-end.svg");
        plot_matrix_heatmap(
            &h.names,
            &h.end,
            &format!("At the solution: {}", h.label),
            &p,
        )?;
        files.push(p);
    }
    Ok(files)
}
