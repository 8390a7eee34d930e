//! What `identify` writes (docs/spec.md §14.4): the observation file of docs/spec.md §8.1
//! (navcal-io's writer, with `star_id`, `mag` and the centroid σ `sigma_s,sigma_l`), keeping
//! each image's telemetry quaternion as given; and the per-image report CSV. Both atomic.

use std::fmt::Write as _;
use std::path::Path;

use navcal_io::observations::row::ObsRow;
use navcal_io::observations::writer::write_observations;
use navcal_io::{FileError, FileErrorKind};
use navcal_models::frames::ra_dec;

use super::{Identification, ImageInput, ImageStatus};

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

/// Header of the report CSV.
pub const REPORT_HEADER: &str = "image,file,detections,matched,unmatched_detections,\
unmatched_predictions,correction_x_arcsec,correction_y_arcsec,correction_z_arcsec,\
correction_arcsec,residual_rms_px,correction,status,reason";

/// The observation rows of the identified stars, image by image in input order.
pub fn observation_rows(images: &[ImageInput], id: &Identification) -> Vec<ObsRow> {
    let mut rows = Vec::new();
    for (img, r) in images.iter().zip(&id.images) {
        if !matches!(r.status, ImageStatus::Identified(_)) {
            continue;
        }
        for p in &r.pairings {
            let d = &img.detections[p.detection];
            let (ra, dec) = ra_dec(&p.star.direction);
            rows.push(ObsRow {
                image: img.image,
                q: img.q,
                s: d.s,
                l: d.l,
                ra_deg: ra.to_degrees(),
                dec_deg: dec.to_degrees(),
                velocity_kms: None,
                star_id: Some(p.star.id),
                mag: Some(p.star.mag),
                centroid_sigma_px: Some([d.sigma_s, d.sigma_l]),
                t: None,
                temp_c: None,
            });
        }
    }
    rows
}

/// Writes the observation file; with no identified star it is an error (an observation file
/// needs a row, docs/spec.md §8.1).
pub fn write_observation_file(
    path: &Path,
    images: &[ImageInput],
    id: &Identification,
) -> Result<usize, FileError> {
    let rows = observation_rows(images, id);
    if rows.is_empty() {
        return Err(FileError::new(
            path,
            FileErrorKind::Invalid("no star was identified: nothing to write".into()),
        ));
    }
    write_observations(path, &rows)?;
    Ok(rows.len())
}

/// The report CSV's text.
pub fn report_csv(id: &Identification) -> String {
    let mut out = String::with_capacity(128 * (id.images.len() + 1));
    out.push_str(REPORT_HEADER);
    out.push('\n');
    let clean = |s: &str| s.replace([',', '\n', '"'], ";");
    for r in &id.images {
        let _ = write!(
            out,
            "{},{},{},{},{},{},",
            r.image,
            clean(&r.file),
            r.detections,
            r.matched(),
            r.unmatched_detections(),
            r.unmatched_predictions()
        );
        match r.correction {
            Some(e) => {
                let a = e / ARCSEC;
                let _ = write!(out, "{:.3},{:.3},{:.3},{:.3},", a.x, a.y, a.z, a.norm());
            }
            None => out.push_str(",,,,"),
        }
        match r.residual_rms_px() {
            Some(v) => {
                let _ = write!(out, "{v:.4},");
            }
            None => out.push(','),
        }
        match &r.status {
            ImageStatus::Identified(src) => {
                let _ = writeln!(out, "{},identified,", src.name());
            }
            ImageStatus::Unidentified(why) => {
                let _ = writeln!(out, ",unidentified,{}", clean(why));
            }
        }
    }
    out
}

/// Writes the report CSV atomically.
pub fn write_report(path: &Path, id: &Identification) -> Result<(), FileError> {
    navcal_io::atomic::write_atomic(path, report_csv(id))
        .map_err(|e| FileError::new(path, FileErrorKind::Write(e)))
}
