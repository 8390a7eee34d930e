//! The solve of one image with no attitude prior (docs/spec.md §14.5).
//!
//! Input: the image's detections as camera-frame directions under the nominal camera model,
//! brightest first, and the detector's footprint in the nominal tangent plane. A field of view
//! that differs from the nominal one scales the tangent plane: the true plane coordinates are
//! `k · (x/z, y/z)` of the nominal directions.
//!
//! 1. 4-sets of the `pattern_stars` brightest detections, the brightest sets first (every set
//!    of the first four, then those with the fifth, …), each looked up in the hash table with
//!    its five edge ratios ± `ratio_tolerance` (every bin the interval touches);
//! 2. per candidate catalog pattern: `k` from the largest edge (catalog angle against the
//!    image's), which must give a field of view within the range; the rotation by Wahba from
//!    the four pairs (canonical order; all 24 orders when the order is ambiguous), accepted
//!    when each pair agrees within the match radius (or the ratio tolerance of the edge);
//! 3. verification: the database's stars predicted on the detector are matched, one to one,
//!    to the `verify_stars` brightest detections within the match radius; the false-match
//!    probability (`verify`) times the hypotheses verified so far must be at most
//!    `false_match_threshold`. The first hypothesis that passes is refined — Wahba and `k`
//!    from all its matches, matched again, three times — and returned.

use std::time::{Duration, Instant};

use nalgebra::{Matrix3, Vector2, Vector3};
use navcal_catalogs::angular_separation;
use navcal_estimator::AttitudeProfile;

use crate::db::Database;
use crate::pattern::{self, unfine};
use crate::verify::binomial_tail;

/// The detector's footprint in the nominal tangent plane `(x/z, y/z)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
}

impl Field {
    /// Horizontal field of view, rad, when the plane is scaled by `k`.
    pub fn fov_x(&self, k: f64) -> f64 {
        (k * self.x_max).atan() - (k * self.x_min).atan()
    }

    /// The largest boresight-to-corner angle, rad, at scale `k`.
    pub fn corner_angle(&self, k: f64) -> f64 {
        let r = self
            .x_min
            .abs()
            .max(self.x_max.abs())
            .hypot(self.y_min.abs().max(self.y_max.abs()));
        (k * r).atan()
    }

    fn contains(&self, q: &Vector2<f64>) -> bool {
        q.x >= self.x_min && q.x <= self.x_max && q.y >= self.y_min && q.y <= self.y_max
    }

    fn area(&self) -> f64 {
        (self.x_max - self.x_min) * (self.y_max - self.y_min)
    }
}

/// Settings of a solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveParams {
    /// Range of the horizontal field of view a solution may have, degrees.
    pub fov_min_deg: f64,
    pub fov_max_deg: f64,
    /// Brightest detections whose 4-sets are looked up.
    pub pattern_stars: usize,
    /// Brightest detections a hypothesis is verified against.
    pub verify_stars: usize,
    /// Largest difference of an edge ratio between image and catalog.
    pub ratio_tolerance: f64,
    /// Match radius of the verification, rad (in the nominal plane).
    pub match_radius: f64,
    /// Largest false-match probability accepted.
    pub false_match_threshold: f64,
    /// Hypotheses verified before the image is given up.
    pub max_hypotheses: usize,
}

impl SolveParams {
    /// Defaults for a database's field-of-view range and a match radius.
    pub fn for_range(fov_min_deg: f64, fov_max_deg: f64, match_radius: f64) -> Self {
        Self {
            fov_min_deg,
            fov_max_deg,
            pattern_stars: 14,
            verify_stars: 50,
            ratio_tolerance: 0.01,
            match_radius,
            false_match_threshold: 1e-9,
            max_hypotheses: 5000,
        }
    }
}

/// An attitude found with no prior.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Inertial → camera frame: a detection's true direction `b ≈ R v`.
    pub rotation: Matrix3<f64>,
    /// Tangent-plane scale: the true plane coordinates are `k` times the nominal ones (the
    /// true focal length is the nominal one divided by `k`).
    pub scale: f64,
    /// Horizontal field of view, degrees.
    pub fov_deg: f64,
    /// `(detection, star-table index)` of the verified matches.
    pub matches: Vec<(usize, u32)>,
    /// Catalog stars predicted on the detector.
    pub predicted: usize,
    /// Probability that a wrong attitude matches this many stars (Bonferroni over the
    /// hypotheses verified).
    pub false_match_probability: f64,
    /// RMS angle between the matched detections and their stars, rad.
    pub rms_rad: f64,
}

