//! What the fuzz campaigns (docs/fuzzing.md) found in the files navcal reads, through the real
//! binary: each hostile input is a clear error naming the file and what is wrong, exit
//! status 1, never a panic, an abort or an allocation of what the file asks for.

mod common;
use common::{fails_with, ok, s};

/// A scenario asking for a synthetic catalog of 4·10⁹ stars (160 GB of star table) is refused
/// before anything is allocated, by `simulate` and by `run` (which builds the catalog first).
#[test]
fn a_config_asking_for_billions_of_catalog_stars_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("scenario.toml");
    std::fs::write(&sc, "images = 10\n[catalog]\ncount = 4000000000\n").unwrap();
    let out = dir.path().join("sim");
    fails_with(
        &["simulate", s(&sc), "--out", s(&out)],
        &["catalog.count", "at most 25000000"],
    );
    assert!(!out.join("obs.csv").exists());
    let run = dir.path().join("run.toml");
    std::fs::write(
        &run,
        "[scenario]\nimages = 10\n[scenario.catalog]\ncount = 4000000000\n[calibration]\n",
    )
    .unwrap();
    fails_with(
        &["run", s(&run), "--out", s(&dir.path().join("run"))],
        &["4000000000 stars", "at most 25000000"],
    );
}

/// A lost-in-space database edited so that its checksum is right again (`seal`) but its
/// header asks for a cell size of 1e-300° (billions of bands) or its pattern table names a
/// star past the star table: `lis-db info` refuses it, naming the file.
#[test]
fn a_resealed_database_with_impossible_tables_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("db.lis");
    ok(&[
        "lis-db",
        "build",
        "--catalog",
        "synthetic:3:200000:7",
        "--fov-deg",
        "30..30",
        "--mag-limit",
        "4",
        "--region",
        "30,20,20",
        "--out",
        s(&db),
    ]);
    let good = std::fs::read(&db).unwrap();
    let mut cells = good.clone();
    cells[72..80].copy_from_slice(&1e-300f64.to_le_bytes());
    navcal_lis::seal(&mut cells);
    let edited = dir.path().join("edited.lis");
    std::fs::write(&edited, &cells).unwrap();
    fails_with(
        &["lis-db", "info", s(&edited)],
        &["edited.lis", "invalid build parameters"],
    );
    let mut count = good;
    count[88..96].copy_from_slice(&(1u64 << 61).to_le_bytes());
    navcal_lis::seal(&mut count);
    std::fs::write(&edited, &count).unwrap();
    fails_with(
        &["lis-db", "info", s(&edited)],
        &["edited.lis", "do not fit"],
    );
}

/// A scenario of no calibration images is an error, not an empty simulation with exit 0
/// (issue 27); no check images is fine.
#[test]
fn a_scenario_of_no_calibration_images_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("scenario.toml");
    std::fs::write(&sc, "images = 0\n").unwrap();
    let out = dir.path().join("sim");
    fails_with(
        &["simulate", s(&sc), "--out", s(&out)],
        &["scenario.toml", "images", "at least 1"],
    );
    assert!(!out.exists());
    std::fs::write(&sc, "images = 3\n[check]\nimages = 0\n").unwrap();
    ok(&["simulate", s(&sc), "--out", s(&out)]);
}
