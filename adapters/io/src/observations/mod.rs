//! Observation files (SPEC §8): the CSV reader, writer, validation and spill file
//! (`csv`), and the Arrow IPC reader and writer (`arrow`) that reuse the CSV's validation.

pub mod arrow;
pub mod csv;
