//! `navcal compare`: joint versus stepwise, with numbers (SPEC §4 "Joint solve", §7; the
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
//! against the truth, focal-plane map and check-star errors (SPEC §6) and run time. A
//! combination whose solve fails (a singular normal matrix, a diverged iterate) is a row that
//! says so and why, with what its end point would give where it moved; it never aborts the
//! comparison. A stage can list parameter names instead of groups, which is how a
//! combination holds some parameters (`fix`) at their start values.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use navcal_estimator::{
    Correlation, Diagnostics, Mask, Parameter, Scheme, SchemeSummary, SliceSource, Stage,
    Termination,
};
use navcal_models::camera::CameraModel;
use navcal_models::frames::Mounting;
use navcal_models::problems::{CalibrationLinearization, CalibrationProblem};
use navcal_models::Observation;
use serde::{Deserialize, Serialize};

use crate::catalog::Catalog;
use crate::evaluate::{CheckStats, MapStats, ARCSEC_PER_RAD};
use crate::experiment::Judge;
use crate::pipeline::{solver_by_name, starting_camera, CalibrationRun, ModelChoice};
use crate::plots::{plot_bars, plot_matrix_heatmap, PlotError};
use crate::scenario::Scenario;
use crate::simulate::{simulate, SimError};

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
        let base = self.base_scheme();
        if self.fixed.is_empty() && self.freed.is_empty() {
            return Ok(base);
        }
        let mut stages = Vec::new();
        for st in &base.stages {
            let mut selectors = st.free.clone();
            if st.free.iter().any(|g| g == "internal" || g == "all") {
                selectors.extend(self.freed.iter().cloned());
            }
            let mask = Mask::from_selectors(params, &selectors).map_err(|e| e.to_string())?;
            let free: Vec<String> = mask
                .free_indices()
                .into_iter()
                .map(|i| params[i].name.clone())
                .filter(|n| !self.fixed.contains(n))
                .collect();
            if free.is_empty() {
                return Err(format!("stage `{}` has no free parameter left", st.name));
            }
            stages.push(Stage {
                name: st.name.clone(),
                free,
                solver: None,
            });
        }
        let mut name = base.name.clone();
        if !self.fixed.is_empty() {
            name.push_str(&format!(" (fixed: {})", self.fixed.join(", ")));
        }
        if !self.freed.is_empty() {
            name.push_str(&format!(" (also free: {})", self.freed.join(", ")));
        }
        Ok(Scheme {
            name,
            stages,
            rounds: base.rounds,
        })
    }
}

/// A scheme by the names of the config.
pub fn scheme_by_name(name: &str) -> Result<Scheme, String> {
    if let Some(n) = name.strip_prefix("stepwise-x") {
        return match n.parse::<usize>() {
            Ok(r) if r >= 1 => Ok(navcal_models::schemes::stepwise(r)),
            _ => Err(format!(
                "scheme `{name}`: alternation rounds must be a whole number >= 1"
            )),
        };
    }
    navcal_models::schemes::by_name(name).map_err(|_| {
        format!(
            "unknown scheme `{name}` (joint, stepwise, stepwise-xN, internal-only, external-only)"
        )
    })
}

/// A model by the names of the config.
pub fn model_by_name(name: &str) -> Result<ModelChoice, String> {
    match name {
        "strict" => Ok(ModelChoice::Strict),
        "pinhole" => Ok(ModelChoice::Pinhole),
        _ => match name.strip_prefix("polynomial-").map(str::parse::<u32>) {
            Some(Ok(d)) if (1..=5).contains(&d) => Ok(ModelChoice::Polynomial { degree: d }),
            Some(_) => Err(format!("model `{name}`: polynomial degree must be 1..=5")),
            None => Err(format!(
                "unknown model `{name}` (strict, pinhole, polynomial-N)"
            )),
        },
    }
}

/// Parameter names a model's calibration problem has.
fn model_parameter_names(model: ModelChoice, detector: navcal_models::Detector) -> Vec<String> {
    let cam: Box<dyn CameraModel> = match model {
        ModelChoice::Strict => Box::new(navcal_models::StrictCamera::new(detector, 1.0, 0.0, 0.0)),
        ModelChoice::Pinhole => Box::new(navcal_models::Pinhole::new(detector, 1.0, 0.0, 0.0)),
        ModelChoice::Polynomial { degree } => {
            let n = navcal_models::camera::polynomial::n_terms(degree);
            let mut v: Vec<String> = (0..n).map(|k| format!("ax{k}")).collect();
            v.extend((0..n).map(|k| format!("ay{k}")));
            return ["pitch", "roll", "yaw"]
                .iter()
                .map(|s| s.to_string())
                .chain(v)
                .collect();
        }
    };
    CalibrationProblem::new(cam.as_ref(), 1.0)
        .parameters_owned()
        .into_iter()
        .map(|p| p.name)
        .collect()
}

