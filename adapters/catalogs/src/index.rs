//! The in-memory star index every catalog loads into: a cube-face grid over the unit
//! sphere, stars sorted by cell (and by magnitude inside a cell) in one contiguous array,
//! so a cone query reads only the runs of the cells its cone can touch.
//!
//! Cells: a direction belongs to the cube face of its largest component; on that face its
//! two "equal-angle" coordinates `a = atan(u/m)`, `b = atan(w/m)` (both in [-45°, 45°]) are
//! cut into `n` equal steps. Equal angles rather than the gnomonic `u/m` keep the cells
//! within a factor of about 1.4 of one another in area, so no cell is crowded.
//!
//! Query: on each face, `a` is the azimuth of a point about the face's `w` axis, so the
//! cone's `a` range is the classic right-ascension range of a spherical cap,
//! `lon_c ± asin(sin r / cos lat_c)` (everything when the cap holds the axis), and likewise
//! for `b` about the `u` axis. The cells of that box hold every star of the cone; each is
//! then tested exactly (`v·c ≥ cos r`). With proper motion the box is widened by the
//! fastest star's motion over the epoch difference, and stars are tested where they are at
//! the query epoch.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, TAU};

use nalgebra::Vector3;
use rayon::prelude::*;

use super::{proper_motion_vector, Catalog, CatalogError, CatalogRecord, CatalogStar};

/// Average number of stars per cell `CubeGrid::for_star_count` aims at. A 0.3° cone on
/// the 2.5-million-star catalog then touches about a dozen cells of ~4 stars.
const STARS_PER_CELL: f64 = 4.0;

/// Largest grid: 6·1024² cells (~6.3 million) — finer buys nothing for cones of ~0.1°.
const MAX_CELLS_PER_FACE: usize = 1024;

/// Angular distance from a face centre to its corners, `acos(1/√3)`.
const FACE_CORNER_RAD: f64 = 0.955_316_618_124_509_3;

/// Widening of the search box so that rounding in the range formulas never drops a star
/// lying exactly on the cone's edge at a cell boundary.
const BOX_SLACK_RAD: f64 = 1e-9;

/// The cube-face grid: `6·n²` cells, `n` equal-angle steps per face side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CubeGrid {
    n: usize,
}

/// A face's box of cells, inclusive ranges.
#[derive(Clone, Copy, Debug)]
struct FaceBox {
    face: usize,
    a: (usize, usize),
    b: (usize, usize),
}

impl CubeGrid {
    /// A grid with `cells_per_face` steps per face side (at least 1, at most 1024).
    pub fn new(cells_per_face: usize) -> Self {
        Self {
            n: cells_per_face.clamp(1, MAX_CELLS_PER_FACE),
        }
    }

    /// The grid that puts about four stars in a cell.
    pub fn for_star_count(count: usize) -> Self {
        let n = (count as f64 / (6.0 * STARS_PER_CELL)).sqrt().round() as usize;
        Self::new(n)
    }

    pub fn cells_per_face(&self) -> usize {
        self.n
    }

    pub fn cell_count(&self) -> usize {
        6 * self.n * self.n
    }

    fn step(&self, angle: f64) -> usize {
        let t = ((angle / FRAC_PI_2 + 0.5) * self.n as f64).floor();
        // NaN and out-of-range values land in the edge cells; callers validate inputs.
        (t.max(0.0) as usize).min(self.n - 1)
    }

    /// The cell of a unit vector.
    pub fn cell_of(&self, v: &[f64; 3]) -> usize {
        let (ax, ay, az) = (v[0].abs(), v[1].abs(), v[2].abs());
        let i = if ax >= ay && ax >= az {
            0
        } else if ay >= az {
            1
        } else {
            2
        };
        let negative = v[i] < 0.0;
        let m = v[i].abs();
        let a = v[(i + 1) % 3].atan2(m);
        let b = v[(i + 2) % 3].atan2(m);
        let face = 2 * i + negative as usize;
        (face * self.n + self.step(a)) * self.n + self.step(b)
    }

