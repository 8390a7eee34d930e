//! Building a database from a catalog (docs/spec.md §14.5, `navcal lis-db build`).
//!
//! The patterns an image can show depend on its field of view, so they are made at several
//! scales: `F = fov_max, fov_max/1.5, …` down to `fov_min`. At each scale (cedar-solve's
//! "lattice fields") the sky is covered by circles of radius `0.35·F` whose centres are
//! `0.35·F` apart — a circle that fits on a 4:3 detector of that field — and every 4-set of
//! the 8 brightest stars of each circle is a pattern (70 per circle, each 4-set stored once).
//! An image of field `F' ∈ [F, 1.5 F]` contains whole circles, whose brightest stars are among
//! its brightest detections, so some 4-set of those is in the table. Before that, at each
//! scale a star closer than `0.05·F` to a brighter one is dropped (a double the image may
//! merge). Verification stars — the
//! star table a solution is checked against — are the catalog thinned at `0.04·fov_min`,
//! about 400 per smallest field, plus every pattern star.
//!
//! A region (a cap of the sky) restricts the database to it: for experiments with narrow
//! fields, where a full-sky table at a faint magnitude limit would be very large.

use std::collections::HashSet;

use nalgebra::Vector3;
use navcal_catalogs::{Catalog, CatalogStar};

use crate::db::{
    ra_dec_deg, CellLayout, Contents, Database, DbHeader, Region, Slot, FORMAT_VERSION,
    MAX_CELL_DEG, MIN_CELL_DEG,
};
use crate::grid::SphereGrid;
use crate::pattern::{self, fine};
use crate::LisError;

/// Thinning separation of pattern stars (close doubles, which an image may not resolve or
/// centroid well), in units of the scale's field of view.
pub const PATTERN_SEPARATION: f64 = 0.05;
/// Radius of a lattice field, in units of the scale's field of view: a circle that fits on
/// a 4:3 detector of that field.
pub const FIELD_RADIUS: f64 = 0.35;
/// Spacing of the lattice field centres, in units of the scale's field of view.
pub const FIELD_SPACING: f64 = 0.35;
/// The brightest pattern stars of a lattice field whose 4-sets are patterns.
pub const STARS_PER_FIELD: usize = 8;
/// Ratio of consecutive pattern scales.
pub const SCALE_STEP: f64 = 1.5;
/// Thinning separation of verification stars, in units of the smallest field of view.
pub const VERIFY_SEPARATION: f64 = 0.04;

/// The epochs a database may be built for, Julian years: a century around the catalogs'
/// epochs (Hipparcos 1991.25, Gaia 2016), beyond which linear proper motion is no model.
pub const EPOCH_RANGE_JYEAR: (f64, f64) = (1900.0, 2200.0);

/// What a database is built for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildParams {
    /// Range of the fields of view (horizontal, degrees) the database solves.
    pub fov_min_deg: f64,
    pub fov_max_deg: f64,
    /// Faintest catalog magnitude used.
    pub mag_limit: f64,
    /// Epoch of the star positions, Julian years.
    pub epoch_jyear: f64,
    pub region: Option<Region>,
    /// Bins per unit of edge ratio in the hash key.
    pub pattern_bins: u32,
}

impl Default for BuildParams {
    fn default() -> Self {
        Self {
            fov_min_deg: 10.0,
            fov_max_deg: 20.0,
            mag_limit: 7.0,
            epoch_jyear: 2016.0,
            region: None,
            pattern_bins: 50,
        }
    }
}

impl BuildParams {
    /// The pattern scales, degrees, largest first.
    pub fn scales(&self) -> Vec<f64> {
        let mut out = vec![self.fov_max_deg];
        let mut f = self.fov_max_deg;
        while f > self.fov_min_deg * 1.0001 {
            f = (f / SCALE_STEP).max(self.fov_min_deg);
            out.push(f);
        }
        out
    }

