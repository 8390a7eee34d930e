//! One image's predicted sky (docs/spec.md §14.4): the catalog stars of a cone around the
//! predicted boresight, their directions in the predicted camera frame `u = M A v` (eq. 10,
//! eq. 9), a tangent-plane grid for nearest-star look-ups, and the catalog's star pairs
//! sorted by angular separation for the pattern match. Memory is that of one cone.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};
use navcal_catalogs::{angular_separation, Catalog};

/// The stars one image can show under its prior, within the search radius.
pub(crate) struct Sky {
    /// Predicted camera-frame direction of each star.
    pub predicted: Vec<Vector3<f64>>,
    /// Grid step in tangent units (≈ rad near the boresight).
    cell: f64,
    grid: HashMap<(i64, i64), Vec<u32>>,
    /// `(separation, i, j)`, `i < j`, ascending separation.
    pairs: Vec<(f64, u32, u32)>,
}

impl Sky {
    /// The cone of `radius` around the boresight of the inertial → camera matrix `c`.
    pub fn new(
        catalog: &dyn Catalog,
        c: &Matrix3<f64>,
        radius: f64,
        mag_limit: f64,
        epoch_jyear: f64,
        cell: f64,
    ) -> Self {
        let boresight = c.transpose() * Vector3::z();
        let mut stars = catalog.cone(&boresight, radius, mag_limit, epoch_jyear);
        // The cone is far inside the hemisphere, but keep the tangent map defined.
        stars.retain(|s| (c * s.direction).z > 1e-3);
        let predicted: Vec<Vector3<f64>> = stars.iter().map(|s| c * s.direction).collect();
        let mut sky = Self {
            predicted,
            cell,
            grid: HashMap::new(),
            pairs: Vec::new(),
        };
        for (k, u) in sky.predicted.iter().enumerate() {
            let key = sky.key(u);
            sky.grid.entry(key).or_default().push(k as u32);
        }
        sky
    }

    fn key(&self, u: &Vector3<f64>) -> (i64, i64) {
        (
            (u.x / u.z / self.cell).floor() as i64,
            (u.y / u.z / self.cell).floor() as i64,
        )
    }

    /// The star nearest to the predicted-frame direction `u` within `tol` (rad, at most the
    /// grid step), and its distance.
    pub fn nearest(&self, u: &Vector3<f64>, tol: f64) -> Option<(usize, f64)> {
        if u.z <= 1e-3 {
            return None;
        }
        let (a, b) = self.key(u);
        let mut best: Option<(usize, f64)> = None;
        for da in -1..=1 {
            for db in -1..=1 {
                let Some(cell) = self.grid.get(&(a + da, b + db)) else {
                    continue;
                };
                for &k in cell {
                    let d = angular_separation(u, &self.predicted[k as usize]);
                    if d <= tol && best.is_none_or(|(_, bd)| d < bd) {
                        best = Some((k as usize, d));
                    }
                }
            }
        }
        best
    }

    /// Builds the pair list up to separation `max_sep` (rad) once.
    pub fn build_pairs(&mut self, max_sep: f64) {
        if !self.pairs.is_empty() {
            return;
        }
        let n = self.predicted.len();
        let cos_max = max_sep.cos();
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (&self.predicted[i], &self.predicted[j]);
                if a.dot(b) >= cos_max {
                    self.pairs
                        .push((angular_separation(a, b), i as u32, j as u32));
                }
            }
        }
        self.pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
    }

    /// The catalog pairs whose separation is within `tol` of `sep`.
    pub fn pairs_near(&self, sep: f64, tol: f64) -> &[(f64, u32, u32)] {
        let lo = self.pairs.partition_point(|p| p.0 < sep - tol);
        let hi = self.pairs.partition_point(|p| p.0 <= sep + tol);
        &self.pairs[lo..hi]
    }
}
