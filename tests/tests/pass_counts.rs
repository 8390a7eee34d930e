//! How many passes over the observations a calibration makes (docs/benchmarks.md "Passes"):
//! the regression guard of issue "Fast again" — a pass costs a read of every row, so a
//! change in any count below is a change in the run time of every large calibration, and
//! must be a decision (update the count and the table in docs/benchmarks.md), not an
//! accident. The counts are deterministic: a fixed simulation, one thread.
//!
//! The stepwise solve makes, in order (table in docs/benchmarks.md "Passes over the data"):
//! - the row-σ check (with `--centroid-sigma-from-file` only) and the dependences' row check
//!   (with a `[dependence]` only): none here;
//! - the external stage: one pass per Gauss-Newton iteration (the normal equations and the
//!   cost at a point come from one fold);
//! - the internal stage: the polynomial model is linear in its coefficients, so its shared
//!   block is folded once and every iteration is solved from it (one pass); under the
//!   attitude term or a robust loss the general path folds once per iteration;
//! - a robust loss: one estimating pass (its scale) at every accepted point, the start of
//!   each stage included;
//! - two screening passes at the solution (its robust scale, then the rows beyond 5σ);
//! - with `--attitude-out`, one more to recover each image's attitude correction.

use navcal_estimator::{EstimationError, ObservationSource, SliceSource};
use navcal_models::Observation;
use navcal_pipeline::request::CalibrationRequest;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;

/// A source that counts the passes made over it.
struct Counting<'a, 'c> {
    inner: SliceSource<'a, Observation>,
    passes: &'c std::cell::Cell<usize>,
}

impl ObservationSource<Observation> for Counting<'_, '_> {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        self.passes.set(self.passes.get() + 1);
        self.inner.pass(visit)
    }
}

fn observations() -> (navcal_io::camera_file::CameraFile, Vec<Observation>) {
    let mut sc = Scenario::paper();
    sc.images = 120;
    sc.seed = 7;
    sc.catalog.count = 200_000;
    sc.check.images = 2;
    let cat = sc.catalog.build().unwrap();
    let sim = simulate(&sc, &cat).unwrap();
    (
        sc.ground_camera().camera_file(),
        sim.calibration_observations(),
    )
}

/// The passes of one calibration, and its stages' iteration counts.
fn passes(req: &CalibrationRequest, attitudes: bool) -> (usize, Vec<usize>) {
    let (camera, obs) = observations();
    let prepared = req.prepare(&camera, None).unwrap();
    let count = std::cell::Cell::new(0);
    let source = Counting {
        inner: SliceSource::new(&obs),
        passes: &count,
    };
    let mut sink = |_: &navcal_models::problems::AttitudeCorrection| Ok(());
    let run = prepared
        .run(
            source,
            None,
            &mut |_| Ok(()),
            attitudes.then_some(&mut sink as &mut _),
        )
        .unwrap();
    let iterations = run.summary.stages.iter().map(|s| s.1.iterations).collect();
    (count.get(), iterations)
}

/// The screening's passes at the solution.
const SCREENING: usize = 2;

#[test]
fn the_default_solve_makes_the_documented_passes() {
    let (n, iterations) = passes(&CalibrationRequest::default(), false);
    // 4 external iterations, the internal block once, the screening.
    assert_eq!(iterations, vec![4, 2]);
    assert_eq!(n, iterations[0] + 1 + SCREENING);
    assert_eq!(n, 7);
}

#[test]
fn the_attitude_term_folds_every_iteration_and_recovers_once() {
    let attitude = CalibrationRequest {
        attitude_sigma_arcsec: Some(3.0),
        ..CalibrationRequest::default()
    };
    let (n, iterations) = passes(&attitude, true);
    assert_eq!(iterations, vec![4, 2]);
    assert_eq!(n, iterations[0] + iterations[1] + SCREENING + 1);
    assert_eq!(n, 9);
}

#[test]
fn a_robust_loss_adds_a_scale_pass_at_every_accepted_point() {
    let robust = CalibrationRequest {
        robust: "cauchy".into(),
        ..CalibrationRequest::default()
    };
    let (n, iterations) = passes(&robust, false);
    assert_eq!(iterations, vec![8, 12]);
    let folds: usize = iterations.iter().sum();
    // A scale pass before each stage's first fold and after each of its steps.
    let scales = folds + iterations.len();
    assert_eq!(n, folds + scales + SCREENING);
    assert_eq!(n, 44);
}
