//! One image's rotation without trusting its prior (docs/spec.md §14.4): the angular
//! distance of a pair of detections does not depend on the attitude, so each pair of the
//! brightest detections is matched to the catalog pairs of the image's cone with the same
//! separation; each such match, in either order, fixes a rotation `R` (`b ≈ R u`, `b` the
//! detection's camera-frame direction, `u` the star's predicted one), found with the
//! estimator's Wahba solver. A rotation is scored by how many detections then land within
//! the tolerance of a catalog star (uniquely), refined by Wahba over those matches and
//! scored again. The best rotation is accepted only when it matches at least `min_stars`
//! detections and no other solution (sharing fewer than two identities with it) matches as
//! many; otherwise the image is not identified — never guessed.

use nalgebra::{Matrix3, Rotation3, Vector3};
use navcal_catalogs::angular_separation;
use navcal_estimator::AttitudeProfile;

use super::sky::Sky;

/// What the pattern match needs.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SolveParams {
    /// Match tolerance, rad.
    pub tol: f64,
    /// Largest rotation the prior may be off by, rad.
    pub max_rotation: f64,
    pub min_stars: usize,
    /// Detections used to form pairs (the brightest).
    pub pattern_stars: usize,
}

/// A rotation and the detections it identifies.
#[derive(Clone, Debug)]
pub(crate) struct Hypothesis {
    pub rotation: Matrix3<f64>,
    /// `(detection, star)` indices, unique both ways.
    pub matches: Vec<(usize, usize)>,
    /// RMS angular residual of the matches, rad.
    pub rms: f64,
}

/// Why an image could not be solved on its own.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Unsolved {
    TooFewDetections { detections: usize },
    NoPattern { best: usize },
    Ambiguous { matched: usize },
}

impl std::fmt::Display for Unsolved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooFewDetections { detections } => {
                write!(
                    f,
                    "too few detections to identify on its own ({detections})"
                )
            }
            Self::NoPattern { best } => write!(
                f,
                "no rotation within the prior error matches enough detections (best {best})"
            ),
            Self::Ambiguous { matched } => write!(
                f,
                "ambiguous: two different rotations each match {matched} detections"
            ),
        }
    }
}

/// The unique matches of the detection directions `dirs` under rotation `r`.
pub(crate) fn match_under(
    sky: &Sky,
    dirs: &[Vector3<f64>],
    r: &Matrix3<f64>,
    tol: f64,
) -> Hypothesis {
    let rt = r.transpose();
    let mut by_star: Vec<(usize, usize, f64)> = Vec::with_capacity(dirs.len());
    for (d, b) in dirs.iter().enumerate() {
        if let Some((k, dist)) = sky.nearest(&(rt * b), tol) {
            match by_star.iter_mut().find(|m| m.1 == k) {
                Some(m) if dist < m.2 => *m = (d, k, dist),
                Some(_) => {}
                None => by_star.push((d, k, dist)),
            }
        }
    }
    let rms = if by_star.is_empty() {
        0.0
    } else {
        (by_star.iter().map(|m| m.2 * m.2).sum::<f64>() / by_star.len() as f64).sqrt()
    };
    by_star.sort_by_key(|m| m.0);
    Hypothesis {
        rotation: *r,
        matches: by_star.iter().map(|m| (m.0, m.1)).collect(),
        rms,
    }
}

/// Wahba's rotation of matched pairs (`b ≈ R u`); `None` when they do not fix one.
pub(crate) fn wahba(
    pairs: impl Iterator<Item = (Vector3<f64>, Vector3<f64>)>,
) -> Option<Matrix3<f64>> {
    let mut p = AttitudeProfile::new();
    for (b, u) in pairs {
        p.add(b.into(), u.into(), 1.0);
    }
    let sol = p.solve().ok()?;
    // Two pairs fix a rotation only when the second singular value is not zero.
    (sol.singular_values[1] > 1e-12 * sol.singular_values[0]).then_some(sol.rotation)
}

/// Rotation angle of `r`, rad.
pub(crate) fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    Rotation3::from_matrix_unchecked(*r).angle()
}

fn refine(sky: &Sky, dirs: &[Vector3<f64>], h: Hypothesis, tol: f64) -> Hypothesis {
    let mut h = h;
    for _ in 0..2 {
        let Some(r) = wahba(h.matches.iter().map(|&(d, k)| (dirs[d], sky.predicted[k]))) else {
            break;
        };
        let next = match_under(sky, dirs, &r, tol);
        if next.matches.len() < h.matches.len() {
            break;
        }
        let same = next.matches == h.matches;
        h = next;
        if same {
            break;
        }
    }
    h
}

/// Solves one image: `dirs` are its detections' camera-frame directions, `brightness` their
/// fluxes (pairs are formed from the brightest).
pub(crate) fn solve_image(
    sky: &mut Sky,
    dirs: &[Vector3<f64>],
    brightness: &[f64],
    p: &SolveParams,
) -> Result<Hypothesis, Unsolved> {
    let n = dirs.len();
    if n < p.min_stars.max(2) {
        return Err(Unsolved::TooFewDetections { detections: n });
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| brightness[b].total_cmp(&brightness[a]).then(a.cmp(&b)));
    order.truncate(p.pattern_stars.max(2));
    let max_sep = order
        .iter()
        .flat_map(|&a| order.iter().map(move |&b| (a, b)))
        .map(|(a, b)| angular_separation(&dirs[a], &dirs[b]))
        .fold(0.0, f64::max);
    let pair_tol = 2.0 * p.tol;
    sky.build_pairs(max_sep + pair_tol);

    let mut found: Vec<Hypothesis> = Vec::new();
    let mut best_count = 0usize;
    for (ia, &a) in order.iter().enumerate() {
        for &b in &order[ia + 1..] {
            let sep = angular_separation(&dirs[a], &dirs[b]);
            if sep < 4.0 * p.tol {
                // Too close to fix the roll about them.
                continue;
            }
            for &(_, i, j) in sky.pairs_near(sep, pair_tol) {
                for (x, y) in [(i as usize, j as usize), (j as usize, i as usize)] {
                    let Some(r) = wahba(
                        [(dirs[a], sky.predicted[x]), (dirs[b], sky.predicted[y])].into_iter(),
                    ) else {
                        continue;
                    };
                    if rotation_angle(&r) > p.max_rotation {
                        continue;
                    }
                    let h = match_under(sky, dirs, &r, p.tol);
                    if h.matches.len() < 3.min(p.min_stars) {
                        continue;
                    }
                    let h = refine(sky, dirs, h, p.tol);
                    if rotation_angle(&h.rotation) > p.max_rotation {
                        continue;
                    }
                    best_count = best_count.max(h.matches.len());
                    if h.matches.len() >= p.min_stars {
                        found.push(h);
                    }
                }
            }
        }
    }
    let Some(best) = found
        .iter()
        .max_by(|x, y| {
            x.matches
                .len()
                .cmp(&y.matches.len())
                .then(y.rms.total_cmp(&x.rms))
        })
        .cloned()
    else {
        return Err(Unsolved::NoPattern { best: best_count });
    };
    // A rival: another solution, sharing fewer than two identities with the best (two fix a
    // rotation, so sharing them is the same solution however its roll about the boresight,
    // weakly fixed in a narrow field, came out), that matches as many detections.
    let rival = found.iter().any(|h| {
        h.matches.len() >= best.matches.len()
            && h.matches
                .iter()
                .filter(|m| best.matches.contains(m))
                .count()
                < 2
    });
    if rival {
        return Err(Unsolved::Ambiguous {
            matched: best.matches.len(),
        });
    }
    Ok(best)
}
