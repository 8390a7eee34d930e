//! Parallel folding of in-memory observations (docs/spec.md §5: accumulators of disjoint batches
//! add, so batches can be reduced on several threads).
//!
//! The slice is cut into contiguous parts, each part is folded into its own accumulator on
//! a rayon pool of a configured size, and the accumulators are merged in part order. The
//! cut depends only on the slice length and the part count (never on scheduling), so a
//! run is bitwise reproducible for a given thread count.

use rayon::prelude::*;

use crate::error::EstimationError;
use crate::linearization::{Linearization, StreamingLinearization};
use crate::normal::NormalEquations;
use crate::params::Parameter;
use crate::problem::{LocalParameters, Problem};
use crate::source::SliceSource;

/// "These two neighbours belong to one group" (for [`split`]).
pub type SameGroup<'f, O> = &'f dyn Fn(&O, &O) -> bool;

/// Contiguous parts of `data`, about `parts` of them. When `same_group(a, b)` is given, a cut
/// never falls between two neighbours of one group (so per-group elimination stays exact).
pub(crate) fn split<'d, O>(
    data: &'d [O],
    parts: usize,
    same_group: Option<SameGroup<'_, O>>,
) -> Vec<&'d [O]> {
    let parts = parts.max(1);
    let len = data.len();
    let mut out = Vec::with_capacity(parts);
    let mut start = 0;
    for p in 1..=parts {
        let mut end = if p == parts { len } else { len * p / parts };
        if let Some(same) = same_group {
            while end > start && end < len && same(&data[end - 1], &data[end]) {
                end += 1;
            }
        }
        if end > start {
            out.push(&data[start..end]);
            start = end;
        }
    }
    out
}

/// Fold each part on `pool` with `fold` (given the part's position and its observations),
/// then merge the results in part order with `merge`. `None` when there are no parts.
pub(crate) fn fold_parts<O, A, E, F, M>(
    pool: &rayon::ThreadPool,
    parts: &[&[O]],
    fold: F,
    mut merge: M,
) -> Result<Option<A>, E>
where
    O: Sync,
    A: Send,
    E: Send,
    F: Fn(usize, &[O]) -> Result<A, E> + Sync,
    M: FnMut(&mut A, A) -> Result<(), E>,
{
    let results: Vec<Result<A, E>> = pool.install(|| {
        parts
            .par_iter()
            .enumerate()
            .map(|(i, p)| fold(i, p))
            .collect()
    });
    let mut acc: Option<A> = None;
    for r in results {
        let a = r?;
        match acc.as_mut() {
            None => acc = Some(a),
            Some(total) => merge(total, a)?,
        }
    }
    Ok(acc)
}

/// The parallel fold of normal equations over one slice: `data` is cut into about `parts`
/// contiguous parts ([`split`]; never between two members of one group when `same_group` is
/// given), each part is folded by `fold(part, first)` on `pool`, where `first` is the
/// position of the part's first observation in the whole pass (`first_index` is that of
/// `data[0]`), and the results are merged in part order. `None` when `data` is empty.
///
/// Every parallel pass of the workspace is this function: [`ParallelSliceLinearization`]
/// over a slice in memory, and linearizations that fold each chunk of a streamed source.
pub fn fold_slice<O, F>(
    pool: &rayon::ThreadPool,
    data: &[O],
    parts: usize,
    same_group: Option<SameGroup<'_, O>>,
    first_index: u64,
    fold: F,
) -> Result<Option<NormalEquations>, EstimationError>
where
    O: Sync,
    F: Fn(&[O], u64) -> Result<NormalEquations, EstimationError> + Sync,
{
    let parts = split(data, parts, same_group);
    let starts: Vec<u64> = parts
        .iter()
        .scan(first_index, |acc, p| {
            let start = *acc;
            *acc += p.len() as u64;
            Some(start)
        })
        .collect();
    fold_parts(
        pool,
        &parts,
        |i, part| fold(part, starts[i]),
        |a, b| a.merge(&b),
    )
}

/// A rayon pool of `threads` threads (0: rayon's default, one per core).
pub fn thread_pool(threads: usize) -> Result<rayon::ThreadPool, EstimationError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| {
            EstimationError::InvalidInput(format!("cannot start a pool of {threads} threads: {e}"))
        })
}

