//! Observation files (docs/spec.md §8) and observations in memory as columns (`columns`): the row type (`row`), the one reader over every row format (`reader`), the validation every reader applies
//! (`validate`), the bad-row policy (`skipped`), the CSV reader (`csv`) and writer (`writer`), the Arrow IPC reader and
//! writer (`arrow`), and the spill file of validated observations (`spill`).

pub mod arrow;
pub mod columns;
pub mod csv;
pub mod reader;
pub mod row;
pub mod skipped;
pub mod spill;
pub mod validate;
pub mod writer;