/// Why an image was not solved.
#[derive(Clone, Debug, PartialEq)]
pub enum Unsolved {
    TooFewStars { stars: usize },
    NoMatch { best_probability: f64 },
}

impl std::fmt::Display for Unsolved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooFewStars { stars } => {
                write!(f, "lost in space: {stars} detections, a pattern needs 4")
            }
            Self::NoMatch { best_probability } if *best_probability < 1.0 => write!(
                f,
                "lost in space: no pattern verified (best false-match probability {best_probability:.2e})"
            ),
            Self::NoMatch { .. } => write!(f, "lost in space: no pattern matched"),
        }
    }
}

/// What a solve did.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOutcome {
    pub result: Result<Solution, Unsolved>,
    /// Image 4-sets looked up.
    pub patterns_tried: usize,
    /// Hypotheses verified.
    pub hypotheses: usize,
    pub elapsed: Duration,
}

fn scaled(p: &Vector2<f64>, k: f64) -> Vector3<f64> {
    Vector3::new(k * p.x, k * p.y, 1.0).normalize()
}

fn wahba(pairs: impl Iterator<Item = (Vector3<f64>, Vector3<f64>)>) -> Option<Matrix3<f64>> {
    let mut prof = AttitudeProfile::new();
    for (b, v) in pairs {
        prof.add(b.into(), v.into(), 1.0);
    }
    let sol = prof.solve().ok()?;
    (sol.singular_values[1] > 1e-12 * sol.singular_values[0]).then_some(sol.rotation)
}

/// The verification of `(r, k)`: unique matches `(detection, star)` within the radius, and
/// the stars predicted on the detector.
struct Verified {
    matches: Vec<(usize, u32)>,
    predicted: usize,
}

fn verify(
    db: &Database,
    plane: &[Vector2<f64>],
    field: &Field,
    r: &Matrix3<f64>,
    k: f64,
    radius: f64,
) -> Verified {
    let boresight = r.transpose() * Vector3::z();
    let mut predicted: Vec<(u32, Vector2<f64>)> = Vec::new();
    db.cone(&boresight, field.corner_angle(k) + radius, |i, v| {
        let u = r * v;
        if u.z > 1e-6 {
            let q = Vector2::new(u.x / u.z, u.y / u.z) / k;
            if field.contains(&q) {
                predicted.push((i, q));
            }
        }
    });
    let r2 = radius * radius;
    let mut close: Vec<(f64, usize, u32)> = Vec::new();
    for (i, q) in &predicted {
        for (d, p) in plane.iter().enumerate() {
            let e = (p - q).norm_squared();
            if e <= r2 {
                close.push((e, d, *i));
            }
        }
    }
    close.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut det_used = vec![false; plane.len()];
    let mut matches: Vec<(usize, u32)> = Vec::new();
    for (_, d, i) in close {
        if det_used[d] || matches.iter().any(|m| m.1 == i) {
            continue;
        }
        det_used[d] = true;
        matches.push((d, i));
    }
    matches.sort_unstable();
    Verified {
        matches,
        predicted: predicted.len(),
    }
}

/// The probability that `v` is a chance match, for one hypothesis.
fn chance(v: &Verified, field: &Field, detections: usize, radius: f64) -> f64 {
    let p = (detections as f64 * std::f64::consts::PI * radius * radius / field.area()).min(1.0);
    binomial_tail(
        v.predicted.saturating_sub(4),
        v.matches.len().saturating_sub(4),
        p,
    )
}

const ORDERS: [[usize; 4]; 24] = {
    let mut out = [[0; 4]; 24];
    let mut n = 0;
    let mut a = 0;
    while a < 4 {
        let mut b = 0;
        while b < 4 {
            let mut c = 0;
            while c < 4 {
                if a != b && a != c && b != c && a + b + c >= 3 && a + b + c <= 6 {
                    let d = 6 - a - b - c;
                    if d != a && d != b && d != c {
                        out[n] = [a, b, c, d];
                        n += 1;
                    }
                }
                c += 1;
            }
            b += 1;
        }
        a += 1;
    }
    out
};

