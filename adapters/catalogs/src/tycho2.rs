//! Reader of the Tycho-2 main catalogue, `tyc2.dat` (Høg et al. 2000, CDS I/259), the
//! catalog the paper used (docs/spec.md §7). CDS distributes it as `tyc2.dat.00.gz` …
//! `tyc2.dat.19.gz`; concatenate and decompress them into one file first.
//!
//! Records are 206 bytes, fields separated by `|` (the TYC triple counts as one field, and
//! so does HIP + CCDM). Fields used (1-based bytes, from the CDS ReadMe):
//! `1-4 TYC1`, `6-10 TYC2`, `12 TYC3`, `14 pflag`, `16-27 RAmdeg` and `29-40 DEmdeg`
//! (F12.8, degrees, ICRS, mean position brought to epoch J2000), `42-48 pmRA` (F7.1, mas/yr,
//! μα·cos δ) and `50-56 pmDE`, `111-116 BTmag`, `124-129 VTmag`, `153-164 RAdeg` and
//! `166-177 DEdeg` (the observed Tycho-2 position, epoch ≈ J1991.5).
//!
//! - Position: the J2000 mean position; for `pflag = X` (no mean position, no proper motion,
//!   ~0.6 % of the stars) the observed position with zero proper motion.
//! - Magnitude: Johnson V ≈ VT − 0.090·(BT − VT) (ReadMe note 7); VT alone when BT is blank,
//!   BT alone when VT is blank (rare, faint stars; BT is then an approximation to V).
//! - Identifier: `TYC1·10⁶ + TYC2·10 + TYC3` (see `tycho2_id`).

use std::io::BufRead;
use std::path::Path;

use super::fixed::{for_each_line, FixedRecord};
use super::{display_name, open_text, CatalogError, CatalogRecord, IndexedCatalog, J2000};

/// Length of a `tyc2.dat` record, line terminator excluded.
pub const TYCHO2_RECORD_BYTES: usize = 206;

/// Length of a record of the supplements `suppl_1.dat`/`suppl_2.dat`, which this reader
/// recognises in order to say so.
const SUPPLEMENT_RECORD_BYTES: usize = 122;

/// Byte positions of the `|` field separators of a `tyc2.dat` record.
const SEPARATORS: [usize; 31] = [
    13, 15, 28, 41, 49, 57, 61, 65, 70, 75, 83, 91, 94, 98, 102, 106, 110, 117, 123, 130, 136, 140,
    142, 152, 165, 178, 183, 188, 194, 200, 202,
];

/// Catalog id of the Tycho-2 star `TYC tyc1-tyc2-tyc3`.
pub fn tycho2_id(tyc1: u64, tyc2: u64, tyc3: u64) -> u64 {
    tyc1 * 1_000_000 + tyc2 * 10 + tyc3
}

/// Reads `tyc2.dat` into an index (positions at J2000).
pub fn read_tycho2(path: &Path) -> Result<IndexedCatalog, CatalogError> {
    read_tycho2_from(&mut open_text(path)?, path)
}

/// Reads `tyc2.dat` records from `reader`; `path` names the source in errors.
pub fn read_tycho2_from(
    reader: &mut dyn BufRead,
    path: &Path,
) -> Result<IndexedCatalog, CatalogError> {
    let mut records = Vec::with_capacity(1 << 16);
    for_each_line(reader, path, |line, bytes| {
        records.push(parse_record(&FixedRecord { path, line, bytes })?);
        Ok(())
    })?;
    IndexedCatalog::from_records(display_name("Tycho-2", path), J2000, &records)
}

