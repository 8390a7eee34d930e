//! astrometry.net's match list (`.corr`, a FITS binary table written by `solve-field`) as
//! navcal observation rows (docs/spec.md §8.1): each matched star's measured position
//! (`field_x`, `field_y`, FITS 1-based, so `s = field_x − 1`, `l = field_y − 1`) and its
//! catalog direction (`index_ra`, `index_dec`, degrees), at the image's attitude, which comes
//! from the solution's `.wcs` ([`crate::wcs::camera_attitude`]) or from the caller.

use std::path::Path;

use navcal_io::observations::row::ObsRow;
use navcal_models::frames::{Attitude, Detector};

use crate::error::InteropError;
use crate::fits;

/// The rows of the match list `path` for image `image` at `attitude`; a position off
/// `detector` (when known) is an error naming the table row.
pub fn read_corr(
    path: &Path,
    image: u64,
    attitude: &Attitude,
    detector: Option<&Detector>,
) -> Result<Vec<ObsRow>, InteropError> {
    let bytes =
        std::fs::read(path).map_err(|e| InteropError::input(path, format!("cannot read: {e}")))?;
    let hdus = fits::read_hdus(&bytes, path)?;
    let hdu = hdus
        .iter()
        .find(|h| h.header.string("XTENSION").as_deref() == Some("BINTABLE"))
        .ok_or_else(|| {
            InteropError::missing(
                path,
                "XTENSION = 'BINTABLE'",
                "the match list (an astrometry.net .corr file)",
            )
        })?;
    let table = fits::bintable(&bytes, hdu, path)?;
    let x = table.column(path, "field_x")?;
    let y = table.column(path, "field_y")?;
    let ra = table.column(path, "index_ra")?;
    let dec = table.column(path, "index_dec")?;
    let mut rows = Vec::with_capacity(table.rows);
    for r in 0..table.rows {
        let (s, l) = (x[r] - 1.0, y[r] - 1.0);
        if let Some(d) = detector {
            if !d.on_detector(s, l) {
                return Err(InteropError::input(
                    path,
                    format!(
                        "table row {}: field_x, field_y = ({}, {}) is off the {} detector",
                        r + 1,
                        x[r],
                        y[r],
                        navcal_io::error::extent_text(d)
                    ),
                ));
            }
        }
        if !(ra[r].is_finite() && dec[r].is_finite() && (-90.0..=90.0).contains(&dec[r])) {
            return Err(InteropError::input(
                path,
                format!(
                    "table row {}: index_ra, index_dec = ({}, {}) is not a direction",
                    r + 1,
                    ra[r],
                    dec[r]
                ),
            ));
        }
        rows.push(ObsRow {
            image,
            q: attitude.q,
            s,
            l,
            ra_deg: ra[r],
            dec_deg: dec[r],
            velocity_kms: None,
            star_id: None,
            mag: None,
            centroid_sigma_px: None,
            t: None,
            temp_c: None,
        });
    }
    if rows.is_empty() {
        return Err(InteropError::input(path, "the match list has no rows"));
    }
    Ok(rows)
}
