//! The files of identification (docs/spec.md §14.3–§14.5): the stars file `extract` writes,
//! the attitude file `identify` reads, the star catalogs (Hipparcos, Tycho-2, Gaia, CSV),
//! and the lost-in-space database, opened and solved against.

use std::io::Cursor;
use std::path::Path;

use nalgebra::{Rotation3, Vector3};
use navcal_catalogs::{
    read_csv_from, read_gaia_bytes, read_hip2_from, read_tycho2_from, Catalog, GaiaProperMotion,
    IndexedCatalog,
};
use navcal_images::identify::attitude_input::read_attitudes;
use navcal_images::identify::stars_input::read_stars;
use navcal_lis::{seal, solve, Database, Field, SolveParams};

use crate::{scratch, Outcome};

fn message(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// A stars file (`identify --stars`).
pub fn stars_csv(data: &[u8]) -> Outcome {
    let path = scratch::file("STARS.csv", data);
    read_stars(&path).map(|_| ()).map_err(message)
}

/// An attitude file (`identify --attitude`, written by `render`).
pub fn attitude_csv(data: &[u8]) -> Outcome {
    let path = scratch::file("attitude.csv", data);
    read_attitudes(&path).map(|_| ()).map_err(message)
}

/// The cone queries `identify` makes of a catalog: the poles, the equator, an epoch far from
/// the catalog's (proper motion).
fn query(catalog: Result<IndexedCatalog, navcal_catalogs::CatalogError>) -> Outcome {
    let catalog = catalog.map_err(message)?;
    for (center, radius) in [
        (Vector3::z(), 0.2),
        (-Vector3::z(), 3.2),
        (Vector3::new(0.6, 0.8, 0.0), 1e-3),
    ] {
        let _ = catalog.cone(&center, radius, 12.0, 2030.0);
    }
    Ok(())
}

/// A Hipparcos `hip2.dat`.
pub fn catalog_hip2(data: &[u8]) -> Outcome {
    query(read_hip2_from(
        &mut Cursor::new(data),
        Path::new("hip2.dat"),
    ))
}

/// A Tycho-2 `tyc2.dat`.
pub fn catalog_tycho2(data: &[u8]) -> Outcome {
    query(read_tycho2_from(
        &mut Cursor::new(data),
        Path::new("tyc2.dat"),
    ))
}

/// A Gaia DR3 `GDR3` binary.
pub fn catalog_gaia(data: &[u8]) -> Outcome {
    let path = Path::new("gaia.bin");
    query(read_gaia_bytes(data, path, GaiaProperMotion::Auto))
}

/// A star CSV catalog.
pub fn catalog_csv(data: &[u8]) -> Outcome {
    query(read_csv_from(
        &mut Cursor::new(data),
        Path::new("stars.csv"),
    ))
}

/// A lost-in-space database, as `lis-db info` and `identify --lis-db` open it, and one solve.
pub fn lis_db(data: &[u8]) -> Outcome {
    let db = Database::from_bytes(data.to_vec(), "db.lis").map_err(message)?;
    solve_own_stars(&db);
    Ok(())
}

/// [`lis_db`] with the checksum made right first, so the fuzzer's changes reach the checks
/// and the look-ups behind it.
pub fn lis_db_sealed(data: &[u8]) -> Outcome {
    let mut bytes = data.to_vec();
    seal(&mut bytes);
    lis_db(&bytes)
}

/// A solve of the database's first stars seen from the first one: the look-ups of the hash
/// table, the star table and the cell index that an image's solve makes.
fn solve_own_stars(db: &Database) {
    let h = db.header();
    let n = h.star_count.min(12) as u32;
    if n == 0 {
        return;
    }
    let (first, _, _) = db.star_entry(0);
    let Some(r) = Rotation3::rotation_between(&first, &Vector3::z()) else {
        return;
    };
    let dirs: Vec<Vector3<f64>> = (0..n)
        .map(|i| r * db.star_entry(i).0)
        .filter(|d| d.iter().all(|x| x.is_finite()) && d.z > 0.1)
        .map(|d| d.normalize())
        .collect();
    let half = (h.fov_max_deg.clamp(0.5, 60.0) / 2.0).to_radians().tan();
    let field = Field {
        x_min: -half,
        x_max: half,
        y_min: -half,
        y_max: half,
    };
    let mut p = SolveParams::for_range(h.fov_min_deg, h.fov_max_deg, 1e-3);
    p.pattern_stars = 8;
    p.verify_stars = 12;
    p.max_hypotheses = 64;
    let _ = solve(db, &dirs, &field, &p);
}