    /// Refuses a parameter out of range (NaN included: every comparison with it is false).
    fn check(&self) -> Result<(), LisError> {
        let bad = |m: String| Err(LisError::Parameter(m));
        if !(self.fov_min_deg > 0.0
            && self.fov_min_deg <= self.fov_max_deg
            && self.fov_max_deg <= 60.0)
        {
            return bad(format!(
                "the field-of-view range {}..{} deg must satisfy 0 < MIN <= MAX <= 60",
                self.fov_min_deg, self.fov_max_deg
            ));
        }
        if !(-30.0..=30.0).contains(&self.mag_limit) {
            return bad(format!(
                "the magnitude limit must be a number in [-30, 30], got {}",
                self.mag_limit
            ));
        }
        if !(EPOCH_RANGE_JYEAR.0..=EPOCH_RANGE_JYEAR.1).contains(&self.epoch_jyear) {
            return bad(format!(
                "the epoch must be a Julian year in [{}, {}] (proper motions are propagated from the catalog's epoch), got {}",
                EPOCH_RANGE_JYEAR.0, EPOCH_RANGE_JYEAR.1, self.epoch_jyear
            ));
        }
        if !(2..=255).contains(&self.pattern_bins) {
            return bad(format!(
                "pattern bins must be in 2..=255, got {}",
                self.pattern_bins
            ));
        }
        if let Some(r) = self.region {
            if !(r.radius_deg > 0.0
                && r.radius_deg < 180.0
                && r.dec_deg.abs() <= 90.0
                && (0.0..=360.0).contains(&r.ra_deg))
            {
                return bad(format!(
                    "region right ascension must be in [0, 360] deg, declination in [-90, 90] and radius in (0, 180), got RA {} dec {} radius {}",
                    r.ra_deg, r.dec_deg, r.radius_deg
                ));
            }
        }
        Ok(())
    }
}

/// Indices of `stars` (brightest first) kept when no two may be closer than `sep` rad.
fn thin(stars: &[CatalogStar], sep: f64) -> Vec<usize> {
    let mut grid = SphereGrid::new(sep);
    let cos_sep = sep.cos();
    let mut kept = Vec::new();
    for (i, s) in stars.iter().enumerate() {
        let mut free = true;
        grid.around(&s.direction, |j| {
            free = stars[kept_index(&kept, j)].direction.dot(&s.direction) < cos_sep;
            free
        });
        if free {
            grid.insert(&s.direction, kept.len() as u32);
            kept.push(i);
        }
    }
    kept
}

fn kept_index(kept: &[usize], j: u32) -> usize {
    kept[j as usize]
}

fn radius_of_region(p: &BuildParams) -> f64 {
    p.region
        .map_or(std::f64::consts::PI, |r| r.radius_deg.to_radians())
}

/// Centres of lattice fields `step` rad apart covering the cap of `radius` around `center`:
/// declination rings `step` apart, each cut every `step` of arc.
fn lattice(center: &Vector3<f64>, radius: f64, step: f64) -> Vec<Vector3<f64>> {
    let rings = (std::f64::consts::PI / step).ceil() as usize;
    let mut out = Vec::new();
    let cos_r = (radius + step).min(std::f64::consts::PI).cos();
    for i in 0..=rings {
        let dec = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / rings as f64;
        let n = ((std::f64::consts::TAU * dec.cos() / step).ceil() as usize).max(1);
        // Alternate rings are shifted by half a step, as a hexagonal lattice.
        let shift = if i % 2 == 0 { 0.0 } else { 0.5 };
        for j in 0..n {
            let ra = std::f64::consts::TAU * (j as f64 + shift) / n as f64;
            let v = Vector3::new(dec.cos() * ra.cos(), dec.cos() * ra.sin(), dec.sin());
            if v.dot(center) >= cos_r {
                out.push(v);
            }
        }
    }
    out
}

