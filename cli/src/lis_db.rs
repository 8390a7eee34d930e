//! `navcal lis-db` (docs/spec.md §14.5): builds a lost-in-space pattern database from a
//! catalog (navcal_lis::build_database) and writes it, or prints what a database file holds.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use navcal_images::identify::catalog_choice::open_catalog;
use navcal_lis::{build_database, BuildParams, Database, Region};

#[derive(Args, Debug)]
pub struct LisDbArgs {
    #[command(subcommand)]
    pub command: LisDbCommand,
}

#[derive(Subcommand, Debug)]
pub enum LisDbCommand {
    /// Build a database for a field-of-view range and a magnitude limit.
    #[command(after_help = "Example:
  navcal lis-db build --catalog synthetic:2016:112000:9 --fov-deg 8..16 --mag-limit 7 --out lis-8-16.db
With a catalog file: --catalog hip2.dat (Tycho-2, Hipparcos, Gaia or CSV). For narrow fields,
--region RA,DEC,RADIUS (degrees) builds only a cap of the sky, e.g. --fov-deg 0.25..0.35
--mag-limit 12 --region 30,40,3 on the full synthetic catalog. The file is versioned and
checksummed; identify --lis-db FILE memory-maps it.")]
    Build(BuildArgs),
    /// Print a database file's build parameters and sizes.
    Info {
        /// The database file.
        db: PathBuf,
    },
}

#[derive(Args, Debug)]
pub struct BuildArgs {
    /// `synthetic[:SEED[:COUNT[:MAG_LIMIT]]]` or a catalog file (Tycho-2, Hipparcos, Gaia, CSV).
    #[arg(long)]
    pub catalog: String,
    /// Format of the catalog file (tycho2 | hip2 | gaia | csv; detected when omitted).
    #[arg(long)]
    pub catalog_format: Option<String>,
    /// Range of the horizontal fields of view solved, degrees: `MIN..MAX` (or one value).
    #[arg(long, value_parser = parse_fov_range)]
    pub fov_deg: (f64, f64),
    /// Faintest catalog magnitude used.
    #[arg(long, allow_negative_numbers = true)]
    pub mag_limit: f64,
    /// Epoch of the star positions, Julian years.
    #[arg(long, default_value_t = 2016.0)]
    pub epoch: f64,
    /// Only a cap of the sky, `RA_DEG,DEC_DEG,RADIUS_DEG` (narrow-field experiments).
    #[arg(long, value_parser = parse_region, allow_negative_numbers = true)]
    pub region: Option<Region>,
    /// Bins per unit of edge ratio in the hash key.
    #[arg(long, default_value_t = 50)]
    pub pattern_bins: u32,
    /// The database file to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// `MIN..MAX` or `F`, degrees.
pub fn parse_fov_range(s: &str) -> Result<(f64, f64), String> {
    let num = |t: &str| {
        t.trim().parse::<f64>().map_err(|_| {
            format!("{t:?} is not a number of degrees (expected MIN..MAX, e.g. 8..16)")
        })
    };
    let (lo, hi) = match s.split_once("..") {
        Some((a, b)) => (num(a)?, num(b)?),
        None => {
            let v = num(s)?;
            (v, v)
        }
    };
    if !(lo > 0.0 && lo <= hi && hi.is_finite()) {
        return Err(format!("field-of-view range {s:?}: need 0 < MIN <= MAX"));
    }
    Ok((lo, hi))
}

fn parse_region(s: &str) -> Result<Region, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("region {s:?}: expected RA_DEG,DEC_DEG,RADIUS_DEG"))?;
    match v[..] {
        [ra_deg, dec_deg, radius_deg] => Ok(Region {
            ra_deg,
            dec_deg,
            radius_deg,
        }),
        _ => Err(format!("region {s:?}: expected RA_DEG,DEC_DEG,RADIUS_DEG")),
    }
}

pub fn lis_db_cmd(a: LisDbArgs) -> Result<()> {
    match a.command {
        LisDbCommand::Build(b) => {
            build_files(&b)?;
            let catalog = open_catalog(&b.catalog, b.catalog_format.as_deref())
                .with_context(|| format!("catalog {}", b.catalog))?;
            let t = std::time::Instant::now();
            let db = build_database(
                catalog.as_ref(),
                &BuildParams {
                    fov_min_deg: b.fov_deg.0,
                    fov_max_deg: b.fov_deg.1,
                    mag_limit: b.mag_limit,
                    epoch_jyear: b.epoch,
                    region: b.region,
                    pattern_bins: b.pattern_bins,
                },
            )?;
            // The CLI's outputs all go through the one atomic writer (unnamed until complete).
            navcal_io::atomic::write_atomic(&b.out, db.bytes())
                .with_context(|| format!("writing {}", b.out.display()))?;
            let h = db.header();
            eprintln!(
                "navcal: wrote {} ({:.1} MB): {} patterns over {} scales, {} stars, from {} in {:.1} s",
                b.out.display(),
                db.bytes().len() as f64 / 1e6,
                h.pattern_count,
                h.scales,
                h.star_count,
                h.catalog_name,
                t.elapsed().as_secs_f64()
            );
            Ok(())
        }
        LisDbCommand::Info { db } => {
            let db = Database::open(&db)?;
            let h = db.header();
            println!("file: {}", db.path().display());
            println!("format version: {}", h.version);
            // Two counts that differ: the catalog as read, and the stars kept from it (brighter
            // than mag_limit, in the region), which the patterns are made of.
            println!(
                "catalog: {} ({} stars read)",
                h.catalog_name, h.catalog_star_count
            );
            println!("fov_deg: {}..{}", h.fov_min_deg, h.fov_max_deg);
            println!("mag_limit: {}", h.mag_limit);
            println!("epoch: {}", h.epoch_jyear);
            match h.region {
                Some(r) => println!(
                    "region: ra {} dec {} radius {} deg",
                    r.ra_deg, r.dec_deg, r.radius_deg
                ),
                None => println!("region: full sky"),
            }
            println!("scales: {}", h.scales);
            println!("patterns: {} in {} slots", h.pattern_count, h.slot_count);
            println!(
                "stars kept: {} of the catalog's {} (mag ≤ {}{})",
                h.star_count,
                h.catalog_star_count,
                h.mag_limit,
                if h.region.is_some() {
                    ", in the region"
                } else {
                    ""
                }
            );
            println!("bytes: {}", db.bytes().len());
            Ok(())
        }
    }
}

/// The files `lis-db build` reads and writes.
fn build_files(a: &BuildArgs) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .input_opt("--catalog", crate::run_files::catalog_file(&a.catalog))
        .output("--out", &a.out)
        .check()?;
    Ok(())
}
