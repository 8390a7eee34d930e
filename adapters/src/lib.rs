//! placeholder
pub mod aberration;
pub mod calib_file;
pub mod camera_file;
pub mod catalog;
pub mod checkpoint;
pub mod evaluate;
pub mod experiment;
pub mod obs_csv;
pub mod pipeline;
pub mod pixels;
pub mod plots;
pub mod report;
pub mod scenario;
pub mod simulate;
