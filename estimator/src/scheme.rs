//! Schemes: an ordered list of solves over parameter selectors (names or groups of the
//! problem's parameters), run for a number of rounds, resumable from a [`SchemeState`]. A
//! scheme is data, not a code path; which schemes a problem offers, and under what names,
//! belongs to the problem's crate (navcal-models' `schemes` for the paper's).

use serde::{Deserialize, Serialize};

use crate::error::EstimationError;
use crate::linearization::Linearization;
use crate::params::Mask;
use crate::solver::{Solver, SolverState};
use crate::summary::SolveSummary;

/// One solve: the parameters it frees, by name or group, and optionally its own solver.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    pub name: String,
    pub free: Vec<String>,
    #[serde(default)]
    pub solver: Option<Box<dyn Solver>>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scheme {
    pub name: String,
    pub stages: Vec<Stage>,
    /// How many times the whole list of stages runs (alternation rounds).
    #[serde(default = "one")]
    pub rounds: usize,
}

fn one() -> usize {
    1
}

/// Where a scheme run stands, for checkpoint and resume: the stages done, the one under way
/// (its start vector and its solver's last saved state).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SchemeState {
    pub completed: Vec<(String, SolveSummary)>,
    /// Index of the stage under way, counting over rounds × stages.
    pub stage: usize,
    /// Parameter vector the stage under way started from.
    pub stage_x0: Vec<f64>,
    pub solver: Option<SolverState>,
}

impl SchemeState {
    /// Whether a saved state can be resumed by a scheme of `total` stages over `n`
    /// parameters: a checkpoint file is input like any other, and a state that passed its
    /// fingerprint may still be damaged or hand-edited. Counts must agree (one summary per
    /// completed stage, the stage under way within the scheme) and every number of the
    /// iterate must be finite, or the run would go on from a vector it cannot evaluate.
    pub fn check(&self, total: usize, n: usize) -> Result<(), EstimationError> {
        let bad = |why: String| Err(EstimationError::InvalidInput(format!("saved state: {why}")));
        if self.stage > total {
            return bad(format!(
                "stage {} of a scheme of {total} stages",
                self.stage
            ));
        }
        if self.completed.len() != self.stage {
            return bad(format!(
                "{} completed stages recorded before stage {}",
                self.completed.len(),
                self.stage
            ));
        }
        let finite = |x: &[f64]| x.iter().all(|v| v.is_finite());
        if self.stage_x0.len() != n || !finite(&self.stage_x0) {
            return bad(format!(
                "the stage's start has {} numbers (finite: {}), the problem {n} parameters",
                self.stage_x0.len(),
                finite(&self.stage_x0)
            ));
        }
        if let Some(s) = &self.solver {
            if self.stage == total {
                return bad("a solver state after the last stage".into());
            }
            if s.x.len() != n || !finite(&s.x) || !s.initial_cost.is_finite() {
                return bad(format!(
                    "the solver's iterate has {} numbers (finite: {}), the problem {n} parameters",
                    s.x.len(),
                    finite(&s.x) && s.initial_cost.is_finite()
                ));
            }
        }
        Ok(())
    }
}

/// Summaries of every stage in order.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SchemeSummary {
    pub scheme: String,
    pub x: Vec<f64>,
    pub stages: Vec<(String, SolveSummary)>,
}

impl SchemeSummary {
    /// The first stage that failed, if any.
    pub fn failure(&self) -> Option<&(String, SolveSummary)> {
        self.stages.iter().find(|s| s.1.termination.is_failed())
    }
}

impl Stage {
    /// A stage freeing the parameters and groups `free`, with the scheme's solver.
    pub fn new(name: &str, free: &[&str]) -> Self {
        Stage {
            name: name.into(),
            free: free.iter().map(|s| s.to_string()).collect(),
            solver: None,
        }
    }
}

impl Scheme {
    /// Run every stage in order from `x0`. A stage that fails stops the scheme; its summary
    /// (with the diagnostics that explain the failure) is the last one returned.
    pub fn run(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        default_solver: &dyn Solver,
    ) -> Result<SchemeSummary, EstimationError> {
        self.run_resumable(lin, x0, default_solver, None, &mut |_| Ok(()))
    }

    /// [`Scheme::run`], resuming from `resume` and handing `save` the state after every
    /// accepted iterate and every finished stage. Solvers are deterministic, so a resumed
    /// run ends exactly where an uninterrupted one does.
    pub fn run_resumable(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        default_solver: &dyn Solver,
        resume: Option<SchemeState>,
        save: &mut dyn FnMut(&SchemeState) -> Result<(), EstimationError>,
    ) -> Result<SchemeSummary, EstimationError> {
        let total = self.rounds * self.stages.len();
        if let Some(st) = &resume {
            st.check(total, x0.len())?;
        }
        let (mut stages, first, mut x, mut solver_state) = match resume {
            Some(st) => (st.completed, st.stage, st.stage_x0, st.solver),
            None => (Vec::new(), 0, x0.to_vec(), None),
        };
        for index in first..total {
            let round = index / self.stages.len();
            let stage = &self.stages[index % self.stages.len()];
            let mask = Mask::from_selectors(lin.parameters(), &stage.free)?;
            let solver: &dyn Solver = stage.solver.as_deref().unwrap_or(default_solver);
            let stage_x0 = x.clone();
            let done = stages.clone();
            let s = solver.solve_resumable(lin, &x, &mask, solver_state.take(), &mut |st| {
                save(&SchemeState {
                    completed: done.clone(),
                    stage: index,
                    stage_x0: stage_x0.clone(),
                    solver: Some(st.clone()),
                })
            })?;
            x = s.x.clone();
            let failed = s.termination.is_failed();
            let name = if self.rounds > 1 {
                format!("{}#{}", stage.name, round + 1)
            } else {
                stage.name.clone()
            };
            stages.push((name, s));
            save(&SchemeState {
                completed: stages.clone(),
                stage: index + 1,
                stage_x0: x.clone(),
                solver: None,
            })?;
            if failed {
                break;
            }
        }
        Ok(SchemeSummary {
            scheme: self.name.clone(),
            x,
            stages,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(stage: usize, x0: Vec<f64>, solver_x: Option<Vec<f64>>) -> SchemeState {
        SchemeState {
            completed: Vec::new(),
            stage,
            stage_x0: x0,
            solver: solver_x.map(|x| SolverState {
                iteration: 1,
                passes: 2,
                x,
                initial_cost: 1.0,
                history: Vec::new(),
                damping: None,
            }),
        }
    }

    #[test]
    fn a_resumable_state_passes_and_damaged_ones_are_named() {
        assert!(state(0, vec![0.0; 3], Some(vec![0.1; 3]))
            .check(2, 3)
            .is_ok());
        let why = |st: SchemeState| st.check(2, 3).unwrap_err().to_string();
        assert!(why(state(3, vec![0.0; 3], None)).contains("stage 3 of a scheme of 2"));
        assert!(why(state(1, vec![0.0; 3], None)).contains("0 completed stages"));
        assert!(why(state(0, vec![0.0; 2], None)).contains("2 numbers"));
        assert!(why(state(0, vec![f64::NAN; 3], None)).contains("finite: false"));
        assert!(why(state(0, vec![0.0; 3], Some(vec![0.0; 4]))).contains("solver's iterate"));
        assert!(why(state(0, vec![0.0; 3], Some(vec![f64::INFINITY; 3]))).contains("finite: false"));
    }
}
