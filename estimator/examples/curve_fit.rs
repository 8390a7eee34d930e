//! navcal's estimator on a problem that is not a camera: fit `y = a·exp(−k t) + c` to
//! noisy samples that are generated on the fly (never stored), with the solver chosen by a
//! config string, a two-stage scheme, and the diagnostics of the result.
//!
//! `cargo run -p navcal-estimator --example curve_fit`

use navcal_estimator::{
    EvalError, Evaluator, FnSource, Parameter, Problem, Scheme, Solver, StreamingLinearization,
    Visit,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The problem: parameter names, units, scales and groups; prepared at `x` once per pass,
/// it gives per-observation residuals (`model − measurement`) with their Jacobian.
struct Decay {
    params: Vec<Parameter>,
}

impl Problem for Decay {
    type Obs = (f64, f64); // (t, y)
    type Evaluator<'a> = DecayAt;

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        1
    }

    /// Once per pass: whatever depends on `x` only (here just the three values).
    fn prepare(&self, x: &[f64]) -> Result<DecayAt, EvalError> {
        Ok(DecayAt {
            a: x[0],
            k: x[1],
            c: x[2],
        })
    }
}

/// The problem at one parameter vector.
struct DecayAt {
    a: f64,
    k: f64,
    c: f64,
}

impl Evaluator<(f64, f64)> for DecayAt {
    fn residuals(&mut self, &(t, y): &(f64, f64), r: &mut [f64]) -> Result<(), EvalError> {
        r[0] = self.a * (-self.k * t).exp() + self.c - y;
        Ok(())
    }

    fn jacobian(
        &mut self,
        &(t, y): &(f64, f64),
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        let e = (-self.k * t).exp();
        r[0] = self.a * e + self.c - y;
        jac.copy_from_slice(&[e, -self.a * t * e, 1.0]);
        Ok(())
    }
}

const TRUTH: [f64; 3] = [2.0, 0.7, 0.5];
const SAMPLES: usize = 1_000_000;
const SIGMA: f64 = 0.05;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let problem = Decay {
        params: vec![
            Parameter::new("amplitude", "1", 1.0, "shape"),
            Parameter::new("rate", "1/s", 1.0, "shape"),
            Parameter::new("offset", "1", 1.0, "background"),
        ],
    };

    // A source that regenerates the same samples on every pass, in chunks: memory does not
    // depend on SAMPLES (a file reader would re-read its file here).
    let source = FnSource::new(|visit: Visit<'_, (f64, f64)>| {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let noise = Normal::new(0.0, SIGMA).unwrap();
        let mut chunk = Vec::with_capacity(4096);
        for i in 0..SAMPLES {
            let t = 10.0 * i as f64 / SAMPLES as f64;
            let y = TRUTH[0] * (-TRUTH[1] * t).exp() + TRUTH[2] + noise.sample(&mut rng);
            chunk.push((t, y));
            if chunk.len() == 4096 {
                visit(&chunk)?;
                chunk.clear();
            }
        }
        visit(&chunk)
    });
    let mut lin = StreamingLinearization::new(&problem, source);

    // The solver comes from configuration, as navcal's CLI reads it.
    let solver: Box<dyn Solver> = toml::from_str(
        r#"
        kind = "levenberg_marquardt"
        max_iterations = 50
        step_tolerance = 1e-10
        "#,
    )?;
    // First the background alone (linear in it: Gauss-Newton, here run by argmin's
    // executor, is exact), then everything with the configured solver. From this start
    // plain Gauss-Newton on all three diverges; Levenberg–Marquardt does not.
    let scheme: Scheme = toml::from_str(
        r#"
        name = "background-then-all"
        [[stages]]
        name = "background"
        free = ["background"]
        solver = { kind = "argmin_gauss_newton", step_tolerance = 1e-10 }
        [[stages]]
        name = "all"
        free = ["all"]
        "#,
    )?;
    let x0 = [1.0, 1.5, 0.0];
    let out = scheme.run(&mut lin, &x0, solver.as_ref())?;

    println!("scheme `{}` on {SAMPLES} samples, σ = {SIGMA}", out.scheme);
    for (name, s) in &out.stages {
        println!(
            "  stage {name:<11} {:<27} free {:?}: {}; {} iterations, {} passes, rms {:.5}",
            s.solver, s.free, s.termination, s.iterations, s.passes, s.rms
        );
    }
    let (_, last) = out.stages.last().expect("at least one stage");
    let d = last
        .diagnostics
        .as_ref()
        .expect("diagnostics of the last stage");
    println!("\n  parameter        estimate        truth     formal σ   (est−truth)/σ");
    for (i, p) in problem.params.iter().enumerate() {
        let k = d
            .parameters
            .iter()
            .position(|n| *n == p.name)
            .expect("free parameter");
        println!(
            "  {:<10} {:>14.8} {:>12.6} {:>12.3e} {:>10.2}",
            p.name,
            out.x[i],
            TRUTH[i],
            d.std_dev[k],
            (out.x[i] - TRUTH[i]) / d.std_dev[k]
        );
    }
    println!(
        "\n  σ0 = {:.5} (noise {SIGMA}); scaled condition number {:.3e}",
        d.variance_factor.sqrt(),
        d.scaled_condition_number
    );
    for c in &d.top_correlations {
        println!(
            "  correlation {:>9} ~ {:<9} {:+.4}",
            c.a, c.b, c.correlation
        );
    }
    if let Some(f) = out.failure() {
        return Err(format!("stage {} failed: {:?}", f.0, f.1.termination).into());
    }
    Ok(())
}
