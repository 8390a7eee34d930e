//! `navcal compare` (docs/spec.md §4 "Joint solve"): the config file, and an end-to-end run on a
//! small case showing the paper's claim in numbers — the joint strict-model solve is
//! ill-conditioned where the stepwise one is not, and table 1's pairs are what correlate.

use std::sync::OnceLock;

use navcal_catalogs::SyntheticCatalog;
use navcal_lab::compare::{
    compare_markdown, fmt_condition, fmt_correlation, run_compare, scheme_by_name,
    write_compare_outputs, CombinationResult, CompareConfig, CompareError, CompareReport,
};
use navcal_models::frames::paper_detector;
use navcal_models::problems::CalibrationProblem;
use navcal_models::StrictCamera;
use navcal_pipeline::ModelChoice;
use navcal_sim::scenario::Scenario;

/// The shipped comparison config, read where the README points (docs/experiments/).
fn shipped() -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/experiments/compare-paper.toml"
    );
    std::fs::read_to_string(path).unwrap()
}

fn catalog() -> &'static SyntheticCatalog {
    static CAT: OnceLock<SyntheticCatalog> = OnceLock::new();
    CAT.get_or_init(|| Scenario::paper().catalog.build().unwrap())
}

/// The small case: 150 images of the paper's setup, 30 check images, two Monte Carlo runs.
const SMALL: &str = r#"
name = "small"
runs = 2
heatmap = "joint · strict · lm · table-1 set"

[scenario]
seed = 7
images = 150
[scenario.check]
images = 30

[[matrix]]
schemes = ["stepwise"]
models = ["polynomial-3"]
solvers = ["gauss-newton"]

[[matrix]]
schemes = ["joint", "stepwise"]
models = ["strict"]
solvers = ["gauss-newton"]
fix = ["scale"]

[[matrix]]
schemes = ["joint", "stepwise"]
models = ["strict"]
solvers = ["gauss-newton", "lm"]
fix = ["phi", "omega", "kappa", "scale", "p1", "p2"]
tag = "table-1 set"
"#;

fn small() -> &'static CompareReport {
    static REPORT: OnceLock<CompareReport> = OnceLock::new();
    REPORT.get_or_init(|| {
        let cfg = CompareConfig::parse(SMALL, "small").unwrap();
        let t = std::time::Instant::now();
        let r = run_compare(&cfg, catalog(), &|_| {}).unwrap();
        eprintln!("small comparison in {:.2?}", t.elapsed());
        r
    })
}

fn get<'a>(r: &'a CompareReport, label: &str) -> &'a CombinationResult {
    r.result(label)
        .unwrap_or_else(|| panic!("no combination `{label}`"))
}

fn max_start(c: &CombinationResult) -> f64 {
    c.stages
        .iter()
        .map(|s| s.start_scaled_condition)
        .fold(0.0, f64::max)
}

fn max_end(c: &CombinationResult) -> f64 {
    c.stages
        .iter()
        .map(|s| s.scaled_condition)
        .fold(0.0, f64::max)
}

fn err_text(text: &str) -> String {
    match CompareConfig::parse(text, "test.toml") {
        Err(e @ CompareError::Config { .. }) => e.to_string(),
        Err(e) => panic!("expected a config error, got {e}"),
        Ok(_) => panic!("expected an error for:\n{text}"),
    }
}

#[test]
fn shipped_config_parses_and_expands() {
    let cfg = CompareConfig::parse(&shipped(), "compare-paper.toml").unwrap();
    assert_eq!(cfg.runs, 20);
    assert_eq!(cfg.scenario.images, 1000);
    let combos = cfg.combinations().unwrap();
    // 5 + 3 + 1 + 4 + 4 + 2 + 1 + 4 entries of the file's matrix.
    assert_eq!(combos.len(), 24);
    assert_eq!(combos[0].label, "stepwise · polynomial-3 · gauss-newton");
    assert_eq!(combos[0].model, ModelChoice::polynomial(3));
    let labels: std::collections::BTreeSet<_> = combos.iter().map(|c| &c.label).collect();
    assert_eq!(labels.len(), combos.len(), "labels are unique");
    assert!(combos
        .iter()
        .any(|c| c.label == cfg.heatmap.clone().unwrap()));
}

