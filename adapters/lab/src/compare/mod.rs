//! `navcal compare`: joint versus stepwise, with numbers (docs/spec.md §4 "Joint solve", §7; the
//! paper's table 1 and section 2.1.3). One config names a matrix of combinations — scheme
//! (joint, stepwise, stepwise with alternation rounds, internal- or external-only), internal
//! model (strict, polynomial of any degree, pinhole) and solver (Gauss-Newton, LM, the argmin
//! drivers) — and a number of Monte Carlo runs. Run `k` simulates the scenario with seed
//! `scenario.seed + k` (the catalog is the same for every run) and calibrates every
//! combination on those same observations from the ground (table 2 "initial") values, with
//! the paper's unit weights.
//!
//! Per combination the report gives: how many runs succeeded and converged, iterations, the
//! scaled condition number of every stage's normal matrix both where the stage started and
//! where it ended (the two differ: the joint problem's conditioning depends on the estimated
//! distortion), the correlations of table 1's pairs and the largest correlations by name,
//! formal standard deviations beside the actual Monte Carlo scatter, external-angle errors
//! against the truth, focal-plane map and check-star errors (docs/spec.md §6) and run time. A
//! combination whose solve fails (a singular normal matrix, a diverged iterate) is a row that
//! says so and why, with what its end point would give where it moved; it never aborts the
//! comparison. A stage can list parameter names instead of groups, which is how a
//! combination holds some parameters (`fix`) at their start values.

use std::collections::BTreeSet;
use std::path::Path;

use navcal_estimator::{Parameter, Scheme};
use navcal_models::camera::CameraModel;
use navcal_models::problems::CalibrationProblem;
use serde::{Deserialize, Serialize};

use crate::plots::PlotError;
use navcal_pipeline::{solver_by_name, starting_camera, ModelChoice};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::SimError;

mod markdown;
mod results;
mod run;

pub use markdown::*;
pub use results::*;
pub use run::*;

/// Errors of a comparison (a failing combination is not one: it is a row of the report).
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("compare config {path}: {message}")]
    Config { path: String, message: String },
    #[error("simulation of Monte Carlo run {run} (seed {seed}) failed")]
    Simulation {
        run: usize,
        seed: u64,
        #[source]
        source: SimError,
    },
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("cannot write `{path}`: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
}

/// The `compare` config file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompareConfig {
    #[serde(default)]
    pub name: String,
    /// Monte Carlo runs; run `k` uses scenario seed `scenario.seed + k`.
    #[serde(default = "default_runs")]
    pub runs: usize,
    /// The simulated setup. Without a `[scenario]` table: the paper's setup with 300
    /// images (a `[scenario]` table takes the paper's 1000 unless it sets `images`).
    #[serde(default = "default_scenario")]
    pub scenario: Scenario,
    /// Parameter pairs whose correlation gets a column (table 1's pairs by default).
    #[serde(default = "default_pairs")]
    pub pairs: Vec<[String; 2]>,
    /// Parameters whose formal σ is set beside their Monte Carlo scatter (those present).
    #[serde(default = "default_scatter")]
    pub scatter: Vec<String>,
    /// Label of the combination whose correlation matrix is drawn; default the first
    /// joint strict one.
    #[serde(default)]
    pub heatmap: Option<String>,
    /// Entries of the matrix; each expands to every scheme × model × solver it lists.
    pub matrix: Vec<MatrixEntry>,
}

/// One block of the matrix.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatrixEntry {
    /// `joint`, `stepwise`, `stepwise-xN` (N alternation rounds), `internal-only`,
    /// `external-only`.
    pub schemes: Vec<String>,
    /// `strict`, `pinhole`, `polynomial-N` (total degree N, 1..=5).
    pub models: Vec<String>,
    /// `gauss-newton`, `lm`, `argmin-gauss-newton`, `argmin-lm`.
    pub solvers: Vec<String>,
    /// Parameters held at their start value in every stage (e.g. the strict model's
    /// detector rotations). Applies to the models that have them; a name no listed model
    /// has is an error.
    #[serde(default)]
    pub fix: Vec<String>,
    /// Parameters outside the `internal` group freed in every stage that frees the internal
    /// model (the strict model's `scale`, which `internal` leaves out because it is a gauge
    /// of `f`, `k1`, `p1`, `p2`). Same rules as `fix`.
    #[serde(default)]
    pub free: Vec<String>,
    /// Short name of this entry's parameter set, appended to its labels (default: the
    /// lists of fixed and freed parameters).
    #[serde(default)]
    pub tag: Option<String>,
}

fn default_runs() -> usize {
    3
}

fn default_scenario() -> Scenario {
    Scenario {
        images: 300,
        ..Scenario::paper()
    }
}

fn default_pairs() -> Vec<[String; 2]> {
    [
        ["pitch", "x0"],
        ["roll", "y0"],
        ["f", "k1"],
        ["yaw", "kappa"],
        ["pitch", "ax0"],
        ["roll", "ay0"],
    ]
    .iter()
    .map(|[a, b]| [a.to_string(), b.to_string()])
    .collect()
}

fn default_scatter() -> Vec<String> {
    ["pitch", "roll", "yaw", "x0", "f", "ax0"]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// One combination of the matrix, resolved.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Combination {
    pub label: String,
    pub scheme: String,
    pub model: ModelChoice,
    pub model_name: String,
    pub solver: String,
    pub fixed: Vec<String>,
    #[serde(default)]
    pub freed: Vec<String>,
}

impl Combination {
    fn base_scheme(&self) -> Scheme {
        scheme_by_name(&self.scheme).expect("validated at parse")
    }

