//! A tetra3 or cedar-solve solution (the dictionary `solve_from_image(…, return_matches=True)`
//! returns, saved as JSON; one object or a list of them, one per image) as navcal observation
//! rows (docs/spec.md §8.1).
//!
//! tetra3's conventions: `matched_centroids` are `(y, x)` with the top-left pixel's centre at
//! `(0.5, 0.5)`, so `s = x − 0.5`, `l = y − 0.5`; `matched_stars` are `(ra, dec, mag)` in
//! degrees. Its camera frame has `i` the boresight (the image centre), `j` towards decreasing
//! x and `k` towards decreasing y, and its `rotation_matrix` (where the solver returns one — cedar-solve 0.5.1 does not; else rebuilt from
//! `RA`, `Dec`, `Roll`) maps inertial to `(i, j, k)` — so navcal's camera axes `(x, y, z)` are
//! `(j, k, i)` and, with the camera frame as the body frame, the attitude matrix is the rows
//! `j, k, i`.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use navcal_io::observations::row::ObsRow;
use navcal_models::frames::{star_vector, Attitude, Detector};
use serde_json::Value;

use crate::error::InteropError;

/// The rows of every solution in `path`, images numbered from `first_image`.
pub fn read_solutions(
    path: &Path,
    first_image: u64,
    detector: &Detector,
) -> Result<Vec<ObsRow>, InteropError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| InteropError::input(path, format!("cannot read: {e}")))?;
    let value: Value = serde_json::from_str(&text).map_err(|e| {
        InteropError::input(
            path,
            format!("line {} column {}: not JSON: {e}", e.line(), e.column()),
        )
    })?;
    // One of navcal's own files (a calibration, a truth file) is named as such rather than
    // reported by the first tetra3 key it lacks.
    if let Some(kind) = navcal_io::kind::FileKind::sniff(&text) {
        return Err(InteropError::input(
            path,
            format!(
                "this is {}, not a tetra3 / cedar-solve solution (the JSON of \
                 `solve_from_image(..., return_matches=True)`)",
                kind.describe()
            ),
        ));
    }
    let solutions: Vec<&Value> = match &value {
        Value::Array(a) => a.iter().collect(),
        v => vec![v],
    };
    let mut rows = Vec::new();
    for (k, sol) in solutions.iter().enumerate() {
        let label = if solutions.len() > 1 {
            format!("solution {}", k + 1)
        } else {
            "the solution".into()
        };
        rows.extend(solution_rows(
            path,
            &label,
            sol,
            first_image + k as u64,
            detector,
        )?);
    }
    Ok(rows)
}

fn field<'a>(
    path: &Path,
    label: &str,
    sol: &'a Value,
    key: &str,
    why: &str,
) -> Result<&'a Value, InteropError> {
    match sol.get(key) {
        Some(Value::Null) => Err(InteropError::input(
            path,
            format!("{label}: `{key}` is null: tetra3 did not solve this image"),
        )),
        Some(v) => Ok(v),
        None => Err(InteropError::missing(path, key, format!("{label}: {why}"))),
    }
}

fn numbers(
    path: &Path,
    label: &str,
    v: &Value,
    what: &str,
    n: usize,
) -> Result<Vec<f64>, InteropError> {
    let bad = || {
        InteropError::input(
            path,
            format!("{label}: {what} must be a list of {n} numbers"),
        )
    };
    let a = v.as_array().ok_or_else(bad)?;
    let out: Option<Vec<f64>> = a.iter().map(Value::as_f64).collect();
    let out = out.ok_or_else(bad)?;
    if out.len() < n {
        return Err(bad());
    }
    Ok(out)
}