#[test]
fn unknown_keys_and_bad_names_are_errors() {
    let base = "[[matrix]]\nschemes = [\"joint\"]\nmodels = [\"strict\"]\nsolvers = [\"lm\"]\n";
    assert!(CompareConfig::parse(base, "t").is_ok());
    // Without a [scenario] table, the small default (300 images) applies.
    assert_eq!(
        CompareConfig::parse(base, "t").unwrap().scenario.images,
        300
    );

    let e = err_text(&format!("rnus = 3\n{base}"));
    assert!(e.contains("test.toml") && e.contains("rnus"), "{e}");
    let e = err_text(&format!("{base}fixx = [\"scale\"]\n"));
    assert!(e.contains("fixx"), "{e}");
    let e = err_text(&format!("[scenario]\nimagez = 3\n{base}"));
    assert!(e.contains("imagez"), "{e}");
    let e = err_text(&base.replace("\"joint\"", "\"jiont\""));
    assert!(e.contains("unknown scheme `jiont`"), "{e}");
    let e = err_text(&base.replace("\"strict\"", "\"polynomial-9\""));
    assert!(e.contains("degree"), "{e}");
    let e = err_text(&base.replace("\"lm\"", "\"newton\""));
    assert!(e.contains("unknown solver `newton`"), "{e}");
    let e = err_text(&format!("{base}fix = [\"scal\"]\n"));
    assert!(e.contains("`scal`"), "{e}");
    let e = err_text(&format!("heatmap = \"nope\"\n{base}"));
    assert!(e.contains("nope"), "{e}");
    let e = err_text(&format!("runs = 0\n{base}"));
    assert!(e.contains("runs"), "{e}");
    let e = err_text(&format!("{base}fix = [\"scale\"]\nfree = [\"scale\"]\n"));
    assert!(e.contains("both fixed and freed"), "{e}");
    let e = err_text(&format!("{base}free = [\"sclae\"]\n"));
    assert!(e.contains("`free` names `sclae`"), "{e}");
    let e = err_text(&format!("{base}{base}"));
    assert!(e.contains("listed twice"), "{e}");
    let e = err_text("runs = 1\n");
    assert!(e.contains("matrix"), "{e}");
}

