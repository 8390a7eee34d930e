//! The shipped experiment configs parse, and the README's `navcal run` example holds what it
//! says it holds (a stepwise scheme, the cubic, attitude-aware weights, a robust loss).

use navcal_estimator::RobustLoss;
use navcal_lab::experiment::{PaperConfig, RunConfig};
use navcal_pipeline::ModelChoice;

#[test]
fn run_stepwise_config_parses_to_what_the_readme_says() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/experiments/run-stepwise.toml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let cfg = RunConfig::parse(&text, "docs/experiments/run-stepwise.toml").unwrap();
    assert_eq!(cfg.scenario.images, 300);
    assert_eq!(cfg.scenario.seed, 7);
    let c = cfg.calibration.config();
    assert_eq!(c.scheme.name, "stepwise");
    let stages: Vec<&str> = c.scheme.stages.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(stages, ["external", "internal"]);
    assert_eq!(c.model, ModelChoice::polynomial(3));
    assert_eq!(c.attitude_sigma_arcsec, Some(3.0));
    assert_eq!(c.robust, RobustLoss::Cauchy { k: 5.0 });
    assert_eq!(c.solver.name(), "gauss-newton");
}

#[test]
fn shipped_paper_config_parses_and_unknown_keys_are_refused() {
    let cfg = PaperConfig::parse(PaperConfig::DEFAULT_TOML, "paper.toml").unwrap();
    assert_eq!(cfg.scenario.seed, 2016);
    assert_eq!(cfg.degree, 3);
    let bad = format!("{}\nnot_a_key = 1\n", PaperConfig::DEFAULT_TOML);
    let err = PaperConfig::parse(&bad, "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.toml") && err.contains("not_a_key"),
        "{err}"
    );
}