/// Builds the database of `catalog` for `p` (in memory; [`Database::write`] stores it).
pub fn build_database(catalog: &dyn Catalog, p: &BuildParams) -> Result<Database, LisError> {
    p.check()?;
    let (center, radius) = match p.region {
        Some(r) => (r.center(), r.radius_deg.to_radians()),
        None => (Vector3::z(), std::f64::consts::PI),
    };
    let stars = catalog.cone(&center, radius, p.mag_limit, p.epoch_jyear);
    if stars.len() < 4 {
        return Err(LisError::Parameter(format!(
            "catalog {} has {} stars brighter than magnitude {} in the region: a pattern needs 4",
            catalog.name(),
            stars.len(),
            p.mag_limit
        )));
    }
    let scales = p.scales();
    let verify = thin(&stars, (VERIFY_SEPARATION * p.fov_min_deg).to_radians());
    let pattern_sets: Vec<Vec<usize>> = scales
        .iter()
        .map(|f| thin(&stars, (PATTERN_SEPARATION * f).to_radians()))
        .collect();
    let cell_deg = (0.5 * p.fov_min_deg).clamp(MIN_CELL_DEG, MAX_CELL_DEG);
    let table = StarTable::new(&stars, &verify, &pattern_sets, cell_deg);

    let mut maker = PatternMaker {
        stars: &stars,
        table_index: &table.table_index,
        seen: HashSet::new(),
        patterns: Vec::new(),
    };
    for (set, f) in pattern_sets.iter().zip(&scales) {
        maker.add_scale(set, *f, &center, radius_of_region(p));
    }
    let patterns = maker.patterns;
    if patterns.is_empty() {
        return Err(LisError::Parameter(format!(
            "no pattern: catalog {} has too few stars brighter than magnitude {} for fields of {}..{} deg",
            catalog.name(),
            p.mag_limit,
            p.fov_min_deg,
            p.fov_max_deg
        )));
    }
    let slots = hash_slots(&patterns, p.pattern_bins);
    let header = DbHeader {
        version: FORMAT_VERSION,
        fov_min_deg: p.fov_min_deg,
        fov_max_deg: p.fov_max_deg,
        mag_limit: p.mag_limit,
        epoch_jyear: p.epoch_jyear,
        region: p.region,
        cell_deg,
        pattern_bins: p.pattern_bins,
        scales: scales.len() as u32,
        star_count: table.stars.len() as u64,
        band_count: table.layout.band_count,
        cell_count: table.cell_count as u64,
        slot_count: slots.len() as u64,
        pattern_count: patterns.len() as u64,
        catalog_name: catalog.name().to_string(),
        catalog_star_count: catalog.len() as u64,
    };
    let contents = Contents {
        header,
        stars: table.stars,
        band_starts: table.band_starts,
        cell_starts: table.cell_starts,
        slots,
    };
    Database::from_contents(
        &contents,
        &format!("<database built from {}>", catalog.name()),
    )
}

/// The star table: the union of the verification and pattern stars, sorted by cell so a
/// cone query reads whole cells.
struct StarTable {
    layout: CellLayout,
    band_starts: Vec<u32>,
    cell_count: usize,
    cell_starts: Vec<u32>,
    stars: Vec<(Vector3<f64>, f32, u64)>,
    /// Row of each catalog star in the table, `u32::MAX` when not in it.
    table_index: Vec<u32>,
}

