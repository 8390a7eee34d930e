//! The robust study at a smaller scale: 300 images of the paper's E2 setup
//! with 3 % of the rows naming a wrong star within 1°, over 4 seeds, unit weights.
//!
//! Targets: ≥ 95 % of the wrong rows flagged and < 1 % of the good ones; the
//! robust map max within 10 % of the clean run's. The last one mixes two effects: how well
//! the loss removes the wrong rows, and the 3 % of true stars those rows no longer
//! contribute. The oracle (plain least squares on the bad data with the wrong rows deleted)
//! separates them: clip must equal it, Cauchy be within 10 % of it, and both be within 10 %
//! of the clean run on average over the seeds (single seeds of 300 images scatter by ±20 %
//! between clean and oracle, see docs/accuracy.md).

use std::sync::OnceLock;

use navcal_catalogs::SyntheticCatalog;
use navcal_estimator::RobustLoss;
use navcal_lab::study::{
    beyond_k, no_progress, robust_seeds, RobustConfig, RobustData, RobustSeedsReport,
};
use navcal_sim::scenario::Scenario;

fn catalog() -> &'static SyntheticCatalog {
    static C: OnceLock<SyntheticCatalog> = OnceLock::new();
    C.get_or_init(|| Scenario::paper().catalog.build().unwrap())
}

fn study() -> &'static RobustSeedsReport {
    static R: OnceLock<RobustSeedsReport> = OnceLock::new();
    R.get_or_init(|| {
        let mut cfg = RobustConfig::misidentified_stars(5.0);
        cfg.images = 300;
        cfg.seed = 1;
        robust_seeds(&Scenario::paper(), catalog(), &cfg, 4, &no_progress).unwrap()
    })
}

#[test]
fn plain_least_squares_fails_badly_on_wrong_stars() {
    for r in &study().per_seed {
        assert!(
            r.wrong_rows as f64 > 0.02 * r.rows as f64,
            "{} of {}",
            r.wrong_rows,
            r.rows
        );
        let plain = r.case("none", RobustData::Bad).unwrap();
        assert!(
            plain.max_over_clean > 20.0,
            "seed {}: plain LS max only {:.2}x the clean run's",
            r.config.seed,
            plain.max_over_clean
        );
    }
}

#[test]
fn every_loss_flags_the_wrong_rows_and_spares_the_good_ones() {
    for r in &study().per_seed {
        for loss in ["huber", "cauchy", "clip"] {
            let c = r.case(loss, RobustData::Bad).unwrap();
            assert!(
                c.wrong_flagged_fraction >= 0.95,
                "seed {} {loss}: {:.1} % of the wrong rows flagged",
                r.config.seed,
                100.0 * c.wrong_flagged_fraction
            );
            assert!(
                c.good_flagged_fraction < 0.01,
                "seed {} {loss}: {:.2} % of the good rows flagged",
                r.config.seed,
                100.0 * c.good_flagged_fraction
            );
            // What the calibration result lists is exactly the rows beyond K (for Cauchy
            // too, whose weights are below 1 for every row).
            assert_eq!(
                c.listed,
                c.wrong_flagged + c.good_flagged,
                "seed {} {loss}: the result lists {} rows",
                r.config.seed,
                c.listed
            );
            // On clean data nothing is beyond K.
            let clean = r.case(loss, RobustData::Clean).unwrap();
            assert!(clean.good_flagged_fraction < 0.01);
            assert_eq!(clean.listed, clean.good_flagged, "{loss} on clean data");
        }
    }
}

#[test]
fn clip_equals_the_oracle_and_cauchy_is_close_to_it() {
    let s = study();
    for r in &s.per_seed {
        let clip = r.case("clip", RobustData::Bad).unwrap();
        assert!(
            (clip.max_over_oracle - 1.0).abs() < 1e-6,
            "seed {}: clip {:.6}x oracle",
            r.config.seed,
            clip.max_over_oracle
        );
        let cauchy = r.case("cauchy", RobustData::Bad).unwrap();
        assert!(
            (cauchy.max_over_oracle - 1.0).abs() <= 0.10,
            "seed {}: cauchy {:.3}x oracle",
            r.config.seed,
            cauchy.max_over_oracle
        );
    }
    for loss in ["cauchy", "clip"] {
        let sum = s.summary.iter().find(|c| c.loss == loss).unwrap();
        assert!(
            (sum.max_over_clean.mean - 1.0).abs() <= 0.10,
            "{loss}: mean map max {:.3}x the clean run's",
            sum.max_over_clean.mean
        );
    }
}

#[test]
fn huber_bounds_the_damage_but_keeps_a_pull() {
    // Huber's weight k/z leaves each wrong row a pull of k robust σ: far better than plain
    // least squares, not as good as a redescending loss (docs/accuracy.md).
    for r in &study().per_seed {
        let huber = r.case("huber", RobustData::Bad).unwrap();
        let plain = r.case("none", RobustData::Bad).unwrap();
        assert!(huber.map.max_arcsec * 10.0 < plain.map.max_arcsec);
    }
}

#[test]
fn flag_rule_inverts_each_weight_at_k() {
    let k = 5.0;
    for loss in [
        RobustLoss::Huber { k },
        RobustLoss::Cauchy { k },
        RobustLoss::Clip { k },
    ] {
        assert!(!beyond_k(&loss, loss.weight(0.999 * k)), "{loss:?} below k");
        assert!(beyond_k(&loss, loss.weight(1.001 * k)), "{loss:?} above k");
    }
    assert!(!beyond_k(&RobustLoss::None, 0.0));
}