impl CompareConfig {
    pub fn parse(text: &str, origin: &str) -> Result<Self, CompareError> {
        let err = |message: String| CompareError::Config {
            path: origin.into(),
            message,
        };
        let cfg: CompareConfig = toml::from_str(text).map_err(|e| err(e.to_string()))?;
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
        let detector = self.scenario.camera.detector;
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
                .map(|(_, c)| model_parameter_names(*c, detector))
                .collect();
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

/// Serde for report numbers that may be non-finite (a singular stage's κ = ∞, a statistic
/// of no runs = NaN): JSON has no such numbers, so they are written as the strings `"inf"`,
/// `"-inf"`, `"NaN"` and read back exactly; finite values stay JSON numbers.
pub mod real {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Num(f64),
        Text(String),
    }

    fn to_repr(v: f64) -> Repr {
        if v.is_finite() {
            Repr::Num(v)
        } else if v.is_nan() {
            Repr::Text("NaN".into())
        } else if v > 0.0 {
            Repr::Text("inf".into())
        } else {
            Repr::Text("-inf".into())
        }
    }

    fn from_repr(r: Repr) -> Result<f64, String> {
        match r {
            Repr::Num(v) => Ok(v),
            Repr::Text(t) => match t.as_str() {
                "NaN" => Ok(f64::NAN),
                "inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                other => Err(format!("`{other}` is not a number")),
            },
        }
    }

    /// Values made of f64s that this module can write and read.
    pub trait Reals: Sized {
        fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error>;
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
    }

    impl Reals for f64 {
        fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            to_repr(*self).serialize(s)
        }
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            from_repr(Repr::deserialize(d)?).map_err(D::Error::custom)
        }
    }

    impl Reals for Vec<f64> {
        fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            self.iter()
                .map(|v| to_repr(*v))
                .collect::<Vec<_>>()
                .serialize(s)
        }
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            Vec::<Repr>::deserialize(d)?
                .into_iter()
                .map(|r| from_repr(r).map_err(D::Error::custom))
                .collect()
        }
    }

    impl<const N: usize> Reals for [f64; N] {
        fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            self.to_vec().write(s)
        }
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let v = Vec::<f64>::read(d)?;
            let n = v.len();
            v.try_into()
                .map_err(|_| D::Error::custom(format!("expected {N} numbers, got {n}")))
        }
    }

    struct Ser<'a, T>(&'a T);
    impl<T: Reals> Serialize for Ser<'_, T> {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            self.0.write(s)
        }
    }
    struct De<T>(T);
    impl<'de, T: Reals> Deserialize<'de> for De<T> {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            T::read(d).map(De)
        }
    }

    impl<T: Reals> Reals for Option<T> {
        fn write<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            self.as_ref().map(Ser).serialize(s)
        }
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            Ok(Option::<De<T>>::deserialize(d)?.map(|v| v.0))
        }
    }

    pub fn serialize<T: Reals, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        v.write(s)
    }

    pub fn deserialize<'de, T: Reals, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        T::read(d)
    }
}

/// One stage of one run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageRecord {
    pub name: String,
    /// Termination as text (`converged (...)`, `stopped at the iteration cap`, `failed: ...`).
    pub termination: String,
    pub converged: bool,
    pub failed: bool,
    pub iterations: usize,
    /// λmax/λmin of the Jacobi-scaled normal matrix at the end of the stage.
    #[serde(with = "real")]
    pub scaled_condition: f64,
    /// The largest correlations of the stage (at most 10).
    pub top_correlations: Vec<Correlation>,
    /// Correlations of the configured pairs that this stage freed together.
    pub pairs: Vec<Correlation>,
    /// The same three at the point the stage started from (the ground values for the
    /// first stage): what the solver's first step sees.
    #[serde(with = "real")]
    pub start_scaled_condition: f64,
    pub start_top_correlations: Vec<Correlation>,
    pub start_pairs: Vec<Correlation>,
}

/// A parameter's estimate and formal σ in one run (internal units; angles rad).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrackedValue {
    pub name: String,
    /// Unit of `value` and `formal_sd` (the problem's internal unit).
    pub unit: String,
    #[serde(with = "real")]
    pub value: f64,
    /// Formal σ from the last stage that freed it (`None` when never free).
    #[serde(with = "real")]
    pub formal_sd: Option<f64>,
}

/// Outcome of one combination on one Monte Carlo run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRecord {
    pub run: usize,
    pub seed: u64,
    /// `None` when the run produced a calibration; else why not.
    pub failure: Option<String>,
    pub stages: Vec<StageRecord>,
    pub tracked: Vec<TrackedValue>,
    /// Estimated minus true pitch, roll, yaw, arcsec.
    #[serde(with = "real")]
    pub external_error_arcsec: Option<[f64; 3]>,
    /// The mounting error as one small rotation in the camera frame, arcsec: its tilt
    /// (|component across the boresight|, which moves the field) and its twist (component
    /// about the boresight, which the narrow field barely sees).
    #[serde(with = "real")]
    pub mounting_tilt_twist_arcsec: Option<[f64; 2]>,
    /// The numbers above and below come from where a failed solve stopped.
    pub from_failed_endpoint: bool,
    pub map: Option<MapStats>,
    pub check: Option<CheckStats>,
    /// Calibration (solve) wall time.
    #[serde(with = "real")]
    pub seconds: f64,
}

