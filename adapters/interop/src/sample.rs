//! Where on the detector a foreign format is fitted and checked: an even grid over the whole
//! physical area of docs/spec.md §2, outer pixel edges included, so a fit is judged where a
//! user can measure a centroid, not only between pixel centres.

use nalgebra::Vector3;
use navcal_models::frames::Detector;

/// `n_s × n_l` points evenly spaced over `[−0.5, W−0.5] × [−0.5, H−0.5]`, corners included.
pub fn grid(detector: &Detector, n_s: usize, n_l: usize) -> Vec<(f64, f64)> {
    let ([s0, s1], [l0, l1]) = detector.extent();
    let axis = |a: f64, b: f64, n: usize| -> Vec<f64> {
        let n = n.max(2);
        (0..n)
            .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
            .collect()
    };
    let (ss, ls) = (axis(s0, s1, n_s), axis(l0, l1, n_l));
    ls.iter()
        .flat_map(|&l| ss.iter().map(move |&s| (s, l)))
        .collect()
}

/// The fitting grid: about 40 points along the longer side.
pub fn fit_grid(detector: &Detector) -> Vec<(f64, f64)> {
    let (n_s, n_l) = counts(detector, 40);
    grid(detector, n_s, n_l)
}

/// The checking grid: about 160 points along the longer side, none shared with the fitting
/// grid but the corners.
pub fn check_grid(detector: &Detector) -> Vec<(f64, f64)> {
    let (n_s, n_l) = counts(detector, 161);
    grid(detector, n_s, n_l)
}

fn counts(detector: &Detector, along_longer: usize) -> (usize, usize) {
    let (w, h) = (detector.width as f64, detector.height as f64);
    let m = w.max(h);
    let n = |side: f64| ((along_longer as f64 * side / m).round() as usize).max(5);
    (n(w), n(h))
}

/// The angle between two directions, `atan2(|a × b|, a · b)` (docs/spec.md §6), rad.
pub fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}