/// The attitude matrix (inertial → navcal camera axes) of one solution.
fn attitude(path: &Path, label: &str, sol: &Value) -> Result<Attitude, InteropError> {
    let rows: [Vector3<f64>; 3] =
        if let Some(m) = sol.get("rotation_matrix").filter(|v| !v.is_null()) {
            let r = m.as_array().filter(|r| r.len() == 3).ok_or_else(|| {
                InteropError::input(path, format!("{label}: rotation_matrix must be 3 rows"))
            })?;
            let mut out = [Vector3::zeros(); 3];
            for (i, row) in r.iter().enumerate() {
                let v = numbers(path, label, row, "each rotation_matrix row", 3)?;
                out[i] = Vector3::new(v[0], v[1], v[2]);
            }
            out
        } else {
            let deg = |k: &str| -> Result<f64, InteropError> {
                field(
                    path,
                    label,
                    sol,
                    k,
                    "the pointing (RA, Dec, Roll in degrees)",
                )?
                .as_f64()
                .ok_or_else(|| InteropError::input(path, format!("{label}: `{k}` is not a number")))
                .map(f64::to_radians)
            };
            let (a, d, roll) = (deg("RA")?, deg("Dec")?, deg("Roll")?);
            let i = star_vector(a, d);
            let e = Vector3::new(-a.sin(), a.cos(), 0.0);
            let n = Vector3::new(-d.sin() * a.cos(), -d.sin() * a.sin(), d.cos());
            [
                i,
                roll.cos() * e + roll.sin() * n,
                -roll.sin() * e + roll.cos() * n,
            ]
        };
    let m = Matrix3::from_rows(&[
        rows[1].transpose(),
        rows[2].transpose(),
        rows[0].transpose(),
    ]);
    let orth = (m * m.transpose() - Matrix3::identity()).abs().max();
    if orth > 1e-6 || m.determinant() < 0.0 {
        return Err(InteropError::input(
            path,
            format!("{label}: the rotation is not a proper rotation (|R Rᵀ − I| = {orth:.1e})"),
        ));
    }
    Ok(Attitude::from_matrix(&m))
}

fn solution_rows(
    path: &Path,
    label: &str,
    sol: &Value,
    image: u64,
    det: &Detector,
) -> Result<Vec<ObsRow>, InteropError> {
    let att = attitude(path, label, sol)?;
    let why = "the identified stars (solve with return_matches=True)";
    let cents = field(path, label, sol, "matched_centroids", why)?
        .as_array()
        .cloned()
        .unwrap_or_default();
    let stars = field(path, label, sol, "matched_stars", why)?
        .as_array()
        .cloned()
        .unwrap_or_default();
    if cents.len() != stars.len() {
        return Err(InteropError::input(
            path,
            format!(
                "{label}: {} matched_centroids but {} matched_stars",
                cents.len(),
                stars.len()
            ),
        ));
    }
    let ids = sol.get("matched_catID").and_then(Value::as_array);
    let mut rows = Vec::with_capacity(cents.len());
    for (k, (c, st)) in cents.iter().zip(&stars).enumerate() {
        let yx = numbers(path, label, c, &format!("matched_centroids[{k}] (y, x)"), 2)?;
        let rdm = numbers(
            path,
            label,
            st,
            &format!("matched_stars[{k}] (ra, dec, mag)"),
            2,
        )?;
        let (s, l) = (yx[1] - 0.5, yx[0] - 0.5);
        if !det.on_detector(s, l) {
            return Err(InteropError::input(
                path,
                format!(
                    "{label}: matched_centroids[{k}] = (y {}, x {}) is off the {}",
                    yx[0],
                    yx[1],
                    navcal_io::error::extent_text(det)
                ),
            ));
        }
        if !(-90.0..=90.0).contains(&rdm[1]) {
            return Err(InteropError::input(
                path,
                format!(
                    "{label}: matched_stars[{k}] declination {} is outside [-90, 90]",
                    rdm[1]
                ),
            ));
        }
        rows.push(ObsRow {
            image,
            q: att.q,
            s,
            l,
            ra_deg: rdm[0],
            dec_deg: rdm[1],
            velocity_kms: None,
            star_id: ids.and_then(|v| v.get(k)).and_then(Value::as_u64),
            mag: rdm.get(2).copied(),
            centroid_sigma_px: None,
            t: None,
            temp_c: None,
        });
    }
    if rows.is_empty() {
        return Err(InteropError::input(
            path,
            format!("{label}: no matched stars"),
        ));
    }
    Ok(rows)
}