impl RunRecord {
    pub fn converged(&self) -> bool {
        self.failure.is_none() && self.stages.iter().all(|s| s.converged)
    }

    /// Largest scaled condition number over the stages (at their ends).
    pub fn max_scaled_condition(&self) -> f64 {
        max_nan(self.stages.iter().map(|s| s.scaled_condition))
    }
}

/// Formal σ against Monte Carlo scatter of one parameter of one combination.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Scatter {
    pub name: String,
    /// Unit of the three numbers below (`arcsec` for the external angles).
    pub unit: String,
    /// Mean over the runs of the formal σ.
    #[serde(with = "real")]
    pub formal_sd: f64,
    /// Sample standard deviation of the estimates over the runs.
    #[serde(with = "real")]
    pub monte_carlo_sd: f64,
    /// Mean estimate minus the truth, where the truth is a parameter of the true model.
    #[serde(with = "real")]
    pub mean_error: Option<f64>,
}

/// A combination with its runs and their summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CombinationResult {
    pub combination: Combination,
    pub runs: Vec<RunRecord>,
    pub succeeded: usize,
    pub converged: usize,
    pub stages: Vec<StageSummary>,
    /// Median over runs of the largest stage condition number at the stages' ends.
    #[serde(with = "real")]
    pub max_scaled_condition: f64,
    /// The same at the stages' starting points.
    #[serde(with = "real")]
    pub max_start_scaled_condition: f64,
    /// Configured pairs some stage freed together: mean correlations over runs.
    pub pairs: Vec<PairSummary>,
    /// Largest correlations of the worst-conditioned stage (at its end), with its name.
    pub top_correlations: (String, Vec<Correlation>),
    /// Largest correlations of the worst-conditioned stage at its starting point.
    pub start_top_correlations: (String, Vec<Correlation>),
    pub scatter: Vec<Scatter>,
    /// Mean over runs of (estimate − truth), arcsec.
    #[serde(with = "real")]
    pub external_error_arcsec: Option<[f64; 3]>,
    /// Mean tilt and mean twist of the mounting error, arcsec.
    #[serde(with = "real")]
    pub mounting_tilt_twist_arcsec: Option<[f64; 2]>,
    #[serde(with = "real")]
    pub map_rms_arcsec: f64,
    #[serde(with = "real")]
    pub map_max_arcsec: f64,
    #[serde(with = "real")]
    pub check_mean_arcsec: f64,
    #[serde(with = "real")]
    pub seconds: f64,
    /// The first failure's reason, if any run failed.
    pub failure: Option<String>,
    /// What the failed runs' end points would give if used anyway (when they moved).
    pub endpoint: Option<Endpoint>,
}

/// Means over the failed runs whose solve stopped somewhere other than its start.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Endpoint {
    pub runs: usize,
    #[serde(with = "real")]
    pub external_error_arcsec: [f64; 3],
    #[serde(with = "real")]
    pub mounting_tilt_twist_arcsec: [f64; 2],
    #[serde(with = "real")]
    pub map_rms_arcsec: f64,
    #[serde(with = "real")]
    pub map_max_arcsec: f64,
    #[serde(with = "real")]
    pub check_mean_arcsec: f64,
}

/// One stage of a combination, over the runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageSummary {
    pub name: String,
    /// Mean iterations.
    #[serde(with = "real")]
    pub iterations: f64,
    /// Median scaled condition number at the stage's end.
    #[serde(with = "real")]
    pub scaled_condition: f64,
    /// Median scaled condition number where the stage started.
    #[serde(with = "real")]
    pub start_scaled_condition: f64,
}

/// A configured pair of parameters freed together by a stage: mean correlations over runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairSummary {
    pub a: String,
    pub b: String,
    pub stage: String,
    /// At the stage's end.
    #[serde(with = "real")]
    pub correlation: f64,
    /// Where the stage started.
    #[serde(with = "real")]
    pub start_correlation: f64,
}

/// A correlation matrix to draw.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Heatmap {
    pub label: String,
    pub stage: String,
    pub names: Vec<String>,
    /// Correlation matrix (row-major) where the stage started (the ground values).
    #[serde(with = "real")]
    pub start: Option<Vec<f64>>,
    /// Correlation matrix at the stage's end.
    #[serde(with = "real")]
    pub end: Vec<f64>,
}