    /// Cell boxes, one per face the cone of `radius` about the unit vector `c` may touch.
    fn boxes(&self, c: &[f64; 3], radius: f64) -> impl Iterator<Item = FaceBox> + '_ {
        let c = *c;
        (0..6).filter_map(move |face| {
            let i = face / 2;
            let s = if face % 2 == 1 { -1.0 } else { 1.0 };
            let (m, u, w) = (s * c[i], c[(i + 1) % 3], c[(i + 2) % 3]);
            if m.clamp(-1.0, 1.0).acos() > radius + FACE_CORNER_RAD {
                return None;
            }
            // a = azimuth about the w axis, b = azimuth about the u axis.
            let a = face_range(u.atan2(m), w, radius)?;
            let b = face_range(w.atan2(m), u, radius)?;
            Some(FaceBox {
                face,
                a: (self.step(a.0), self.step(a.1)),
                b: (self.step(b.0), self.step(b.1)),
            })
        })
    }
}

/// The part in [-45°, 45°] of the azimuth range of a cap of `radius` whose centre has
/// azimuth `lon` and height `z_axis` along the azimuth axis; `None` when it misses.
fn face_range(lon: f64, z_axis: f64, radius: f64) -> Option<(f64, f64)> {
    let lat = z_axis.clamp(-1.0, 1.0).asin();
    if lat.abs() + radius >= FRAC_PI_2 {
        return Some((-FRAC_PI_4, FRAC_PI_4));
    }
    let half = (radius.sin() / lat.cos()).clamp(-1.0, 1.0).asin();
    // The interval is at most 180° wide and the face range 90°, so at most one of its 2π
    // shifts meets the face range.
    for shift in [0.0, TAU, -TAU] {
        let lo = (lon - half + shift).max(-FRAC_PI_4);
        let hi = (lon + half + shift).min(FRAC_PI_4);
        if lo <= hi {
            return Some((lo, hi));
        }
    }
    None
}

/// One star while the index is built: unit vector, magnitude, id.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct PackedStar {
    pub v: [f64; 3],
    pub mag: f64,
    pub id: u64,
}

fn brighter(a: &PackedStar, b: &PackedStar) -> std::cmp::Ordering {
    a.mag.total_cmp(&b.mag).then(a.id.cmp(&b.id))
}

/// Sorts one cell's stars (and their source indices alongside) by magnitude, then id.
fn sort_cell(stars: &mut [PackedStar], source: &mut [u32]) {
    if stars.len() <= 16 {
        // Cells hold ~4 stars: insertion sort, no allocation.
        for j in 1..stars.len() {
            let mut k = j;
            while k > 0 && brighter(&stars[k], &stars[k - 1]).is_lt() {
                stars.swap(k, k - 1);
                source.swap(k, k - 1);
                k -= 1;
            }
        }
    } else {
        let mut pairs: Vec<(PackedStar, u32)> =
            stars.iter().copied().zip(source.iter().copied()).collect();
        pairs.sort_unstable_by(|a, b| brighter(&a.0, &b.0));
        for (k, (star, src)) in pairs.into_iter().enumerate() {
            stars[k] = star;
            source[k] = src;
        }
    }
}

/// Tangent-plane velocities (radians per year) of the stars, in index order. f32 is
/// enough: its relative error of 6e-8 is 6 µas after a century at 1"/yr.
#[derive(Clone, Debug)]
struct Motion {
    w: Vec<[f32; 3]>,
    /// Largest |w|, to widen the search box.
    max_rate: f64,
}