/// [`Linearization`] of a [`Problem`] over observations in memory, folded in
/// parallel. With per-group local parameters, the cuts fall on group boundaries, so each
/// part eliminates whole groups exactly as the sequential pass does.
pub struct ParallelSliceLinearization<'a, P: Problem> {
    problem: &'a P,
    data: &'a [P::Obs],
    local: Option<&'a dyn LocalParameters<P::Obs>>,
    pool: rayon::ThreadPool,
    parts: usize,
}

impl<'a, P: Problem> ParallelSliceLinearization<'a, P> {
    /// `threads` worker threads (0: one per core); the data are cut into 4 parts per
    /// thread so uneven parts still balance.
    pub fn new(
        problem: &'a P,
        data: &'a [P::Obs],
        threads: usize,
    ) -> Result<Self, EstimationError> {
        let pool = thread_pool(threads)?;
        let parts = 4 * pool.current_num_threads();
        Ok(Self {
            problem,
            data,
            local: None,
            pool,
            parts,
        })
    }

    /// Eliminate per-group nuisance parameters (Schur complement), as
    /// [`StreamingLinearization::with_local`].
    pub fn with_local(mut self, local: &'a dyn LocalParameters<P::Obs>) -> Self {
        self.local = Some(local);
        self
    }

    /// Override the number of parts the data are cut into (the result depends on it only
    /// through rounding).
    pub fn with_parts(mut self, parts: usize) -> Self {
        self.parts = parts.max(1);
        self
    }

    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    fn fold(
        &self,
        x: &[f64],
        free: &[usize],
        cost_only: bool,
    ) -> Result<NormalEquations, EstimationError> {
        let local = self.local;
        let same =
            |a: &P::Obs, b: &P::Obs| local.map(|l| l.group(a) == l.group(b)).unwrap_or(false);
        let problem = self.problem;
        // One streaming fold per part: each prepares its own evaluator, so the threads share
        // nothing while folding.
        let fold = |part: &[P::Obs], first: u64| -> Result<NormalEquations, EstimationError> {
            let mut lin =
                StreamingLinearization::new(problem, SliceSource::new(part)).starting_at(first);
            if let Some(l) = local {
                lin = lin.with_local(l);
            }
            if cost_only {
                lin.cost(x).map(|c| {
                    let mut n = NormalEquations::new(0);
                    n.rtr = c;
                    n
                })
            } else {
                lin.normals(x, free)
            }
        };
        let merged = fold_slice(
            &self.pool,
            self.data,
            self.parts,
            if local.is_some() { Some(&same) } else { None },
            0,
            fold,
        )?;
        match merged {
            Some(n) => Ok(n),
            None => {
                // No observations: the same empty answer a sequential pass gives (and its
                // input checks).
                StreamingLinearization::new(problem, SliceSource::new(self.data)).normals(x, free)
            }
        }
    }
}

impl<P: Problem> Linearization for ParallelSliceLinearization<'_, P>
where
    P::Obs: Sync,
{
    fn parameters(&self) -> &[Parameter] {
        self.problem.parameters()
    }

    fn normals(&mut self, x: &[f64], free: &[usize]) -> Result<NormalEquations, EstimationError> {
        self.fold(x, free, false)
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EstimationError> {
        Ok(self.fold(x, &[], true)?.rtr())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cuts fall between groups when a group predicate is given, and the parts cover the
    /// slice; the generic fold merges parts in order.
    #[test]
    fn split_respects_groups_and_fold_parts_merges_in_order() {
        let groups: Vec<u32> = (0..1850).map(|i| i / 50).collect();
        let parts = split(&groups, 7, Some(&|a: &u32, b: &u32| a == b));
        for w in parts.windows(2) {
            assert_ne!(w[0].last().unwrap(), &w[1][0]);
        }
        assert_eq!(parts.iter().map(|p| p.len()).sum::<usize>(), groups.len());

        let pool = thread_pool(2).unwrap();
        let values: Vec<f64> = (0..10000).map(|i| i as f64).collect();
        let parts = split(&values, 5, None);
        let total = fold_parts(
            &pool,
            &parts,
            |_, s| Ok::<f64, ()>(s.iter().sum()),
            |a, b| {
                *a += b;
                Ok(())
            },
        )
        .unwrap()
        .unwrap();
        assert_eq!(total, 49995000.0);
    }
}