/// Everything `compare` computed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CompareReport {
    pub name: String,
    pub scenario: Scenario,
    pub runs: usize,
    pub seeds: Vec<u64>,
    /// Calibration rows per run.
    pub rows_per_run: Vec<usize>,
    pub results: Vec<CombinationResult>,
    pub heatmap: Option<Heatmap>,
    #[serde(with = "real")]
    pub seconds: f64,
}

impl CompareReport {
    pub fn result(&self, label: &str) -> Option<&CombinationResult> {
        self.results.iter().find(|r| r.combination.label == label)
    }
}

/// Outcome of one solve of one combination, with the diagnostics even when it failed.
struct Solved {
    summary: Option<SchemeSummary>,
    run: Option<CalibrationRun>,
    /// Where a failed solve stopped, when its failing stage moved at all: not a
    /// calibration, but what using it anyway would give.
    endpoint: Option<CalibrationRun>,
    /// Diagnostics of each stage's normal matrix at the point the stage started from.
    start_diagnostics: Vec<Option<Diagnostics>>,
    error: Option<String>,
    params: Vec<Parameter>,
    seconds: f64,
}

impl Solved {
    fn panicked(payload: &(dyn std::any::Any + Send)) -> Self {
        let msg = payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "unknown panic".into());
        Solved {
            summary: None,
            run: None,
            endpoint: None,
            start_diagnostics: vec![],
            error: Some(format!("internal error (a bug): {msg}")),
            params: vec![],
            seconds: f64::NAN,
        }
    }
}

fn solve_combination(
    comb: &Combination,
    obs: &[Observation],
    mounting0: &Mounting,
    ground: &dyn CameraModel,
) -> Solved {
    let t0 = Instant::now();
    let camera0 = match starting_camera(ground, comb.model) {
        Ok(c) => c,
        Err(e) => {
            return Solved {
                summary: None,
                run: None,
                endpoint: None,
                start_diagnostics: vec![],
                error: Some(format!("start: {e}")),
                params: vec![],
                seconds: t0.elapsed().as_secs_f64(),
            }
        }
    };
    // The paper's unit weights (SPEC §4): this comparison is about the paper's estimator.
    let problem = CalibrationProblem::new(camera0.as_ref(), 1.0);
    let params = problem.parameters_owned();
    let scheme = match comb.scheme(&params) {
        Ok(s) => s,
        Err(e) => {
            return Solved {
                summary: None,
                run: None,
                endpoint: None,
                start_diagnostics: vec![],
                error: Some(e),
                params,
                seconds: t0.elapsed().as_secs_f64(),
            }
        }
    };
    let solver = solver_by_name(&comb.solver).expect("validated at parse");
    let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(obs));
    let x0 = CalibrationProblem::start(mounting0, camera0.as_ref());
    let outcome = scheme.run(&mut lin, &x0, solver.as_ref());
    let seconds = t0.elapsed().as_secs_f64();
    match outcome {
        Err(e) => Solved {
            summary: None,
            run: None,
            endpoint: None,
            start_diagnostics: vec![],
            error: Some(error_chain(&e)),
            params,
            seconds,
        },
        Ok(summary) => {
            let start_diagnostics = start_diagnostics(&mut lin, &params, &x0, &summary);
            let as_run = |summary: &SchemeSummary| -> Result<CalibrationRun, String> {
                let mounting = Mounting::from_array(&summary.x[..3]);
                let mut internal = camera0.clone_box();
                internal
                    .set_values(&summary.x[3..])
                    .map_err(|e| format!("the solution is not a valid camera: {e}"))?;
                Ok(CalibrationRun {
                    mounting,
                    internal,
                    summary: summary.clone(),
                })
            };
            if let Some((stage, s)) = summary.failure() {
                let reason = match &s.termination {
                    Termination::Failed { reason } => reason.clone(),
                    other => other.to_string(),
                };
                let endpoint = if s.iterations > 0 {
                    as_run(&summary).ok()
                } else {
                    None
                };
                return Solved {
                    error: Some(format!("stage {stage} failed: {reason}")),
                    summary: Some(summary),
                    run: None,
                    endpoint,
                    start_diagnostics,
                    params,
                    seconds,
                };
            }
            match as_run(&summary) {
                Ok(run) => Solved {
                    run: Some(run),
                    summary: Some(summary),
                    endpoint: None,
                    start_diagnostics,
                    error: None,
                    params,
                    seconds,
                },
                Err(e) => Solved {
                    summary: Some(summary),
                    run: None,
                    endpoint: None,
                    start_diagnostics,
                    error: Some(e),
                    params,
                    seconds,
                },
            }
        }
    }
}

