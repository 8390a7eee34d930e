//! A seeded generator of observation rows at any scale (docs/spec.md §8 rows, true camera of
//! docs/spec.md §7), for benchmarks and format tests that need many rows fast.
//!
//! The generator does not render a catalog: each image gets a random attitude and random
//! centroids; the star direction is the true camera's line of sight through the true
//! mounting and attitude, `v = A(q)ᵀ Mᵀ u` (eq. 9, 10), and the centroid then gets 0.3 px
//! of noise. That is the paper's geometry without the cost of a catalog, so 10⁷ rows are
//! written as fast as the disk takes them and never held in memory.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use navcal_models::frames::{paper_detector, ra_dec, Detector};
use navcal_models::{Attitude, CameraModel, Mounting, Observation, StrictCamera};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::scenario::{GroundCamera, MountingDeg, StrictParams};
use navcal_io::camera_file::CameraFile;
use navcal_io::observations::row::ObsRow;
use navcal_io::observations::writer::{ObservationWriter, OutputColumns};
use navcal_io::FileError;

/// Centroid noise of the generated rows, px per axis (the paper's).
pub const CENTROID_NOISE_PX: f64 = 0.3;

/// A deterministic generator of observation rows on the paper's camera.
#[derive(Clone, Debug)]
pub struct Synthetic {
    pub seed: u64,
    pub stars_per_image: u32,
    pub detector: Detector,
    pub truth_mounting: Mounting,
    pub truth_camera: StrictCamera,
    /// Carry velocity columns (aberration corrected by the readers).
    pub velocity: bool,
}

impl Synthetic {
    /// The paper's detector, table 2's true mounting and strict camera, 10 stars an image.
    pub fn paper(seed: u64) -> Self {
        let detector = paper_detector();
        Self {
            seed,
            stars_per_image: 10,
            detector,
            truth_mounting: MountingDeg::paper_truth().mounting(),
            truth_camera: StrictParams::paper_truth().camera(detector),
            velocity: false,
        }
    }

    /// The ground camera a calibration of these rows starts from (table 2, "initial").
    pub fn ground_camera(&self) -> CameraFile {
        GroundCamera::paper(self.detector).camera_file()
    }

    /// Visit the first `n` rows in order. Row `i` depends only on the seed and `i`'s image,
    /// so any prefix of a larger run is the smaller run.
    pub fn for_each_row<E>(
        &self,
        n: u64,
        f: &mut dyn FnMut(&ObsRow) -> Result<(), E>,
    ) -> Result<(), E> {
        let m_t: Matrix3<f64> = self.truth_mounting.matrix().transpose();
        let k = u64::from(self.stars_per_image.max(1));
        let (w, h) = (
            self.detector.width as f64 - 1.0,
            self.detector.height as f64 - 1.0,
        );
        let mut written = 0u64;
        let mut image = 0u64;
        while written < n {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
            rng.set_stream(image);
            let q: [f64; 4] = std::array::from_fn(|_| rng.sample::<f64, _>(StandardNormal));
            let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            let q = q.map(|v| v / norm);
            let a_t = Attitude::new(q).matrix().transpose();
            let velocity = self
                .velocity
                .then(|| std::array::from_fn(|_| rng.gen_range(-40.0..40.0)));
            for _ in 0..k.min(n - written) {
                let (s, l) = (rng.gen_range(2.0..w - 2.0), rng.gen_range(2.0..h - 2.0));
                let t = self.truth_camera.tangents(s, l);
                let u = Vector3::new(-t.x, -t.y, 1.0).normalize();
                let v = a_t * (m_t * u);
                let (ra, dec) = ra_dec(&v);
                let ns: f64 = rng.sample(StandardNormal);
                let nl: f64 = rng.sample(StandardNormal);
                let row = ObsRow {
                    image,
                    q,
                    s: (s + CENTROID_NOISE_PX * ns).clamp(0.0, w),
                    l: (l + CENTROID_NOISE_PX * nl).clamp(0.0, h),
                    ra_deg: ra.to_degrees(),
                    dec_deg: dec.to_degrees(),
                    // The velocity only moves the apparent star; the generated geometry
                    // is the catalog one (a benchmark needs the columns, not the effect).
                    velocity_kms: velocity,
                    star_id: None,
                    mag: None,
                    centroid_sigma_px: None,
                    t: None,
                    temp_c: None,
                };
                f(&row)?;
                written += 1;
            }
            image += 1;
        }
        Ok(())
    }

    /// The first `n` observations in memory, numbered as CSV lines (row `i` is line i+2).
    pub fn observations(&self, n: u64) -> Vec<Observation> {
        let mut out = Vec::with_capacity(n as usize);
        let _ = self.for_each_row::<()>(n, &mut |r| {
            out.push(r.to_observation(out.len() as u64 + 2));
            Ok(())
        });
        out
    }

    /// Writes the first `n` rows as an observation CSV; returns its size in bytes.
    pub fn write_csv(&self, path: &Path, n: u64) -> Result<u64, FileError> {
        let columns = OutputColumns {
            velocity: self.velocity,
            ..OutputColumns::default()
        };
        let mut w = ObservationWriter::create(path, columns)?;
        self.for_each_row(n, &mut |r| w.write_row(r))?;
        w.commit()?;
        std::fs::metadata(path)
            .map(|m| m.len())
            .map_err(|e| FileError::io(path, e))
    }
}