/// Stars in a cube-face grid index; see the module documentation.
#[derive(Clone, Debug)]
pub struct IndexedCatalog {
    name: String,
    epoch_jyear: f64,
    grid: CubeGrid,
    /// `cell_start[k]..cell_start[k+1]` are the stars of cell `k`.
    cell_start: Vec<u32>,
    /// Stars sorted by cell, then magnitude: a cell's stars are one contiguous run of
    /// 40-byte records, everything a query reads about a star on one cache line.
    stars: Vec<PackedStar>,
    motion: Option<Motion>,
    /// What a reader found questionable in its input and did about it.
    notes: Vec<String>,
}

impl IndexedCatalog {
    /// Indexes `records` (positions at `epoch_jyear`) with a grid sized for their number.
    pub fn from_records(
        name: impl Into<String>,
        epoch_jyear: f64,
        records: &[CatalogRecord],
    ) -> Result<Self, CatalogError> {
        Self::from_records_with_grid(
            name,
            epoch_jyear,
            records,
            CubeGrid::for_star_count(records.len()),
        )
    }

    /// Indexes `records` on the given grid.
    pub fn from_records_with_grid(
        name: impl Into<String>,
        epoch_jyear: f64,
        records: &[CatalogRecord],
        grid: CubeGrid,
    ) -> Result<Self, CatalogError> {
        if !epoch_jyear.is_finite() {
            return Err(CatalogError::InvalidParameter(format!(
                "catalog epoch {epoch_jyear} is not finite"
            )));
        }
        if records.len() >= u32::MAX as usize {
            return Err(CatalogError::InvalidParameter(format!(
                "{} stars exceed the index's limit of {}",
                records.len(),
                u32::MAX - 1
            )));
        }
        for (k, r) in records.iter().enumerate() {
            let fields = [r.ra, r.dec, r.mag, r.pm_ra_cosdec_mas_yr, r.pm_dec_mas_yr];
            if fields.iter().any(|v| !v.is_finite()) || r.dec.abs() > FRAC_PI_2 + 1e-12 {
                return Err(CatalogError::InvalidParameter(format!(
                    "record {k} (id {}) has a non-finite value or |dec| > 90°: {r:?}",
                    r.id
                )));
            }
        }
        let stars: Vec<PackedStar> = records
            .par_iter()
            .map(|r| {
                let v = navcal_models::frames::star_vector(r.ra, r.dec);
                PackedStar {
                    v: [v.x, v.y, v.z],
                    mag: r.mag,
                    id: r.id,
                }
            })
            .collect();
        let any_motion = records
            .iter()
            .any(|r| r.pm_ra_cosdec_mas_yr != 0.0 || r.pm_dec_mas_yr != 0.0);
        let motion = any_motion.then(|| {
            records
                .par_iter()
                .map(|r| {
                    let w =
                        proper_motion_vector(r.ra, r.dec, r.pm_ra_cosdec_mas_yr, r.pm_dec_mas_yr);
                    [w.x as f32, w.y as f32, w.z as f32]
                })
                .collect()
        });
        Ok(Self::from_parts(
            name.into(),
            epoch_jyear,
            grid,
            stars,
            motion,
        ))
    }

