//! Observation sources: anything that can stream its observations once per pass, in
//! chunks. Nothing on the solve path collects a whole file; a source that reads a file
//! re-reads (or re-maps) it on every pass.

use crate::error::EstimationError;

/// The visitor a pass hands each chunk to (what an [`FnSource`] closure receives).
pub type Visit<'v, O> = &'v mut dyn FnMut(&[O]) -> Result<(), EstimationError>;

/// A re-readable stream of observations.
pub trait ObservationSource<O> {
    /// Visit every observation once, in order, in chunks of any size.
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[O]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError>;
}

/// Observations already in memory.
pub struct SliceSource<'a, O> {
    data: &'a [O],
    chunk: usize,
}

impl<'a, O> SliceSource<'a, O> {
    pub fn new(data: &'a [O]) -> Self {
        Self { data, chunk: 4096 }
    }

    pub fn with_chunk(data: &'a [O], chunk: usize) -> Self {
        Self {
            data,
            chunk: chunk.max(1),
        }
    }
}

impl<O> ObservationSource<O> for SliceSource<'_, O> {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[O]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        for c in self.data.chunks(self.chunk) {
            visit(c)?;
        }
        Ok(())
    }
}

/// Observations produced on the fly by a closure, e.g. a generator that never stores them.
pub struct FnSource<F> {
    f: F,
}

impl<F> FnSource<F> {
    pub fn new(f: F) -> Self {
        Self { f }
    }
}

impl<O, F> ObservationSource<O> for FnSource<F>
where
    F: FnMut(&mut dyn FnMut(&[O]) -> Result<(), EstimationError>) -> Result<(), EstimationError>,
{
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[O]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        (self.f)(visit)
    }
}