/// Solves one image: `dirs` are its detections' nominal camera-frame directions, brightest
/// first; `field` the detector's nominal footprint.
pub fn solve(db: &Database, dirs: &[Vector3<f64>], field: &Field, p: &SolveParams) -> SolveOutcome {
    let start = Instant::now();
    let mut out = SolveOutcome {
        result: Err(Unsolved::NoMatch {
            best_probability: 1.0,
        }),
        patterns_tried: 0,
        hypotheses: 0,
        elapsed: Duration::ZERO,
    };
    let usable: Vec<usize> = (0..dirs.len()).filter(|&i| dirs[i].z > 1e-6).collect();
    if usable.len() < 4 {
        out.result = Err(Unsolved::TooFewStars {
            stars: usable.len(),
        });
        out.elapsed = start.elapsed();
        return out;
    }
    let plane_all: Vec<Vector2<f64>> = usable
        .iter()
        .map(|&i| Vector2::new(dirs[i].x / dirs[i].z, dirs[i].y / dirs[i].z))
        .collect();
    let nv = plane_all.len().min(p.verify_stars.max(4));
    let top = plane_all.len().min(p.pattern_stars.max(4));
    let solver = Solver {
        db,
        field,
        p,
        plane_all: &plane_all,
        plane: &plane_all[..nv],
    };
    let mut best_probability: f64 = 1.0;
    let mut candidates: Vec<u64> = Vec::new();
    'search: for idx in brightest_sets_first(top) {
        let nominal = idx.map(|i| scaled(&plane_all[i], 1.0));
        let sh = pattern::shape([&nominal[0], &nominal[1], &nominal[2], &nominal[3]]);
        if sh.largest < 8.0 * p.match_radius {
            continue;
        }
        out.patterns_tried += 1;
        solver.lookup(&sh, &mut candidates);
        for &s in &candidates {
            let Some((r, k)) = solver.hypothesis(s, idx, &sh) else {
                continue;
            };
            out.hypotheses += 1;
            let v = verify(db, solver.plane, field, &r, k, p.match_radius);
            let prob = (chance(&v, field, nv, p.match_radius) * out.hypotheses as f64).min(1.0);
            best_probability = best_probability.min(prob);
            if prob <= p.false_match_threshold {
                let mut sol = solver.refine(r, k, v, out.hypotheses);
                for m in &mut sol.matches {
                    m.0 = usable[m.0];
                }
                out.result = Ok(sol);
                break 'search;
            }
            if out.hypotheses >= p.max_hypotheses {
                break 'search;
            }
        }
    }
    if out.result.is_err() {
        out.result = Err(Unsolved::NoMatch { best_probability });
    }
    out.elapsed = start.elapsed();
    out
}

/// The 4-sets of the `top` brightest detections, the brightest sets first: every set of the
/// first four, then those with the fifth, …
fn brightest_sets_first(top: usize) -> impl Iterator<Item = [usize; 4]> {
    (3..top).flat_map(|last| {
        (0..last).flat_map(move |a| {
            (a + 1..last).flat_map(move |b| (b + 1..last).map(move |c| [a, b, c, last]))
        })
    })
}

/// What the search of one image shares.
struct Solver<'a> {
    db: &'a Database,
    field: &'a Field,
    p: &'a SolveParams,
    /// Every usable detection in the nominal plane, brightest first.
    plane_all: &'a [Vector2<f64>],
    /// The brightest of them, verified against.
    plane: &'a [Vector2<f64>],
}

