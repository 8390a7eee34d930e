//! Reader of a plain CSV star list: a header row naming the columns `ra_deg`, `dec_deg`,
//! `mag` (required, any order) and optionally `id`, `pmra_mas_yr` (μα·cos δ) and
//! `pmdec_mas_yr`; positions ICRS at epoch J2000. Without an `id` column a star's id is its
//! data row number (1 for the first star). Unknown columns are an error, so a misspelt
//! `pmra_mas_yr` cannot silently zero the proper motions.

use std::io::BufRead;
use std::path::Path;

use super::fixed::for_each_line;
use super::{display_name, open_text, CatalogError, CatalogRecord, IndexedCatalog, J2000};

const COLUMNS: [&str; 6] = [
    "ra_deg",
    "dec_deg",
    "mag",
    "id",
    "pmra_mas_yr",
    "pmdec_mas_yr",
];
const REQUIRED: usize = 3;

/// Reads a star CSV into an index (positions at J2000).
pub fn read_csv(path: &Path) -> Result<IndexedCatalog, CatalogError> {
    read_csv_from(&mut open_text(path)?, path)
}

/// Reads a star CSV from `reader`; `path` names the source in errors.
pub fn read_csv_from(
    reader: &mut dyn BufRead,
    path: &Path,
) -> Result<IndexedCatalog, CatalogError> {
    let text_err = |line: usize, column: usize, field: &str, message: String| CatalogError::Text {
        path: path.to_path_buf(),
        line,
        column,
        field: field.to_string(),
        message,
    };
    // For each known column, its position in the file's rows.
    let mut slots: Option<[Option<usize>; 6]> = None;
    let mut width = 0;
    let mut records = Vec::new();
    for_each_line(reader, path, |line, bytes| {
        let text = std::str::from_utf8(bytes)
            .map_err(|_| text_err(line, 1, "row", "not UTF-8 text".into()))?;
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        let Some(slots) = &slots else {
            let mut found = [None; 6];
            for (k, name) in fields.iter().enumerate() {
                let Some(c) = COLUMNS.iter().position(|c| c == name) else {
                    return Err(text_err(
                        line,
                        k + 1,
                        name,
                        format!("unknown column; expected {}", COLUMNS.join(", ")),
                    ));
                };
                if found[c].is_some() {
                    return Err(text_err(line, k + 1, name, "column appears twice".into()));
                }
                found[c] = Some(k);
            }
            if let Some(missing) = (0..REQUIRED).find(|&c| found[c].is_none()) {
                return Err(text_err(
                    line,
                    1,
                    "header",
                    format!(
                        "missing column '{}' (the header must name ra_deg, dec_deg, mag)",
                        COLUMNS[missing]
                    ),
                ));
            }
            slots = Some(found);
            width = fields.len();
            return Ok(());
        };
        if fields.len() != width {
            return Err(text_err(
                line,
                fields.len().min(width) + 1,
                "row",
                format!("{} fields, the header has {width}", fields.len()),
            ));
        }
        let number = |c: usize| -> Result<Option<f64>, CatalogError> {
            let Some(k) = slots[c] else { return Ok(None) };
            match fields[k].parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(Some(v)),
                _ => Err(text_err(
                    line,
                    k + 1,
                    COLUMNS[c],
                    format!("'{}' is not a finite number", fields[k]),
                )),
            }
        };
        let ra = number(0)?.unwrap_or_default();
        let dec = number(1)?.unwrap_or_default();
        let mag = number(2)?.unwrap_or_default();
        if !(-90.0..=90.0).contains(&dec) {
            let k = slots[1].unwrap_or(0);
            return Err(text_err(
                line,
                k + 1,
                "dec_deg",
                format!("{dec} is not in [-90, 90]"),
            ));
        }
        let id = match slots[3] {
            Some(k) => fields[k].parse::<u64>().map_err(|_| {
                text_err(
                    line,
                    k + 1,
                    "id",
                    format!("'{}' is not a non-negative integer", fields[k]),
                )
            })?,
            None => records.len() as u64 + 1,
        };
        records.push(CatalogRecord {
            id,
            ra: ra.to_radians().rem_euclid(std::f64::consts::TAU),
            dec: dec.to_radians(),
            mag,
            pm_ra_cosdec_mas_yr: number(4)?.unwrap_or(0.0),
            pm_dec_mas_yr: number(5)?.unwrap_or(0.0),
        });
        Ok(())
    })?;
    if slots.is_none() {
        return Err(CatalogError::Format {
            path: path.to_path_buf(),
            message: "empty file: expected a header row naming ra_deg, dec_deg, mag".into(),
        });
    }
    IndexedCatalog::from_records(display_name("CSV", path), J2000, &records)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{angular_separation, Catalog, MAS};
    use navcal_models::frames::star_vector;

    fn read(text: &str) -> Result<IndexedCatalog, CatalogError> {
        read_csv_from(&mut text.as_bytes(), Path::new("stars.csv"))
    }

    #[test]
    fn reads_minimal_and_full_forms() {
        let cat = read("ra_deg,dec_deg,mag\n10.5,-20.25,6.5\n\n370.0, 5.0 ,7\n").unwrap();
        assert_eq!(cat.len(), 2);
        let s = cat.star_by_id(1, 2000.0).unwrap();
        assert!(
            angular_separation(
                &s.direction,
                &star_vector(10.5f64.to_radians(), (-20.25f64).to_radians())
            ) < 1e-15
        );
        assert_eq!(s.mag, 6.5);
        // RA wraps; id defaults to the data row number.
        let s = cat.star_by_id(2, 2000.0).unwrap();
        assert!(
            angular_separation(
                &s.direction,
                &star_vector(10f64.to_radians(), 5f64.to_radians())
            ) < 1e-14
        );
        assert!(!cat.has_proper_motion());

        let cat = read("mag,id,dec_deg,ra_deg,pmdec_mas_yr,pmra_mas_yr\n3,77,0,0,100,0\n").unwrap();
        let s = cat.star_by_id(77, 2010.0).unwrap();
        let expect = star_vector(0.0, 1000.0 * MAS);
        // Velocities are stored as f32: relative error ~6e-8 of the 1000 mas moved.
        assert!(angular_separation(&s.direction, &expect) < 1e-3 * MAS);
        assert_eq!(cat.cone(&expect, 1e-9, 3.0, 2010.0).len(), 1);
    }

    #[test]
    fn malformed_rows_name_line_and_column() {
        let m = |t: &str| read(t).unwrap_err().to_string();
        let e = m("ra_deg,dec_deg,mag\n1,2,3\n1,x,3\n");
        assert!(e.starts_with("stars.csv:3: column 2 (dec_deg)"), "{e}");
        assert!(e.contains("'x' is not a finite number"), "{e}");
        let e = m("ra_deg,dec_deg,mag\n1,2,NaN\n");
        assert!(e.contains("stars.csv:2: column 3 (mag)"), "{e}");
        let e = m("ra_deg,dec_deg,mag\n1,2,inf\n");
        assert!(e.contains("column 3 (mag)"), "{e}");
        let e = m("ra_deg,dec_deg,mag\n1,2\n");
        assert!(
            e.contains("stars.csv:2: column 3 (row)") && e.contains("2 fields"),
            "{e}"
        );
        let e = m("ra_deg,dec_deg\n1,2\n");
        assert!(
            e.contains("stars.csv:1") && e.contains("missing column 'mag'"),
            "{e}"
        );
        let e = m("ra_deg,dec,mag\n");
        assert!(
            e.contains("column 2 (dec)") && e.contains("unknown column"),
            "{e}"
        );
        let e = m("ra_deg,dec_deg,mag,mag\n");
        assert!(e.contains("column 4 (mag)") && e.contains("twice"), "{e}");
        let e = m("ra_deg,dec_deg,mag\n1,95,3\n");
        assert!(
            e.contains("column 2 (dec_deg)") && e.contains("[-90, 90]"),
            "{e}"
        );
        let e = m("id,ra_deg,dec_deg,mag\n-4,1,2,3\n");
        assert!(e.contains("column 1 (id)"), "{e}");
        let e = m("");
        assert!(e.contains("stars.csv") && e.contains("header"), "{e}");
        let e = read_csv(Path::new("/nonexistent/stars.csv"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/stars.csv"), "{e}");
    }

    /// What the CSV reader reads back is what was written: a round trip through text.
    #[test]
    fn round_trip() {
        let stars = [
            (1u64, 12.345678901234, -33.3333333333, 4.25),
            (9, 300.0, 60.0, 11.5),
        ];
        let mut text = String::from("id,ra_deg,dec_deg,mag\n");
        for (id, ra, dec, mag) in stars {
            text += &format!("{id},{ra:.12},{dec:.12},{mag}\n");
        }
        let cat = read(&text).unwrap();
        for (id, ra, dec, mag) in stars {
            let s = cat.star_by_id(id, 2000.0).unwrap();
            let v = star_vector(f64::to_radians(ra), f64::to_radians(dec));
            assert!(angular_separation(&s.direction, &v) < 1e-14);
            assert_eq!(s.mag, mag);
        }
    }
}