    /// Indexes stars (unit vectors, magnitudes, ids) with optional velocities in the same
    /// order (checked by the callers in this module tree).
    pub(crate) fn from_parts(
        name: String,
        epoch_jyear: f64,
        grid: CubeGrid,
        stars: Vec<PackedStar>,
        motion: Option<Vec<[f32; 3]>>,
    ) -> Self {
        let count = stars.len();
        let cells: Vec<u32> = stars
            .par_iter()
            .map(|s| grid.cell_of(&s.v) as u32)
            .collect();
        let mut cell_start = vec![0u32; grid.cell_count() + 1];
        for &c in &cells {
            cell_start[c as usize + 1] += 1;
        }
        for k in 1..cell_start.len() {
            cell_start[k] += cell_start[k - 1];
        }
        // Counting sort by cell (one pass of whole records: far cheaper than gathering
        // each array through a permutation), remembering where each record came from.
        let mut next = cell_start.clone();
        let mut sorted = vec![PackedStar::default(); count];
        let mut source = vec![0u32; count];
        for (i, (star, &c)) in stars.iter().zip(&cells).enumerate() {
            let slot = &mut next[c as usize];
            sorted[*slot as usize] = *star;
            source[*slot as usize] = i as u32;
            *slot += 1;
        }
        drop(stars);
        drop(cells);
        // Magnitude order inside each cell, so a query stops at the first star fainter
        // than its limit.
        for k in 0..grid.cell_count() {
            let (s, e) = (cell_start[k] as usize, cell_start[k + 1] as usize);
            sort_cell(&mut sorted[s..e], &mut source[s..e]);
        }
        let motion = motion.map(|w| {
            let w: Vec<[f32; 3]> = source.par_iter().map(|&i| w[i as usize]).collect();
            let max_rate = w
                .iter()
                .map(|v| {
                    let (a, b, c) = (v[0] as f64, v[1] as f64, v[2] as f64);
                    (a * a + b * b + c * c).sqrt()
                })
                .fold(0.0, f64::max);
            Motion { w, max_rate }
        });
        Self {
            name,
            epoch_jyear,
            grid,
            cell_start,
            stars: sorted,
            motion,
            notes: Vec::new(),
        }
    }

    /// Epoch of the stored positions, Julian years.
    pub fn epoch_jyear(&self) -> f64 {
        self.epoch_jyear
    }

    pub fn grid(&self) -> CubeGrid {
        self.grid
    }

    /// True when some star has a proper motion.
    pub fn has_proper_motion(&self) -> bool {
        self.motion.is_some()
    }

    /// What the reader found questionable in its input and did about it (for example a
    /// column ignored); empty for clean input. Callers should show these to the user.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    pub(crate) fn add_note(&mut self, note: String) {
        self.notes.push(note);
    }

    /// Renames the catalog (the name queries report).
    pub fn set_name(&mut self, name: impl Into<String>) {
        self.name = name.into();
    }

    fn direction_at(&self, k: usize, dt: f64) -> Vector3<f64> {
        let [x, y, z] = self.stars[k].v;
        let v = Vector3::new(x, y, z);
        match &self.motion {
            Some(m) if dt != 0.0 => {
                let w = m.w[k];
                Vector3::new(
                    v.x + dt * w[0] as f64,
                    v.y + dt * w[1] as f64,
                    v.z + dt * w[2] as f64,
                )
                .normalize()
            }
            _ => v,
        }
    }

    /// Star number `k` of the index order, at epoch `epoch_jyear`; `None` past the end.
    pub fn star(&self, k: usize, epoch_jyear: f64) -> Option<CatalogStar> {
        (k < self.stars.len()).then(|| CatalogStar {
            id: self.stars[k].id,
            direction: self.direction_at(k, epoch_jyear - self.epoch_jyear),
            mag: self.stars[k].mag,
        })
    }

    /// Every star at epoch `epoch_jyear`, in index order.
    pub fn iter(&self, epoch_jyear: f64) -> impl Iterator<Item = CatalogStar> + '_ {
        (0..self.stars.len()).filter_map(move |k| self.star(k, epoch_jyear))
    }

    /// The (first) star with catalog identifier `id`, at epoch `epoch_jyear`.
    pub fn star_by_id(&self, id: u64, epoch_jyear: f64) -> Option<CatalogStar> {
        let k = self.stars.iter().position(|s| s.id == id)?;
        self.star(k, epoch_jyear)
    }

    /// The cone query by testing every star: the reference the index must agree with.
    pub fn cone_brute_force(
        &self,
        center: &Vector3<f64>,
        radius_rad: f64,
        mag_limit: f64,
        epoch_jyear: f64,
    ) -> Vec<CatalogStar> {
        let mut out = Vec::new();
        let Some((c, cos_r)) = query_center(center, radius_rad) else {
            return out;
        };
        let dt = epoch_jyear - self.epoch_jyear;
        for (k, s) in self.stars.iter().enumerate() {
            if s.mag > mag_limit {
                continue;
            }
            let v = self.direction_at(k, dt);
            if v.dot(&c) >= cos_r {
                out.push(CatalogStar {
                    id: s.id,
                    direction: v,
                    mag: s.mag,
                });
            }
        }
        sort_stars(&mut out);
        out
    }
}