impl Solver<'_> {
    /// The slots of the catalog patterns within the ratio tolerance of `sh`, into
    /// `candidates`: every slot of every key the ratio intervals touch.
    fn lookup(&self, sh: &pattern::Shape, candidates: &mut Vec<u64>) {
        let db = self.db;
        let bins = db.header().pattern_bins;
        let slots = db.slot_count();
        let tol = self.p.ratio_tolerance;
        let lo = sh.ratios.map(|r| pattern::bin(r - tol, bins));
        let hi = sh.ratios.map(|r| pattern::bin(r + tol, bins));
        candidates.clear();
        let mut key = lo;
        loop {
            let mut s = pattern::slot_of(&key, bins, slots);
            loop {
                let slot = db.slot(s);
                if slot.stars[0] == crate::db::EMPTY {
                    break;
                }
                let near = (0..5).all(|j| (unfine(slot.ratios[j]) - sh.ratios[j]).abs() <= tol);
                if near && !candidates.contains(&s) {
                    candidates.push(s);
                }
                s = (s + 1) % slots;
            }
            // Next key of the box lo..=hi.
            let mut j = 0;
            while j < 5 {
                if key[j] < hi[j] {
                    key[j] += 1;
                    break;
                }
                key[j] = lo[j];
                j += 1;
            }
            if j == 5 {
                break;
            }
        }
    }

    /// The attitude and scale `(R, k)` that map the image 4-set `idx` (shape `sh`) onto the
    /// catalog pattern of slot `s`, when the field of view is in range and every pair agrees.
    fn hypothesis(
        &self,
        s: u64,
        idx: [usize; 4],
        sh: &pattern::Shape,
    ) -> Option<(Matrix3<f64>, f64)> {
        let (p, plane_all) = (self.p, self.plane_all);
        let slot = self.db.slot(s);
        if slot
            .stars
            .iter()
            .any(|&i| u64::from(i) >= self.db.header().star_count)
        {
            return None;
        }
        let cat = slot.stars.map(|i| self.db.star(i));
        let img = sh.order.map(|o| idx[o]);
        let (k, ce) = self.scale(&cat, &img);
        let fov = self.field.fov_x(k);
        let (fmin, fmax) = (p.fov_min_deg.to_radians(), p.fov_max_deg.to_radians());
        if !(k.is_finite() && fov >= fmin && fov <= fmax) {
            return None;
        }
        let tol = p.ratio_tolerance;
        let allowed = (2.0 * p.match_radius * k).max(tol * ce);
        let fit = |order: &[usize; 4]| {
            let b: [Vector3<f64>; 4] =
                std::array::from_fn(|j| scaled(&plane_all[img[order[j]]], k));
            let r = wahba((0..4).map(|j| (b[j], cat[j])))?;
            let worst = (0..4)
                .map(|j| angular_separation(&b[j], &(r * cat[j])))
                .fold(0.0, f64::max);
            Some((r, worst))
        };
        let mut r = fit(&[0, 1, 2, 3]).filter(|x| x.1 <= allowed).map(|x| x.0);
        if r.is_none() && sh.order_margin < 2.0 * tol * sh.largest {
            r = ORDERS
                .iter()
                .filter_map(fit)
                .filter(|x| x.1 <= allowed)
                .min_by(|x, y| x.1.total_cmp(&y.1))
                .map(|x| x.0);
        }
        r.map(|r| (r, k))
    }

    /// The scale `k` that makes the image's edge between the stars of the catalog pattern's
    /// largest edge as long as it, with that edge's length `ce` (rad).
    fn scale(&self, cat: &[Vector3<f64>; 4], img: &[usize; 4]) -> (f64, f64) {
        let (mut ci, mut cj, mut ce) = (0, 1, 0.0);
        for (x, y) in pattern::EDGES {
            let e = angular_separation(&cat[x], &cat[y]);
            if e > ce {
                (ci, cj, ce) = (x, y, e);
            }
        }
        let (pi, pj) = (&self.plane_all[img[ci]], &self.plane_all[img[cj]]);
        let mut k = ce / angular_separation(&scaled(pi, 1.0), &scaled(pj, 1.0));
        for _ in 0..3 {
            k *= ce / angular_separation(&scaled(pi, k), &scaled(pj, k));
        }
        (k, ce)
    }

    fn refine(
        &self,
        mut r: Matrix3<f64>,
        mut k: f64,
        mut v: Verified,
        hypotheses: usize,
    ) -> Solution {
        let (db, plane, field, p) = (self.db, self.plane, self.field, self.p);
        // The four pattern stars fix k and the roll only roughly: each round fits to the
        // matches within a radius widened from the best solution so far (so stars near the
        // border join the fit), and the fit is kept when it matches at least as many within
        // the verification radius.
        for widen in [3.0, 2.0, 1.5, 1.0, 1.0] {
            let wide = verify(db, plane, field, &r, k, widen * p.match_radius);
            let pairs: Vec<(Vector2<f64>, Vector3<f64>)> = wide
                .matches
                .iter()
                .map(|&(d, i)| (plane[d], db.star(i)))
                .collect();
            let Some(r2) = wahba(pairs.iter().map(|(q, s)| (scaled(q, k), *s))) else {
                continue;
            };
            // k by least squares in the plane: the predicted plane point against k · nominal.
            let (mut num, mut den) = (0.0, 0.0);
            for (q, s) in &pairs {
                let u = r2 * s;
                let t = Vector2::new(u.x / u.z, u.y / u.z);
                num += t.dot(q);
                den += q.norm_squared();
            }
            let k2 = if den > 0.0 { num / den } else { k };
            let v2 = verify(db, plane, field, &r2, k2, p.match_radius);
            if v2.matches.len() >= v.matches.len() {
                (r, k, v) = (r2, k2, v2);
            }
        }
        let ss: f64 = v
            .matches
            .iter()
            .map(|&(d, i)| angular_separation(&scaled(&plane[d], k), &(r * db.star(i))).powi(2))
            .sum();
        let prob = (chance(&v, field, plane.len(), p.match_radius) * hypotheses as f64).min(1.0);
        Solution {
            rotation: r,
            scale: k,
            fov_deg: field.fov_x(k).to_degrees(),
            rms_rad: (ss / v.matches.len().max(1) as f64).sqrt(),
            predicted: v.predicted,
            matches: v.matches,
            false_match_probability: prob,
        }
    }
}
