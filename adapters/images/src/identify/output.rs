//! What `identify` writes (docs/spec.md §14.4): the observation file of docs/spec.md §8.1
//! (navcal-io's writer, with `star_id`, `mag` and the centroid σ `sigma_s,sigma_l`), keeping
//! each image's telemetry quaternion as given; and the per-image report CSV. Both atomic.

use std::fmt::Write as _;
use std::path::Path;

use navcal_io::observations::row::ObsRow;
use navcal_io::observations::writer::write_observations;
use navcal_io::{FileError, FileErrorKind};
use navcal_models::frames::ra_dec;

use super::lost_in_space::LostInSpace;
use super::{Identification, ImageInput, ImageResult, ImageStatus};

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
    for r in &id.images {
        out.push_str(&report_line(r));
        out.push('\n');
    }
    out
}

fn clean(s: &str) -> String {
    s.replace([',', '\n', '"'], ";")
}

/// One image's row of the report (no line end).
fn report_line(r: &ImageResult) -> String {
    let mut out = String::with_capacity(128);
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
            let _ = write!(out, "{},identified,", src.name());
        }
        ImageStatus::Unidentified(why) => {
            let _ = write!(out, ",unidentified,{}", clean(why));
        }
    }
    out
}

/// The columns a lost-in-space identification adds to the report (docs/spec.md §14.5).
pub const LIS_REPORT_COLUMNS: &str =
    "lis_status,fov_deg,false_match_probability,solve_ms,lis_matched,q0,q1,q2,q3";

/// The report of a lost-in-space identification: the report's columns, then the solve's.
/// `q0..q3` is the attitude written to the observation file.
pub fn lis_report_csv(lis: &LostInSpace) -> String {
    let id = &lis.identification;
    let mut out = String::with_capacity(200 * (id.images.len() + 1));
    let _ = writeln!(out, "{REPORT_HEADER},{LIS_REPORT_COLUMNS}");
    for ((r, s), img) in id.images.iter().zip(&lis.solves).zip(&lis.images) {
        out.push_str(&report_line(r));
        let opt = |v: Option<f64>, prec: usize| v.map_or(String::new(), |v| format!("{v:.prec$}"));
        let _ = write!(
            out,
            ",{},{},{},{:.3},{},",
            if s.q.is_some() { "solved" } else { "unsolved" },
            opt(s.fov_deg, 4),
            s.false_match_probability
                .map_or(String::new(), |p| format!("{p:.3e}")),
            s.solve_ms,
            s.matched,
        );
        if s.q.is_some() {
            let q = img.q;
            let _ = writeln!(out, "{:.12},{:.12},{:.12},{:.12}", q[0], q[1], q[2], q[3]);
        } else {
            out.push_str(",,,\n");
        }
    }
    out
}

/// Writes a lost-in-space report atomically.
pub fn write_lis_report(path: &Path, lis: &LostInSpace) -> Result<(), FileError> {
    navcal_io::atomic::write_atomic(path, lis_report_csv(lis))
        .map_err(|e| FileError::new(path, FileErrorKind::Write(e)))
}

/// Writes the report CSV atomically.
pub fn write_report(path: &Path, id: &Identification) -> Result<(), FileError> {
    navcal_io::atomic::write_atomic(path, report_csv(id))
        .map_err(|e| FileError::new(path, FileErrorKind::Write(e)))
}