#[test]
fn schemes_by_name_and_fixed_parameters() {
    assert_eq!(scheme_by_name("stepwise-x3").unwrap().rounds, 3);
    assert_eq!(scheme_by_name("joint").unwrap().stages.len(), 1);
    assert!(scheme_by_name("stepwise-x0").is_err());
    assert!(scheme_by_name("stepwise-xy").is_err());

    let cfg = CompareConfig::parse(
        "[[matrix]]\nschemes = [\"joint\", \"stepwise\"]\nmodels = [\"strict\", \"pinhole\"]\n\
         solvers = [\"lm\"]\nfix = [\"scale\"]\n",
        "t",
    )
    .unwrap();
    let combos = cfg.combinations().unwrap();
    assert_eq!(combos.len(), 4);
    let strict = StrictCamera::new(paper_detector(), 2100.0, 0.0, 0.0);
    let params = CalibrationProblem::new(&strict, 1.0).parameters_owned();
    let joint = combos
        .iter()
        .find(|c| c.scheme == "joint" && c.model.name() == "strict")
        .unwrap();
    assert_eq!(joint.fixed, vec!["scale".to_string()]);
    let s = joint.scheme(&params).unwrap();
    assert_eq!(s.stages.len(), 1);
    assert_eq!(s.stages[0].free.len(), params.len() - 1);
    assert!(!s.stages[0].free.iter().any(|n| n == "scale"));
    // The pinhole has no `scale`: nothing is fixed for it.
    let pin = combos
        .iter()
        .find(|c| c.model.name() == "pinhole" && c.scheme == "stepwise")
        .unwrap();
    assert!(pin.fixed.is_empty());
    assert_eq!(pin.label, "stepwise · pinhole · lm");

    // `free` adds a parameter outside the `internal` group to the stages that free the
    // internal model: the strict model's gauge `scale`.
    let cfg = CompareConfig::parse(
        "[[matrix]]\nschemes = [\"joint\", \"stepwise\"]\nmodels = [\"strict\"]\n\
         solvers = [\"lm\"]\nfree = [\"scale\"]\n",
        "t",
    )
    .unwrap();
    let combos = cfg.combinations().unwrap();
    assert_eq!(combos[0].label, "joint · strict · lm · freed scale");
    let joint = combos[0].scheme(&params).unwrap();
    assert_eq!(joint.stages[0].free.len(), params.len());
    let step = combos[1].scheme(&params).unwrap();
    assert!(
        !step.stages[0].free.iter().any(|n| n == "scale"),
        "external stage"
    );
    assert!(
        step.stages[1].free.iter().any(|n| n == "scale"),
        "internal stage"
    );
    // Without `free`, the `internal` group leaves `scale` out.
    let plain = CompareConfig::parse(
        "[[matrix]]\nschemes = [\"joint\"]\nmodels = [\"strict\"]\nsolvers = [\"lm\"]\n",
        "t",
    )
    .unwrap()
    .combinations()
    .unwrap();
    let mask = navcal_estimator::Mask::from_selectors(
        &params,
        &plain[0].scheme(&params).unwrap().stages[0].free,
    )
    .unwrap();
    assert_eq!(mask.free_indices().len(), params.len() - 1);
}

#[test]
fn number_formats() {
    assert_eq!(fmt_condition(f64::INFINITY), "∞");
    assert_eq!(fmt_condition(f64::NAN), "—");
    assert_eq!(fmt_condition(2.65e5), "2.6e5");
    assert_eq!(fmt_correlation(0.5), "+0.50");
    assert_eq!(fmt_correlation(-0.9999997), "-0.99999970");
}