    /// The scheme with every stage's groups expanded to parameter names, minus the fixed
    /// ones, plus the freed ones where the stage frees the internal model (a stage can list
    /// names instead of groups).
    pub fn scheme(&self, params: &[Parameter]) -> Result<Scheme, String> {
        navcal_models::schemes::with_fixed_and_freed(
            self.base_scheme(),
            params,
            &self.fixed,
            &self.freed,
        )
    }
}

/// A scheme by the names of the config.
pub fn scheme_by_name(name: &str) -> Result<Scheme, String> {
    navcal_models::schemes::by_name(name).map_err(|e| {
        if name.starts_with("stepwise-x") {
            format!("scheme `{name}`: alternation rounds must be a whole number >= 1")
        } else {
            e.to_string()
        }
    })
}

/// A model by the names of the config (`NAME`, or `NAME-N` for kinds with a degree).
pub fn model_by_name(name: &str) -> Result<ModelChoice, String> {
    ModelChoice::parse(name).map_err(|e| format!("model `{name}`: {e}"))
}

/// Parameter names a model's calibration problem has: those of the model started from the
/// scenario's ground camera, as a run starts it.
fn model_parameter_names(
    model: ModelChoice,
    ground: &dyn CameraModel,
) -> Result<Vec<String>, String> {
    let cam = starting_camera(ground, model).map_err(|e| format!("model `{model}`: {e}"))?;
    Ok(CalibrationProblem::new(cam.as_ref(), 1.0)
        .parameters_owned()
        .into_iter()
        .map(|p| p.name)
        .collect())
}

impl CompareConfig {
    pub fn parse(text: &str, origin: &str) -> Result<Self, CompareError> {
        let err = |message: String| CompareError::Config {
            path: origin.into(),
            message,
        };
        let cfg: CompareConfig =
            toml::from_str(text).map_err(|e| err(navcal_io::toml_error::one_line(&e, text)))?;
        cfg.scenario.validate().map_err(|e| err(e.to_string()))?;
        if cfg.runs == 0 {
            return Err(err("`runs` must be >= 1".into()));
        }
        cfg.combinations().map_err(err)?;
        Ok(cfg)
    }

    pub fn read(path: &Path) -> Result<Self, CompareError> {
        let text = std::fs::read_to_string(path).map_err(|e| CompareError::Config {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Every combination of the matrix, in file order; labels are unique.
    pub fn combinations(&self) -> Result<Vec<Combination>, String> {
        if self.matrix.is_empty() {
            return Err("`matrix` lists no combination".into());
        }
        let ground = self.scenario.ground_camera().model();
        let mut out: Vec<Combination> = Vec::new();
        let mut seen = BTreeSet::new();
        for (i, e) in self.matrix.iter().enumerate() {
            let at = |m: String| format!("matrix entry {}: {m}", i + 1);
            if e.schemes.is_empty() || e.models.is_empty() || e.solvers.is_empty() {
                return Err(at(
                    "`schemes`, `models` and `solvers` must each list at least one name".into(),
                ));
            }
            for s in &e.schemes {
                scheme_by_name(s).map_err(at)?;
            }
            for s in &e.solvers {
                solver_by_name(s).map_err(|x| at(x.to_string()))?;
            }
            let models: Vec<(String, ModelChoice)> = e
                .models
                .iter()
                .map(|m| model_by_name(m).map(|c| (m.clone(), c)))
                .collect::<Result<_, _>>()
                .map_err(at)?;
            let names: Vec<Vec<String>> = models
                .iter()
                .map(|(_, c)| model_parameter_names(*c, ground.as_ref()))
                .collect::<Result<_, _>>()
                .map_err(at)?;
            for (key, list) in [("fix", &e.fix), ("free", &e.free)] {
                for f in list {
                    if !names.iter().any(|n| n.contains(f)) {
                        return Err(at(format!(
                            "`{key}` names `{f}`, which none of the models {:?} has",
                            e.models
                        )));
                    }
                }
            }
            if let Some(f) = e.fix.iter().find(|f| e.free.contains(f)) {
                return Err(at(format!("`{f}` is both fixed and freed")));
            }
            for scheme in &e.schemes {
                for ((mname, model), pnames) in models.iter().zip(&names) {
                    for solver in &e.solvers {
                        let present = |list: &[String]| -> Vec<String> {
                            list.iter()
                                .filter(|f| pnames.contains(f))
                                .cloned()
                                .collect()
                        };
                        let (fixed, freed) = (present(&e.fix), present(&e.free));
                        let mut label = format!("{scheme} · {mname} · {solver}");
                        match &e.tag {
                            Some(t) => label.push_str(&format!(" · {t}")),
                            None => {
                                if !fixed.is_empty() {
                                    label.push_str(&format!(" · fixed {}", fixed.join(",")));
                                }
                                if !freed.is_empty() {
                                    label.push_str(&format!(" · freed {}", freed.join(",")));
                                }
                            }
                        }
                        if !seen.insert(label.clone()) {
                            return Err(at(format!("combination `{label}` is listed twice")));
                        }
                        out.push(Combination {
                            label,
                            scheme: scheme.clone(),
                            model: *model,
                            model_name: mname.clone(),
                            solver: solver.clone(),
                            fixed,
                            freed,
                        });
                    }
                }
            }
        }
        if let Some(h) = &self.heatmap {
            if !out.iter().any(|c| &c.label == h) {
                return Err(format!("`heatmap` names `{h}`, which is not a combination"));
            }
        }
        Ok(out)
    }
}