/// Diagnostics of every stage at its starting point (the start vector, then the previous
/// stage's result): where the solver takes its first step. One extra pass per stage.
fn start_diagnostics(
    lin: &mut dyn navcal_estimator::Linearization,
    params: &[Parameter],
    x0: &[f64],
    summary: &SchemeSummary,
) -> Vec<Option<Diagnostics>> {
    let mut x = x0.to_vec();
    let mut out = Vec::new();
    for (_, s) in &summary.stages {
        let free: Vec<usize> = s
            .free
            .iter()
            .filter_map(|n| params.iter().position(|p| &p.name == n))
            .collect();
        let fp: Vec<Parameter> = free.iter().map(|&i| params[i].clone()).collect();
        out.push(
            lin.normals(&x, &free)
                .ok()
                .map(|n| Diagnostics::from_normals(&n, &fp, None)),
        );
        x = s.x.clone();
    }
    out
}

/// Tilt and twist of the rotation `M_est M_trueᵀ` (camera frame), arcsec.
pub fn tilt_twist_arcsec(est: &Mounting, truth: &Mounting) -> [f64; 2] {
    let r = est.matrix() * truth.matrix().transpose();
    let v = nalgebra::Rotation3::from_matrix_unchecked(r).scaled_axis() * ARCSEC_PER_RAD;
    [(v.x * v.x + v.y * v.y).sqrt(), v.z]
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

fn stage_record(
    name: &str,
    s: &navcal_estimator::SolveSummary,
    start: Option<&Diagnostics>,
    pairs: &[[String; 2]],
) -> StageRecord {
    let d = s.diagnostics.as_ref();
    StageRecord {
        name: name.into(),
        termination: s.termination.to_string(),
        converged: s.termination.is_converged(),
        failed: s.termination.is_failed(),
        iterations: s.iterations,
        scaled_condition: d.map(|d| d.scaled_condition_number).unwrap_or(f64::NAN),
        top_correlations: d.map(|d| d.top_correlations.clone()).unwrap_or_default(),
        pairs: d.map(|d| pair_correlations(d, pairs)).unwrap_or_default(),
        start_scaled_condition: start.map(|d| d.scaled_condition_number).unwrap_or(f64::NAN),
        start_top_correlations: start
            .map(|d| d.top_correlations.clone())
            .unwrap_or_default(),
        start_pairs: start
            .map(|d| pair_correlations(d, pairs))
            .unwrap_or_default(),
    }
}

fn pair_correlations(d: &Diagnostics, pairs: &[[String; 2]]) -> Vec<Correlation> {
    pairs
        .iter()
        .filter_map(|[a, b]| {
            d.correlation_of(a, b)
                .filter(|c| c.is_finite())
                .map(|c| Correlation {
                    a: a.clone(),
                    b: b.clone(),
                    correlation: c,
                })
        })
        .collect()
}

/// Estimates and formal σ of the tracked parameters: σ from the last stage that freed each.
fn tracked_values(
    summary: &SchemeSummary,
    params: &[Parameter],
    names: &[String],
) -> Vec<TrackedValue> {
    names
        .iter()
        .filter_map(|name| {
            let i = params.iter().position(|p| &p.name == name)?;
            let formal_sd = summary
                .stages
                .iter()
                .rev()
                .find_map(|(_, s)| s.diagnostics.as_ref().and_then(|d| d.std_dev_of(name)));
            Some(TrackedValue {
                name: name.clone(),
                unit: params[i].unit.clone(),
                value: summary.x[i],
                formal_sd,
            })
        })
        .collect()
}

/// Truth of a tracked parameter, when it is a parameter of the true model.
fn truth_of(name: &str, sim_truth: &[(String, f64)]) -> Option<f64> {
    sim_truth.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
}

/// Largest value, NaN only when every value is NaN (or there is none).
fn max_nan(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter()
        .fold(f64::NAN, |a, b| if a.is_nan() || b > a { b } else { a })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| !x.is_nan());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v
        .into_iter()
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

fn sample_sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v.iter().copied());
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Run the comparison. `progress` hears what is being done.
pub fn run_compare(
    cfg: &CompareConfig,
    catalog: &dyn Catalog,
    progress: &dyn Fn(&str),
) -> Result<CompareReport, CompareError> {
    let t0 = Instant::now();
    let combos = cfg.combinations().map_err(|message| CompareError::Config {
        path: cfg.name.clone(),
        message,
    })?;
    let mut records: Vec<Vec<RunRecord>> = vec![Vec::new(); combos.len()];
    let mut seeds = Vec::new();
    let mut rows = Vec::new();
    let mut heatmap: Option<Heatmap> = None;
    // The true parameters (the same in every run: only the noise seed changes).
    let mut last_truth: Vec<(String, f64)> = Vec::new();
    let heat_label = cfg.heatmap.clone().or_else(|| {
        combos
            .iter()
            .find(|c| c.scheme == "joint" && c.model == ModelChoice::Strict)
            .map(|c| c.label.clone())
    });
    for run in 0..cfg.runs {
        let mut scenario = cfg.scenario;
        scenario.seed = cfg.scenario.seed.wrapping_add(run as u64);
        progress(&format!(
            "run {}/{}: simulating {} images (seed {})",
            run + 1,
            cfg.runs,
            scenario.images,
            scenario.seed
        ));
        let sim = simulate(&scenario, catalog).map_err(|source| CompareError::Simulation {
            run,
            seed: scenario.seed,
            source,
        })?;
        let obs = sim.calibration_observations();
        let check = sim.check_observations();
        seeds.push(scenario.seed);
        rows.push(obs.len());
        let truth_cam = sim.truth.true_camera.clone();
        let true_m = sim.truth.true_mounting();
        let ground = sim.truth.ground;
        let ground_model = ground.model();
        let judge = Judge {
            camera: &truth_cam,
            mounting: true_m,
            check: &check,
            ifov_rad: ground.ifov_rad(),
        };
        let true_params: Vec<(String, f64)> = CalibrationProblem::new(&truth_cam, 1.0)
            .parameters_owned()
            .into_iter()
            .map(|p| p.name)
            .zip(CalibrationProblem::start(&true_m, &truth_cam))
            .collect();
        for (ci, comb) in combos.iter().enumerate() {
            progress(&format!("run {}/{}: {}", run + 1, cfg.runs, comb.label));
            // A panic inside one combination (a bug) becomes that row's failure, so the
            // rest of the comparison still runs; the panic hook has already reported it.
            let solved = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                solve_combination(comb, &obs, &ground.mounting(), ground_model.as_ref())
            }))
            .unwrap_or_else(|payload| Solved::panicked(payload.as_ref()));
            let stages: Vec<StageRecord> = solved
                .summary
                .as_ref()
                .map(|s| {
                    s.stages
                        .iter()
                        .enumerate()
                        .map(|(k, (n, st))| {
                            let start = solved.start_diagnostics.get(k).and_then(|d| d.as_ref());
                            stage_record(n, st, start, &cfg.pairs)
                        })
                        .collect()
                })
                .unwrap_or_default();
            if run == 0 && heatmap.is_none() && heat_label.as_deref() == Some(&comb.label) {
                // The stage with the most free parameters (the joint one).
                heatmap = solved.summary.as_ref().and_then(|s| {
                    s.stages
                        .iter()
                        .enumerate()
                        .filter_map(|(k, (n, st))| st.diagnostics.as_ref().map(|d| (k, n, d)))
                        .max_by_key(|(_, _, d)| d.parameters.len())
                        .map(|(k, n, d)| Heatmap {
                            label: comb.label.clone(),
                            stage: n.clone(),
                            names: d.parameters.clone(),
                            start: solved
                                .start_diagnostics
                                .get(k)
                                .and_then(|d| d.as_ref())
                                .map(|d| d.correlation.clone()),
                            end: d.correlation.clone(),
                        })
                });
            }
            let tracked = solved
                .summary
                .as_ref()
                .map(|s| tracked_values(s, &solved.params, &cfg.scatter))
                .unwrap_or_default();
            let mut rec = RunRecord {
                run,
                seed: scenario.seed,
                failure: solved.error.clone(),
                stages,
                tracked,
                external_error_arcsec: None,
                mounting_tilt_twist_arcsec: None,
                from_failed_endpoint: solved.run.is_none() && solved.endpoint.is_some(),
                map: None,
                check: None,
                seconds: solved.seconds,
            };
            if let Some(r) = solved.run.as_ref().or(solved.endpoint.as_ref()) {
                let est = r.mounting.as_array();
                let tru = true_m.as_array();
                rec.external_error_arcsec =
                    Some([0, 1, 2].map(|k| (est[k] - tru[k]) * ARCSEC_PER_RAD));
                rec.mounting_tilt_twist_arcsec = Some(tilt_twist_arcsec(&r.mounting, &true_m));
                match judge.evaluate(r) {
                    Ok((map, check)) => {
                        rec.map = Some(map.stats);
                        rec.check = Some(check);
                    }
                    Err(e) if rec.failure.is_none() => {
                        rec.failure = Some(format!("evaluation failed: {e}"))
                    }
                    Err(_) => {}
                }
            }
            records[ci].push(rec);
        }
        last_truth = true_params;
    }
    let results = combos
        .iter()
        .zip(records.iter())
        .map(|(c, r)| summarise(c, r, &last_truth))
        .collect();
    Ok(CompareReport {
        name: cfg.name.clone(),
        scenario: cfg.scenario,
        runs: cfg.runs,
        seeds,
        rows_per_run: rows,
        results,
        heatmap,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn summarise(comb: &Combination, runs: &[RunRecord], truth: &[(String, f64)]) -> CombinationResult {
    let ok: Vec<&RunRecord> = runs.iter().filter(|r| r.failure.is_none()).collect();
    // Stage lists agree between runs unless a run stopped early; the first run that got
    // as far as a stage list is the reference.
    let reference = runs.iter().rev().max_by_key(|r| r.stages.len());
    let stage_k = |k: usize| runs.iter().filter_map(move |r| r.stages.get(k));
    let stages: Vec<StageSummary> = reference
        .map(|f| {
            f.stages
                .iter()
                .enumerate()
                .map(|(k, s)| StageSummary {
                    name: s.name.clone(),
                    iterations: mean(stage_k(k).map(|s| s.iterations as f64)),
                    scaled_condition: median(stage_k(k).map(|s| s.scaled_condition).collect()),
                    start_scaled_condition: median(
                        stage_k(k).map(|s| s.start_scaled_condition).collect(),
                    ),
                })
                .collect()
        })
        .unwrap_or_default();
    let mut pairs: Vec<PairSummary> = Vec::new();
    if let Some(f) = reference {
        for (k, st) in f.stages.iter().enumerate() {
            let names = st.pairs.iter().chain(&st.start_pairs).map(|p| (&p.a, &p.b));
            for (a, b) in names {
                if pairs.iter().any(|q| &q.a == a && &q.b == b) {
                    continue;
                }
                let find = |v: &[Correlation]| {
                    v.iter()
                        .find(|q| &q.a == a && &q.b == b)
                        .map(|q| q.correlation)
                };
                pairs.push(PairSummary {
                    a: a.clone(),
                    b: b.clone(),
                    stage: st.name.clone(),
                    correlation: mean(stage_k(k).filter_map(|s| find(&s.pairs))),
                    start_correlation: mean(stage_k(k).filter_map(|s| find(&s.start_pairs))),
                });
            }
        }
    }
    let worst = |key: fn(&StageRecord) -> f64| {
        reference.and_then(|f| {
            f.stages
                .iter()
                .filter(|s| !key(s).is_nan())
                .max_by(|a, b| key(a).total_cmp(&key(b)))
        })
    };
    let top = worst(|s| s.scaled_condition)
        .map(|s| (s.name.clone(), s.top_correlations.clone()))
        .unwrap_or_default();
    let start_top = worst(|s| s.start_scaled_condition)
        .map(|s| (s.name.clone(), s.start_top_correlations.clone()))
        .unwrap_or_default();
    let mut scatter = Vec::new();
    if let Some(f) = ok.first() {
        for tv in &f.tracked {
            let external = ["pitch", "roll", "yaw"].contains(&tv.name.as_str());
            let k = if external { ARCSEC_PER_RAD } else { 1.0 };
            let values: Vec<f64> = ok
                .iter()
                .filter_map(|r| r.tracked.iter().find(|t| t.name == tv.name))
                .map(|t| t.value * k)
                .collect();
            let formal = mean(
                ok.iter()
                    .filter_map(|r| r.tracked.iter().find(|t| t.name == tv.name))
                    .filter_map(|t| t.formal_sd)
                    .map(|s| s * k),
            );
            // The true model is strict: its parameters are the truth of a strict or
            // pinhole fit's parameters of the same name (x0, f...), not of a polynomial's.
            let has_truth = external || !matches!(comb.model, ModelChoice::Polynomial { .. });
            let mean_error = if has_truth {
                truth_of(&tv.name, truth).map(|t| mean(values.iter().copied()) - t * k)
            } else {
                None
            };
            scatter.push(Scatter {
                name: tv.name.clone(),
                unit: if external {
                    "arcsec".into()
                } else {
                    tv.unit.clone()
                },
                formal_sd: formal,
                monte_carlo_sd: sample_sd(&values),
                mean_error,
            });
        }
    }
    let ext = if ok.is_empty() {
        None
    } else {
        let e: Vec<[f64; 3]> = ok.iter().filter_map(|r| r.external_error_arcsec).collect();
        Some([0, 1, 2].map(|k| mean(e.iter().map(|v| v[k]))))
    };
    let tilt_twist = |set: &[&RunRecord]| {
        let e: Vec<[f64; 2]> = set
            .iter()
            .filter_map(|r| r.mounting_tilt_twist_arcsec)
            .collect();
        [0, 1].map(|k| mean(e.iter().map(|v| v[k])))
    };
    let ends: Vec<&RunRecord> = runs
        .iter()
        .filter(|r| r.from_failed_endpoint && r.map.is_some())
        .collect();
    let endpoint = (!ends.is_empty()).then(|| {
        let e: Vec<[f64; 3]> = ends
            .iter()
            .filter_map(|r| r.external_error_arcsec)
            .collect();
        Endpoint {
            runs: ends.len(),
            external_error_arcsec: [0, 1, 2].map(|k| mean(e.iter().map(|v| v[k]))),
            mounting_tilt_twist_arcsec: tilt_twist(&ends),
            map_rms_arcsec: mean(ends.iter().filter_map(|r| r.map).map(|m| m.rms_arcsec)),
            map_max_arcsec: mean(ends.iter().filter_map(|r| r.map).map(|m| m.max_arcsec)),
            check_mean_arcsec: mean(ends.iter().filter_map(|r| r.check).map(|c| c.mean_arcsec)),
        }
    });
    CombinationResult {
        combination: comb.clone(),
        succeeded: ok.len(),
        converged: runs.iter().filter(|r| r.converged()).count(),
        stages,
        max_scaled_condition: median(runs.iter().map(|r| r.max_scaled_condition()).collect()),
        max_start_scaled_condition: median(
            runs.iter()
                .map(|r| max_nan(r.stages.iter().map(|s| s.start_scaled_condition)))
                .collect(),
        ),
        pairs,
        top_correlations: top,
        start_top_correlations: start_top,
        scatter,
        external_error_arcsec: ext,
        mounting_tilt_twist_arcsec: (!ok.is_empty()).then(|| tilt_twist(&ok)),
        map_rms_arcsec: mean(ok.iter().filter_map(|r| r.map).map(|m| m.rms_arcsec)),
        map_max_arcsec: mean(ok.iter().filter_map(|r| r.map).map(|m| m.max_arcsec)),
        check_mean_arcsec: mean(ok.iter().filter_map(|r| r.check).map(|c| c.mean_arcsec)),
        seconds: mean(runs.iter().map(|r| r.seconds).filter(|s| s.is_finite())),
        failure: runs.iter().find_map(|r| r.failure.clone()),
        endpoint,
        runs: runs.to_vec(),
    }
}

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
    use std::fmt::Write as _;
    let mut md = String::new();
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
    let _ = writeln!(
        md,
        "| combination | ok | conv. | iterations | κ at start | κ at end | Δpitch \" | Δroll \" | Δyaw \" | tilt \" | twist \" | map RMS \" | map max \" | check mean \" | solve s | note |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in &report.results {
        // Alternation rounds (`external#2`) are listed after their stage: `external 4/2/2`.
        let per_stage = |f: &dyn Fn(&StageSummary) -> String| {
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
        };
        let its = per_stage(&|s| format!("{:.0}", s.iterations));
        let conds = per_stage(&|s| fmt_condition(s.scaled_condition));
        let start_conds = per_stage(&|s| fmt_condition(s.start_scaled_condition));
        // A row with no calibration shows, in parentheses, what its failed end point gives.
        let (ext, tt, rms, max, check, paren) = match (&r.external_error_arcsec, &r.endpoint) {
            (Some(e), _) => (
                *e,
                r.mounting_tilt_twist_arcsec.unwrap_or([f64::NAN; 2]),
                r.map_rms_arcsec,
                r.map_max_arcsec,
                r.check_mean_arcsec,
                false,
            ),
            (None, Some(p)) => (
                p.external_error_arcsec,
                p.mounting_tilt_twist_arcsec,
                p.map_rms_arcsec,
                p.map_max_arcsec,
                p.check_mean_arcsec,
                true,
            ),
            (None, None) => (
                [f64::NAN; 3],
                [f64::NAN; 2],
                f64::NAN,
                f64::NAN,
                f64::NAN,
                false,
            ),
        };
        let cell = |v: f64, prec: usize| {
            let t = fmt_num(v, prec);
            if paren && v.is_finite() {
                format!("({t})")
            } else {
                t
            }
        };
        let mut note = outcome_note(r);
        if let Some(p) = &r.endpoint {
            if paren {
                note.push_str(&format!("; (…) = where {} failed solve(s) stopped", p.runs));
            } else {
                note.push_str(&format!(
                    "; the {} failed runs' end points: map RMS {}\"",
                    p.runs,
                    fmt_num(p.map_rms_arcsec, 3)
                ));
            }
        }
        let _ = writeln!(
            md,
            "| {} | {}/{} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.combination.label,
            r.succeeded,
            r.runs.len(),
            r.converged,
            r.runs.len(),
            its,
            start_conds,
            conds,
            cell(ext[0], 1),
            cell(ext[1], 1),
            cell(ext[2], 1),
            cell(tt[0], 1),
            cell(tt[1], 1),
            cell(rms, 3),
            cell(max, 3),
            cell(check, 3),
            fmt_num(r.seconds, 3),
            note
        );
    }

    // Correlations: one column per configured pair that some combination freed together.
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
    let top3 = |(stage, v): &(String, Vec<Correlation>)| {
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
    };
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
    let _ = writeln!(md, "\nTotal time {:.1} s.", report.seconds);
    md
}

/// Write `compare.md`, `compare.json`, `condition.svg`, `map-error.svg` and, for the
/// combination drawn, `correlation-joint-strict.svg` (at the ground values the solve starts
/// from) and `correlation-joint-strict-end.svg` (at its end) into `dir`; returns the files.
pub fn write_compare_outputs(
    report: &CompareReport,
    dir: &Path,
) -> Result<Vec<PathBuf>, CompareError> {
    let write = |path: PathBuf, text: String| -> Result<PathBuf, CompareError> {
        std::fs::write(&path, text).map_err(|source| CompareError::Write {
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
            serde_json::to_string_pretty(report).expect("report serialises"),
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