/// The paper's claim, end to end: a joint solve of the strict model is ill-conditioned,
/// the stepwise solve is not, and pitch~x0, roll~y0 are what correlate.
#[test]
fn joint_strict_is_ill_conditioned_stepwise_is_not() {
    let r = small();
    assert_eq!(r.runs, 2);
    assert!(
        r.rows_per_run.iter().all(|&n| n > 500),
        "{:?}",
        r.rows_per_run
    );

    // The paper's stepwise method converges in every run; its worst stage (the external
    // one: a narrow field barely sees a rotation about the boresight) stays near 1e5.
    let paper = get(r, "stepwise · polynomial-3 · gauss-newton");
    assert_eq!(paper.succeeded, 2);
    assert_eq!(paper.converged, 2);
    let stepwise_max = max_end(paper).max(max_start(paper));
    assert!(stepwise_max < 1e7, "stepwise κ {stepwise_max:e}");
    assert!(paper.map_rms_arcsec < 1.0, "{}", paper.map_rms_arcsec);

    // The whole strict model freed with the angles: at least 1e4 times worse, and Gauss-
    // Newton refuses it as singular (a row, not an abort).
    let joint = get(r, "joint · strict · gauss-newton · fixed scale");
    let joint_k = max_start(joint);
    assert!(
        joint_k >= 1e4 * stepwise_max,
        "joint κ {joint_k:e} vs stepwise {stepwise_max:e}"
    );
    assert!(max_end(joint) >= 1e4 * stepwise_max);
    assert_eq!(joint.succeeded, 0);
    assert!(joint.failure.as_deref().unwrap().contains("singular"));

    // Table 1's parameter set (angles, x0, y0, f, k1) at the ground values: the same ratio
    // against the stepwise solve of the same parameters, and table 1's pairs lead.
    let t1 = get(r, "joint · strict · lm · table-1 set");
    let t1_step = get(r, "stepwise · strict · gauss-newton · table-1 set");
    let step_k = max_start(t1_step).max(max_end(t1_step));
    assert!(
        max_start(t1) >= 1e4 * step_k,
        "table-1 joint κ {:e} vs stepwise {step_k:e}",
        max_start(t1)
    );
    eprintln!(
        "small case: stepwise κ max {stepwise_max:.2e}; joint strict κ start {joint_k:.2e} end {:.2e}; \
         table-1 joint κ start {:.2e} end {:.2e}, its stepwise {step_k:.2e}",
        max_end(joint),
        max_start(t1),
        max_end(t1)
    );
    let (stage, top) = &t1.start_top_correlations;
    assert_eq!(stage, "joint");
    let names: Vec<(String, String)> = top.iter().map(|c| (c.a.clone(), c.b.clone())).collect();
    for (a, b) in [("pitch", "x0"), ("roll", "y0")] {
        let c = top
            .iter()
            .find(|c| c.a == a && c.b == b)
            .unwrap_or_else(|| panic!("{a}~{b} not among the most correlated {names:?}"));
        assert!(c.correlation.abs() > 0.95, "{a}~{b} {}", c.correlation);
    }
    let pair = |a: &str, b: &str| {
        t1.pairs
            .iter()
            .find(|p| p.a == a && p.b == b)
            .unwrap_or_else(|| panic!("pair {a}~{b}"))
    };
    assert!(pair("roll", "y0").start_correlation.abs() > 0.9999);
    assert!(pair("f", "k1").start_correlation.abs() > 0.8);
    eprintln!(
        "table-1 joint at start: {}",
        top.iter()
            .take(6)
            .map(|c| format!("{}~{} {:+.7}", c.a, c.b, c.correlation))
            .collect::<Vec<_>>()
            .join(", ")
    );
    eprintln!(
        "map RMS: stepwise cubic {:.3}\", table-1 joint LM {:.3}\"",
        paper.map_rms_arcsec, t1.map_rms_arcsec
    );
    // LM gets through it and gives a good line of sight.
    assert_eq!(t1.converged, 2);
    assert!(t1.map_rms_arcsec < 1.0, "{}", t1.map_rms_arcsec);

    // Monte Carlo columns: both runs counted, scatter finite for the angles.
    let s = paper.scatter.iter().find(|s| s.name == "pitch").unwrap();
    assert!(s.formal_sd > 0.0 && s.monte_carlo_sd > 0.0, "{s:?}");
    assert_eq!(s.unit, "arcsec");
}

#[test]
fn report_files_are_written_and_read_back() {
    let r = small();
    let md = compare_markdown(r);
    for c in &r.results {
        assert!(md.contains(&format!("| {} |", c.combination.label)));
    }
    assert!(md.contains("singular normal matrix"));
    let dir = tempfile::tempdir().unwrap();
    let files = write_compare_outputs(r, dir.path()).unwrap();
    for name in [
        "compare.md",
        "compare.json",
        "condition.svg",
        "map-error.svg",
        "correlation-joint-strict.svg",
        "correlation-joint-strict-end.svg",
    ] {
        let p = dir.path().join(name);
        assert!(files.contains(&p), "{name} not listed");
        assert!(
            std::fs::metadata(&p).unwrap().len() > 100,
            "{name} is empty"
        );
    }
    let text = std::fs::read_to_string(dir.path().join("compare.json")).unwrap();
    let back: CompareReport = navcal_io::nonfinite::from_str(&text).unwrap();
    assert_eq!(back.results.len(), r.results.len());
    assert_eq!(back.seeds, r.seeds);
    let h = back.heatmap.as_ref().unwrap();
    assert_eq!(h.names.len(), 7);
    assert_eq!(h.end.len(), 49);
}
