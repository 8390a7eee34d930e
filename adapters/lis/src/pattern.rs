//! The 4-star pattern and its key (docs/spec.md §14.5; tetra3's "edge ratio" pattern): the
//! six angular edges of four stars, sorted, divided by the largest, give five ratios that do
//! not depend on the attitude nor — to first order in the field angle — on the focal length,
//! so a pattern of an image whose field of view is only roughly known finds its catalog
//! pattern. The ratios are quantised into `bins` per unit for the hash table's coarse key; the
//! fine ratios (16 bits each) are kept beside it to reject neighbours without reading a star.
//! The four stars are put in a canonical order, by angular distance from their centroid, so
//! that an image pattern and its catalog pattern list the same star at the same place.

use nalgebra::Vector3;
use navcal_catalogs::angular_separation;

/// The six edges of `(a, b)` index pairs of a 4-star pattern.
pub(crate) const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// A pattern's shape: sorted edge ratios, its largest edge and the canonical star order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Shape {
    /// `e_i / e_max` of the five smaller edges, ascending.
    pub ratios: [f64; 5],
    /// The largest edge, rad.
    pub largest: f64,
    /// The pattern's stars (indices into the four given) by distance from the centroid.
    pub order: [usize; 4],
    /// The two smallest gaps between consecutive centroid distances, rad: when one is below
    /// the noise the canonical order may differ between image and catalog.
    pub order_margin: f64,
}

/// The shape of four unit vectors.
pub(crate) fn shape(v: [&Vector3<f64>; 4]) -> Shape {
    let mut e = [0.0; 6];
    for (k, &(a, b)) in EDGES.iter().enumerate() {
        e[k] = angular_separation(v[a], v[b]);
    }
    e.sort_by(f64::total_cmp);
    let largest = e[5];
    let mut ratios = [0.0; 5];
    for k in 0..5 {
        ratios[k] = if largest > 0.0 { e[k] / largest } else { 0.0 };
    }
    let c = (v[0] + v[1] + v[2] + v[3]).normalize();
    let dist: [f64; 4] = std::array::from_fn(|k| angular_separation(&c, v[k]));
    let mut order = [0, 1, 2, 3];
    order.sort_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(a.cmp(&b)));
    let order_margin = (0..3)
        .map(|k| dist[order[k + 1]] - dist[order[k]])
        .fold(f64::INFINITY, f64::min);
    Shape {
        ratios,
        largest,
        order,
        order_margin,
    }
}

/// The coarse key of a ratio vector: each ratio's bin.
pub(crate) fn key(ratios: &[f64; 5], bins: u32) -> [u32; 5] {
    std::array::from_fn(|k| bin(ratios[k], bins))
}

pub(crate) fn bin(r: f64, bins: u32) -> u32 {
    ((r * f64::from(bins)).floor().max(0.0) as u32).min(bins - 1)
}

/// The hash table slot a key starts probing at.
pub(crate) fn slot_of(key: &[u32; 5], bins: u32, slots: u64) -> u64 {
    let mut h: u64 = 0;
    for &b in key {
        h = h * u64::from(bins) + u64::from(b);
    }
    // A multiplicative mix (Fibonacci hashing) spreads neighbouring keys over the table.
    let h = h.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (h ^ (h >> 29)) % slots
}

/// A fine ratio as stored (16 bits over [0, 1]).
pub(crate) fn fine(r: f64) -> u16 {
    (r.clamp(0.0, 1.0) * f64::from(u16::MAX)).round() as u16
}

pub(crate) fn unfine(f: u16) -> f64 {
    f64::from(f) / f64::from(u16::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn dir(x: f64, y: f64) -> Vector3<f64> {
        Vector3::new(x, y, 1.0).normalize()
    }

    #[test]
    fn shape_is_rotation_invariant_and_orders_stars_alike() {
        let v = [
            dir(0.01, 0.02),
            dir(-0.03, 0.01),
            dir(0.04, -0.02),
            dir(0.0, -0.05),
        ];
        let s = shape([&v[0], &v[1], &v[2], &v[3]]);
        let r = Rotation3::from_euler_angles(0.3, -1.1, 2.0);
        // The same stars, rotated and listed in another order.
        let w = [r * v[2], r * v[0], r * v[3], r * v[1]];
        let t = shape([&w[0], &w[1], &w[2], &w[3]]);
        for k in 0..5 {
            approx::assert_abs_diff_eq!(s.ratios[k], t.ratios[k], epsilon = 1e-12);
        }
        approx::assert_abs_diff_eq!(s.largest, t.largest, epsilon = 1e-12);
        let back = [2, 0, 3, 1];
        for k in 0..4 {
            assert_eq!(back[t.order[k]], s.order[k]);
        }
        assert!(s.ratios.windows(2).all(|w| w[0] <= w[1]) && s.ratios[4] <= 1.0);
        assert_eq!(key(&[0.0, 0.5, 0.999, 1.0, 0.02], 50), [0, 25, 49, 49, 1]);
        approx::assert_abs_diff_eq!(unfine(fine(0.123456)), 0.123456, epsilon = 1e-5);
    }
}