/// The unit query centre and `cos r`, or `None` for a query that can hold no star.
fn query_center(center: &Vector3<f64>, radius_rad: f64) -> Option<(Vector3<f64>, f64)> {
    let norm = center.norm();
    if radius_rad.is_nan() || radius_rad < 0.0 || !norm.is_finite() || norm == 0.0 {
        return None;
    }
    let cos_r = if radius_rad >= PI {
        -1.0
    } else {
        radius_rad.cos()
    };
    Some((center / norm, cos_r))
}

fn sort_stars(stars: &mut [CatalogStar]) {
    stars.sort_unstable_by(|p, q| p.mag.total_cmp(&q.mag).then(p.id.cmp(&q.id)));
}

impl Catalog for IndexedCatalog {
    fn cone_into(
        &self,
        center: &Vector3<f64>,
        radius_rad: f64,
        mag_limit: f64,
        epoch_jyear: f64,
        out: &mut Vec<CatalogStar>,
    ) {
        let Some((c, cos_r)) = query_center(center, radius_rad) else {
            return;
        };
        if self.stars.is_empty() {
            return;
        }
        let start = out.len();
        let dt = epoch_jyear - self.epoch_jyear;
        let drift = self.motion.as_ref().map_or(0.0, |m| m.max_rate * dt.abs());
        let search = (radius_rad + drift + BOX_SLACK_RAD).min(PI);
        let n = self.grid.n;
        for fb in self.grid.boxes(&[c.x, c.y, c.z], search) {
            for ia in fb.a.0..=fb.a.1 {
                let row = (fb.face * n + ia) * n;
                for ib in fb.b.0..=fb.b.1 {
                    let cell = row + ib;
                    let (s, e) = (
                        self.cell_start[cell] as usize,
                        self.cell_start[cell + 1] as usize,
                    );
                    for k in s..e {
                        let star = &self.stars[k];
                        if star.mag > mag_limit {
                            break;
                        }
                        let v = self.direction_at(k, dt);
                        if v.dot(&c) >= cos_r {
                            out.push(CatalogStar {
                                id: star.id,
                                direction: v,
                                mag: star.mag,
                            });
                        }
                    }
                }
            }
        }
        sort_stars(&mut out[start..]);
    }

    fn len(&self) -> usize {
        self.stars.len()
    }

    fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{angular_separation, MAS};
    use navcal_models::frames::star_vector;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
        let z: f64 = rng.gen_range(-1.0..1.0);
        let phi: f64 = rng.gen_range(0.0..TAU);
        let r = (1.0 - z * z).sqrt();
        Vector3::new(r * phi.cos(), r * phi.sin(), z)
    }

    fn random_records(seed: u64, count: usize, pm_mas_yr: f64) -> Vec<CatalogRecord> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..count)
            .map(|k| {
                let v = random_unit(&mut rng);
                let (ra, dec) = navcal_models::frames::ra_dec(&v);
                CatalogRecord {
                    id: k as u64,
                    ra,
                    dec,
                    mag: rng.gen_range(-1.0..12.0),
                    pm_ra_cosdec_mas_yr: rng.gen_range(-pm_mas_yr..=pm_mas_yr),
                    pm_dec_mas_yr: rng.gen_range(-pm_mas_yr..=pm_mas_yr),
                }
            })
            .collect()
    }

    fn ids(stars: &[CatalogStar]) -> Vec<u64> {
        stars.iter().map(|s| s.id).collect()
    }

    /// The index must return exactly the brute-force answer: same stars, same order,
    /// bit-identical directions, over cones of every size, including ones centred on cube
    /// edges and corners, and on several grid resolutions (1 cell per face up to fine).
    #[test]
    fn indexed_query_equals_brute_force() {
        let records = random_records(7, 20_000, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let specials = [
            Vector3::new(1.0, 1.0, 1.0),
            Vector3::new(-1.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(1.0, -1.0, -1.0),
        ];
        for n in [1, 3, 16, 29, 64] {
            let cat =
                IndexedCatalog::from_records_with_grid("t", 2000.0, &records, CubeGrid::new(n))
                    .unwrap();
            let mut total = 0;
            for q in 0..1000 {
                let center = if q < specials.len() {
                    specials[q].normalize()
                } else {
                    random_unit(&mut rng)
                };
                let radius = match q % 4 {
                    0 => rng.gen_range(0.0..0.01),
                    1 => rng.gen_range(0.0..0.1),
                    2 => rng.gen_range(0.0..0.6),
                    _ => rng.gen_range(0.0..3.3),
                };
                let mag = rng.gen_range(0.0..13.0);
                let fast = cat.cone(&center, radius, mag, 2000.0);
                let slow = cat.cone_brute_force(&center, radius, mag, 2000.0);
                assert_eq!(ids(&fast), ids(&slow), "grid {n}, query {q}, r {radius}");
                assert_eq!(fast, slow);
                total += fast.len();
            }
            assert!(total > 10_000, "queries found too few stars: {total}");
        }
    }

    /// With large proper motions and an epoch far from the catalog's, stars move between
    /// cells; the widened box must still find every one.
    #[test]
    fn indexed_query_with_proper_motion_equals_brute_force() {
        // 2000 mas/yr over ±300 yr moves stars up to ~0.24° — about a cell of this grid.
        let records = random_records(11, 20_000, 2000.0);
        let cat = IndexedCatalog::from_records_with_grid("pm", 2000.0, &records, CubeGrid::new(40))
            .unwrap();
        assert!(cat.has_proper_motion());
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let mut total = 0;
        for q in 0..2000 {
            let center = random_unit(&mut rng);
            let radius = rng.gen_range(0.0..0.05);
            let epoch = 2000.0 + rng.gen_range(-300.0..300.0);
            let fast = cat.cone(&center, radius, 12.0, epoch);
            let slow = cat.cone_brute_force(&center, radius, 12.0, epoch);
            assert_eq!(fast, slow, "query {q}");
            total += fast.len();
        }
        assert!(total > 500, "{total}");
    }

    #[test]
    fn query_respects_radius_magnitude_and_order() {
        let recs = [
            (1, 10.0, 20.0, 5.0),
            (2, 10.0, 20.05, 3.0),
            (3, 10.0, 20.2, 1.0),
            (4, 10.1, 20.0, 9.5),
        ]
        .map(|(id, ra, dec, mag): (u64, f64, f64, f64)| CatalogRecord {
            id,
            ra: ra.to_radians(),
            dec: dec.to_radians(),
            mag,
            pm_ra_cosdec_mas_yr: 0.0,
            pm_dec_mas_yr: 0.0,
        });
        let cat = IndexedCatalog::from_records("four", 2000.0, &recs).unwrap();
        assert_eq!(cat.len(), 4);
        assert_eq!(cat.name(), "four");
        let c = star_vector(10f64.to_radians(), 20f64.to_radians());
        // 0.1° holds stars 1, 2 and 4 (0.094° away); 9.0 mag drops 4; order is by magnitude.
        assert_eq!(ids(&cat.cone(&c, 0.1f64.to_radians(), 9.0, 2000.0)), [2, 1]);
        assert_eq!(
            ids(&cat.cone(&c, 0.1f64.to_radians(), 10.0, 2000.0)),
            [2, 1, 4]
        );
        assert_eq!(
            ids(&cat.cone(&c, 0.3f64.to_radians(), 10.0, 2000.0)),
            [3, 2, 1, 4]
        );
        // Output buffers are appended to, not cleared.
        let mut out = cat.cone(&c, 0.01, 10.0, 2000.0);
        let before = out.len();
        cat.cone_into(&c, 0.3f64.to_radians(), 10.0, 2000.0, &mut out);
        assert_eq!(out.len(), before + 4);
        // Degenerate queries return nothing rather than panicking.
        assert!(cat.cone(&c, f64::NAN, 10.0, 2000.0).is_empty());
        assert!(cat.cone(&c, -1.0, 10.0, 2000.0).is_empty());
        assert!(cat.cone(&Vector3::zeros(), 1.0, 10.0, 2000.0).is_empty());
        // A non-unit centre is normalised.
        assert_eq!(
            ids(&cat.cone(&(c * 7.0), 0.1f64.to_radians(), 9.0, 2000.0)),
            [2, 1]
        );
    }

    /// A star moving 1"/yr north is found at its new place 100 years later and not at
    /// its old one, with the index and the reader epochs doing the bookkeeping.
    #[test]
    fn query_follows_proper_motion() {
        let rec = CatalogRecord {
            id: 9,
            ra: 1.0,
            dec: 0.5,
            mag: 4.0,
            pm_ra_cosdec_mas_yr: 0.0,
            pm_dec_mas_yr: 1000.0,
        };
        let cat = IndexedCatalog::from_records("one", 1991.25, &[rec]).unwrap();
        let old = star_vector(1.0, 0.5);
        let new = star_vector(1.0, 0.5 + 100.0 * 1000.0 * MAS);
        let r = 1.0 * 1000.0 * MAS; // 1"
        assert_eq!(ids(&cat.cone(&old, r, 12.0, 1991.25)), [9]);
        assert!(cat.cone(&old, r, 12.0, 2091.25).is_empty());
        let moved = cat.cone(&new, r, 12.0, 2091.25);
        assert_eq!(ids(&moved), [9]);
        assert!(angular_separation(&moved[0].direction, &new) < 0.01 * 1000.0 * MAS);
        let s = cat.star_by_id(9, 2091.25).unwrap();
        assert!(angular_separation(&s.direction, &new) < 0.01 * 1000.0 * MAS);
        assert!(cat.star_by_id(10, 2000.0).is_none());
    }

    #[test]
    fn bad_records_are_errors() {
        let mut rec = CatalogRecord {
            id: 1,
            ra: 0.0,
            dec: 0.0,
            mag: f64::NAN,
            pm_ra_cosdec_mas_yr: 0.0,
            pm_dec_mas_yr: 0.0,
        };
        let err = IndexedCatalog::from_records("x", 2000.0, &[rec]).unwrap_err();
        assert!(err.to_string().contains("record 0"), "{err}");
        rec.mag = 1.0;
        rec.dec = 2.0;
        assert!(IndexedCatalog::from_records("x", 2000.0, &[rec]).is_err());
        rec.dec = 0.0;
        assert!(IndexedCatalog::from_records("x", f64::NAN, &[rec]).is_err());
        let empty = IndexedCatalog::from_records("e", 2000.0, &[]).unwrap();
        assert!(empty.is_empty());
        assert!(empty.cone(&Vector3::x(), 1.0, 20.0, 2000.0).is_empty());
    }

    #[test]
    fn cells_cover_every_face_evenly() {
        let grid = CubeGrid::new(8);
        assert_eq!(grid.cell_count(), 384);
        let mut counts = vec![0usize; grid.cell_count()];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..384_000 {
            let v = random_unit(&mut rng);
            counts[grid.cell_of(&[v.x, v.y, v.z])] += 1;
        }
        let (min, max) = (*counts.iter().min().unwrap(), *counts.iter().max().unwrap());
        // Mean 1000 per cell; equal-angle cells differ in area by at most ~1.42×
        // (centre vs corner) — with Poisson noise, expect roughly 700..1300.
        assert!(min > 650 && max < 1350, "cell counts {min}..{max}");
    }
}