impl StarTable {
    fn new(
        stars: &[CatalogStar],
        verify: &[usize],
        pattern_sets: &[Vec<usize>],
        cell_deg: f64,
    ) -> Self {
        let layout = CellLayout::new(cell_deg);
        let mut band_starts = vec![0u32];
        for &n in &layout.bins {
            band_starts.push(band_starts.last().unwrap() + n);
        }
        let cell_count = *band_starts.last().unwrap() as usize;
        let cell_of = |v: &Vector3<f64>| {
            let (ra, dec) = ra_dec_deg(v);
            let band = layout.band_of(dec);
            band_starts[band as usize] + layout.bin_of(band, ra)
        };
        let mut used: Vec<usize> = verify
            .iter()
            .chain(pattern_sets.iter().flatten())
            .copied()
            .collect::<HashSet<usize>>()
            .into_iter()
            .collect();
        used.sort_by_key(|&i| (cell_of(&stars[i].direction), i));
        let mut table_index = vec![u32::MAX; stars.len()];
        for (t, &i) in used.iter().enumerate() {
            table_index[i] = t as u32;
        }
        let mut cell_starts = vec![0u32; cell_count + 1];
        for &i in &used {
            cell_starts[cell_of(&stars[i].direction) as usize + 1] += 1;
        }
        for k in 0..cell_count {
            cell_starts[k + 1] += cell_starts[k];
        }
        let table: Vec<(Vector3<f64>, f32, u64)> = used
            .iter()
            .map(|&i| (stars[i].direction, stars[i].mag as f32, stars[i].id))
            .collect();
        Self {
            layout,
            band_starts,
            cell_count,
            cell_starts,
            stars: table,
            table_index,
        }
    }
}

/// The patterns of every scale, each 4-set of table stars once.
struct PatternMaker<'a> {
    stars: &'a [CatalogStar],
    table_index: &'a [u32],
    /// Sorted table rows of every pattern made so far.
    seen: HashSet<[u32; 4]>,
    patterns: Vec<Slot>,
}

impl PatternMaker<'_> {
    /// The patterns of the scale of field `f` (degrees), whose pattern stars are `set`, over
    /// the lattice fields covering the cap of `region_radius` around `center`.
    fn add_scale(&mut self, set: &[usize], f: f64, center: &Vector3<f64>, region_radius: f64) {
        let stars = self.stars;
        let radius = (FIELD_RADIUS * f).to_radians();
        let cos_r = radius.cos();
        let mut grid = SphereGrid::new(radius);
        for (k, &i) in set.iter().enumerate() {
            grid.insert(&stars[i].direction, k as u32);
        }
        let mut field: Vec<usize> = Vec::new();
        for c in lattice(center, region_radius, (FIELD_SPACING * f).to_radians()) {
            field.clear();
            grid.around(&c, |k| {
                if stars[set[k as usize]].direction.dot(&c) >= cos_r {
                    field.push(k as usize);
                }
                true
            });
            // The set is brightest first, so its indices are too.
            field.sort_unstable();
            field.truncate(STARS_PER_FIELD);
            self.add_field(set, &field);
        }
    }

    /// Every 4-set of the stars `field` (indices into `set`) not made before.
    fn add_field(&mut self, set: &[usize], field: &[usize]) {
        let n = field.len();
        for a in 0..n {
            for b in a + 1..n {
                for c in b + 1..n {
                    for d in c + 1..n {
                        let ks = [field[a], field[b], field[c], field[d]];
                        let members = ks.map(|k| self.table_index[set[k]]);
                        let mut sorted = members;
                        sorted.sort_unstable();
                        if !self.seen.insert(sorted) {
                            continue;
                        }
                        let v = ks.map(|k| &self.stars[set[k]].direction);
                        let sh = pattern::shape(v);
                        self.patterns.push(Slot {
                            stars: sh.order.map(|o| members[o]),
                            ratios: sh.ratios.map(fine),
                        });
                    }
                }
            }
        }
    }
}

/// The hash table of `patterns`: open addressing with linear probing, at most half full.
fn hash_slots(patterns: &[Slot], bins: u32) -> Vec<Slot> {
    let slot_count = (2 * patterns.len() as u64 + 1).max(16);
    let mut slots = vec![Slot::EMPTY; slot_count as usize];
    for s in patterns {
        let ratios = s.ratios.map(pattern::unfine);
        let mut k = pattern::slot_of(&pattern::key(&ratios, bins), bins, slot_count);
        while slots[k as usize].stars[0] != crate::db::EMPTY {
            k = (k + 1) % slot_count;
        }
        slots[k as usize] = *s;
    }
    slots
}