fn parse_record(rec: &FixedRecord) -> Result<CatalogRecord, CatalogError> {
    let len = rec.bytes.len();
    if len != TYCHO2_RECORD_BYTES {
        let hint = if len == SUPPLEMENT_RECORD_BYTES {
            " (this looks like a Tycho-2 supplement record; only tyc2.dat is read)"
        } else {
            ""
        };
        return Err(rec.error(
            len.min(TYCHO2_RECORD_BYTES) + 1,
            "record length",
            format!("record is {len} bytes; tyc2.dat records are {TYCHO2_RECORD_BYTES}{hint}"),
        ));
    }
    for c in SEPARATORS {
        rec.separator(c, b'|')?;
    }
    let tyc1 = rec.u64(1, 4, "TYC1")?;
    let tyc2 = rec.u64(6, 10, "TYC2")?;
    let tyc3 = rec.u64(12, 12, "TYC3")?;
    let pflag = rec.bytes[13];
    let (ra_deg, dec_deg, pm_ra, pm_dec) = match pflag {
        b' ' | b'P' => (
            rec.f64(16, 27, "RAmdeg")?,
            rec.f64(29, 40, "DEmdeg")?,
            rec.f64(42, 48, "pmRA")?,
            rec.f64(50, 56, "pmDE")?,
        ),
        b'X' => (
            rec.f64(153, 164, "RAdeg")?,
            rec.f64(166, 177, "DEdeg")?,
            0.0,
            0.0,
        ),
        other => {
            return Err(rec.error(
                14,
                "pflag, byte 14",
                format!(
                    "'{}' is not a mean position flag (' ', 'P' or 'X')",
                    (other as char).escape_default()
                ),
            ))
        }
    };
    let (ra_col, dec_col) = if pflag == b'X' { (153, 166) } else { (16, 29) };
    if !(0.0..=360.0).contains(&ra_deg) {
        return Err(rec.error(
            ra_col,
            "right ascension",
            format!("{ra_deg}° is not in [0, 360]"),
        ));
    }
    if !(-90.0..=90.0).contains(&dec_deg) {
        return Err(rec.error(
            dec_col,
            "declination",
            format!("{dec_deg}° is not in [-90, 90]"),
        ));
    }
    let bt = rec.optional_f64(111, 116, "BTmag")?;
    let vt = rec.optional_f64(124, 129, "VTmag")?;
    let mag = match (bt, vt) {
        (Some(bt), Some(vt)) => vt - 0.090 * (bt - vt),
        (None, Some(vt)) => vt,
        (Some(bt), None) => bt,
        (None, None) => {
            return Err(rec.error(
                111,
                "BTmag and VTmag, bytes 111-116 and 124-129",
                "both magnitudes are blank",
            ))
        }
    };
    Ok(CatalogRecord {
        id: tycho2_id(tyc1, tyc2, tyc3),
        ra: ra_deg.to_radians(),
        dec: dec_deg.to_radians(),
        mag,
        pm_ra_cosdec_mas_yr: pm_ra,
        pm_dec_mas_yr: pm_dec,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{angular_separation, Catalog, MAS};
    use navcal_models::frames::star_vector;

    /// The fields of one test record; `None` leaves a field blank as the catalogue does.
    struct Tyc {
        id: (u32, u32, u32),
        pflag: char,
        mean: Option<(f64, f64, f64, f64)>,
        bt: Option<f64>,
        vt: Option<f64>,
        observed: (f64, f64),
    }

    /// A `tyc2.dat` record built field by field to the CDS ReadMe's byte layout.
    fn tyc2_line(t: &Tyc) -> String {
        let opt = |v: Option<f64>, w: usize, p: usize| match v {
            Some(v) => format!("{v:>w$.p$}"),
            None => " ".repeat(w),
        };
        let (mra, mde, pmra, pmde) = match t.mean {
            Some((a, b, c, d)) => (Some(a), Some(b), Some(c), Some(d)),
            None => (None, None, None, None),
        };
        let has_mean = t.mean.is_some();
        let fields = [
            format!("{:04} {:05} {}", t.id.0, t.id.1, t.id.2), // 1-12
            t.pflag.to_string(),                               // 14
            opt(mra, 12, 8),                                   // 16-27
            opt(mde, 12, 8),                                   // 29-40
            opt(pmra, 7, 1),                                   // 42-48
            opt(pmde, 7, 1),                                   // 50-56
            if has_mean { " 60".into() } else { "   ".into() }, // 58-60 e_RAmdeg
            if has_mean { " 61".into() } else { "   ".into() }, // 62-64 e_DEmdeg
            if has_mean {
                " 1.8".into()
            } else {
                "    ".into()
            }, // 66-69
            if has_mean {
                " 1.9".into()
            } else {
                "    ".into()
            }, // 71-74
            opt(has_mean.then_some(1981.42), 7, 2),            // 76-82 EpRAm
            opt(has_mean.then_some(1979.73), 7, 2),            // 84-90 EpDEm
            if has_mean { " 5".into() } else { "  ".into() },  // 92-93 Num
            opt(has_mean.then_some(1.0), 3, 1),                // 95-97
            opt(has_mean.then_some(0.9), 3, 1),                // 99-101
            opt(has_mean.then_some(1.1), 3, 1),                // 103-105
            opt(has_mean.then_some(0.8), 3, 1),                // 107-109
            opt(t.bt, 6, 3),                                   // 111-116 BTmag
            opt(t.bt.map(|_| 0.051), 5, 3),                    // 118-122
            opt(t.vt, 6, 3),                                   // 124-129 VTmag
            opt(t.vt.map(|_| 0.042), 5, 3),                    // 131-135
            "999".into(),                                      // 137-139 prox
            " ".into(),                                        // 141 TYC
            "         ".into(),                                // 143-151 HIP+CCDM
            format!("{:>12.8}", t.observed.0),                 // 153-164 RAdeg
            format!("{:>12.8}", t.observed.1),                 // 166-177 DEdeg
            "1.73".into(),                                     // 179-182
            "1.62".into(),                                     // 184-187
            " 71.3".into(),                                    // 189-193
            " 68.9".into(),                                    // 195-199
            " ".into(),                                        // 201 posflg
            "-0.1".into(),                                     // 203-206 corr
        ];
        let line = fields.join("|");
        assert_eq!(line.len(), 206, "{line}");
        line
    }

    fn star(id: (u32, u32, u32), ra: f64, dec: f64, pm: (f64, f64), bt: f64, vt: f64) -> Tyc {
        Tyc {
            id,
            pflag: ' ',
            mean: Some((ra, dec, pm.0, pm.1)),
            bt: Some(bt),
            vt: Some(vt),
            observed: (ra + 1e-5, dec - 1e-5),
        }
    }

    #[test]
    fn test_line_matches_published_layout() {
        let line = tyc2_line(&star((1, 8, 1), 1.0, 2.0, (-16.3, -9.0), 12.146, 12.146));
        let b = line.as_bytes();
        for c in SEPARATORS {
            assert_eq!(b[c - 1], b'|', "byte {c}");
        }
        assert_eq!(&line[0..12], "0001 00008 1");
        assert_eq!(&line[15..27], "  1.00000000");
        assert_eq!(&line[41..48], "  -16.3");
        assert_eq!(&line[110..116], "12.146");
        assert_eq!(&line[123..129], "12.146");
    }

    #[test]
    fn reads_positions_magnitudes_and_proper_motion() {
        let lines = [
            star((1, 8, 1), 10.0, 20.0, (100.0, -200.0), 9.5, 9.0),
            Tyc {
                id: (4321, 1234, 2),
                pflag: 'X',
                mean: None,
                bt: None,
                vt: Some(11.2),
                observed: (200.0, -45.0),
            },
            Tyc {
                bt: Some(12.3),
                vt: None,
                pflag: 'P',
                ..star((9537, 12121, 3), 359.5, 89.5, (0.0, 0.0), 0.0, 0.0)
            },
        ];
        let text: String = lines.iter().map(|t| tyc2_line(t) + "\r\n").collect();
        let cat = read_tycho2_from(&mut text.as_bytes(), Path::new("tyc2.dat")).unwrap();
        assert_eq!(cat.len(), 3);
        assert_eq!(cat.epoch_jyear(), 2000.0);
        let a = cat.star_by_id(tycho2_id(1, 8, 1), 2000.0).unwrap();
        assert!((a.mag - (9.0 - 0.090 * 0.5)).abs() < 1e-12);
        let at = star_vector(10f64.to_radians(), 20f64.to_radians());
        assert!(angular_separation(&a.direction, &at) < 1e-14);
        // Ten years later: moved √(100² + 200²)·10 mas.
        let a10 = cat.star_by_id(tycho2_id(1, 8, 1), 2010.0).unwrap();
        let moved = angular_separation(&a10.direction, &at) / MAS;
        assert!((moved - 500f64.sqrt() * 100.0).abs() < 1e-3, "{moved}");
        // X flag: observed position, no motion, VT only.
        let b = cat.star_by_id(4_321_012_342, 2030.0).unwrap();
        assert!(
            angular_separation(
                &b.direction,
                &star_vector(200f64.to_radians(), (-45f64).to_radians())
            ) < 1e-14
        );
        assert_eq!(b.mag, 11.2);
        // BT only.
        let c = cat.star_by_id(9_537_121_213, 2000.0).unwrap();
        assert_eq!(c.mag, 12.3);
        assert_eq!(cat.cone(&at, 1e-4, 12.0, 2000.0).len(), 1);
    }

    fn error_of(line: &str) -> String {
        read_tycho2_from(&mut line.as_bytes(), Path::new("tyc2.dat"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn malformed_records_name_line_and_column() {
        let good = tyc2_line(&star((1, 8, 1), 10.0, 20.0, (1.0, 2.0), 9.5, 9.0));
        // Line 3, bad pmDE.
        let mut bad = good.clone();
        bad.replace_range(52..55, "1e?");
        let m = error_of(&format!("{good}\n{good}\n{bad}\n"));
        assert!(
            m.starts_with("tyc2.dat:3: column 50 (pmDE, bytes 50-56)"),
            "{m}"
        );
        // Missing separator.
        let mut bad = good.clone();
        bad.replace_range(27..28, " ");
        let m = error_of(&bad);
        assert!(m.contains("tyc2.dat:1: column 28 (field separator)"), "{m}");
        // Mean position blank but flag says it is there.
        let mut bad = good.clone();
        bad.replace_range(15..27, &" ".repeat(12));
        let m = error_of(&bad);
        assert!(
            m.contains("column 16 (RAmdeg") && m.contains("blank"),
            "{m}"
        );
        // Unknown flag.
        let mut bad = good.clone();
        bad.replace_range(13..14, "Q");
        assert!(error_of(&bad).contains("column 14 (pflag"));
        // Both magnitudes blank.
        let m = error_of(&tyc2_line(&Tyc {
            bt: None,
            vt: None,
            ..star((1, 8, 1), 10.0, 20.0, (1.0, 2.0), 0.0, 0.0)
        }));
        assert!(
            m.contains("column 111") && m.contains("both magnitudes"),
            "{m}"
        );
        // Declination out of range.
        let m = error_of(&tyc2_line(&star(
            (1, 8, 1),
            10.0,
            91.0,
            (1.0, 2.0),
            9.5,
            9.0,
        )));
        assert!(m.contains("column 29 (declination)"), "{m}");
        // Wrong record length, and the supplement hint.
        let m = error_of(&good[..150]);
        assert!(m.contains("150 bytes"), "{m}");
        let m = error_of(&good[..122]);
        assert!(m.contains("supplement"), "{m}");
        // Bad TYC2.
        let mut bad = good;
        bad.replace_range(5..10, "0x008");
        assert!(error_of(&bad).contains("column 6 (TYC2, bytes 6-10)"));
    }
}
