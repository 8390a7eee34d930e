//! The synthetic catalog, navcal's default (docs/spec.md §7: "Tycho-2 stars brighter than
//! magnitude 12, about 2.5 million, about 60 per square degree"): stars uniform on the
//! sphere, without proper motion, with Tycho-2-like magnitude counts.
//!
//! Magnitudes follow a truncated exponential: the cumulative count rises as
//! `N(<m) ∝ 10^(0.45·m) − 10^(0.45·m_bright)` between `m_bright = −1` and the limit. The
//! slope 0.45 matches the classical star counts (log N(<6) ≈ 3.7, log N(<9) ≈ 5.1,
//! log N(<12) ≈ 6.4; slope 0.47 from 6 to 9 and 0.43 from 9 to 12), so at 2.5 million stars
//! brighter than 12 about 112 000 are brighter than 9 and 5 000 brighter than 6.
//!
//! Determinism: stars are drawn in fixed chunks of 65 536, chunk `k` from
//! `ChaCha8Rng::seed_from_u64(seed)` on stream `k`, so the catalog depends on the seed and
//! count only — not on the number of threads that drew it.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::index::PackedStar;
use super::{Catalog, CatalogError, CatalogStar, CubeGrid, IndexedCatalog, J2000};

/// Stars in the Tycho-2-like default.
pub const TYCHO2_LIKE_COUNT: usize = 2_500_000;
/// Magnitude limit of the Tycho-2-like default.
pub const TYCHO2_LIKE_MAG_LIMIT: f64 = 12.0;
/// Magnitude of the brightest synthetic stars.
pub const BRIGHTEST_MAG: f64 = -1.0;
/// `d log10 N(<m) / dm` of the synthetic magnitude distribution.
pub const LOG_COUNT_SLOPE: f64 = 0.45;

const CHUNK: usize = 1 << 16;

/// A deterministic synthetic star catalog; see the module documentation.
#[derive(Clone, Debug)]
pub struct SyntheticCatalog {
    seed: u64,
    mag_limit: f64,
    index: IndexedCatalog,
}

/// The most stars a synthetic catalog may have: 10 times Tycho-2-like, 1 GB of star table.
/// A config asking for more (a typo, a hostile file) is an error before anything is
/// allocated, not an allocation of up to 160 GB.
pub const MAX_SYNTHETIC_STARS: usize = 25_000_000;

impl SyntheticCatalog {
    /// `count` stars brighter than `mag_limit` (which must exceed −1, the brightest), drawn
    /// from `seed`.
    pub fn new(seed: u64, count: usize, mag_limit: f64) -> Result<Self, CatalogError> {
        if !(mag_limit.is_finite() && mag_limit > BRIGHTEST_MAG) {
            return Err(CatalogError::InvalidParameter(format!(
                "synthetic catalog magnitude limit {mag_limit} must be a number above \
                 {BRIGHTEST_MAG}"
            )));
        }
        if count > MAX_SYNTHETIC_STARS {
            return Err(CatalogError::InvalidParameter(format!(
                "synthetic catalog of {count} stars: at most {MAX_SYNTHETIC_STARS} (40 bytes \
                 each, held in memory)"
            )));
        }
        Ok(Self::generate(seed, count, mag_limit))
    }

    /// The default: 2.5 million stars brighter than magnitude 12.
    pub fn tycho2_like(seed: u64) -> Self {
        Self::generate(seed, TYCHO2_LIKE_COUNT, TYCHO2_LIKE_MAG_LIMIT)
    }

    fn generate(seed: u64, count: usize, mag_limit: f64) -> Self {
        let mut stars = vec![PackedStar::default(); count];
        // Inverse of the cumulative distribution F(m) = (10^(k(m−m0)) − 1)/(10^(k(M−m0)) − 1).
        let span = 10f64.powf(LOG_COUNT_SLOPE * (mag_limit - BRIGHTEST_MAG)) - 1.0;
        let per_mag = LOG_COUNT_SLOPE * std::f64::consts::LN_10;
        stars
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(chunk, stars)| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(chunk as u64);
                for (k, star) in stars.iter_mut().enumerate() {
                    // Uniform on the sphere: z uniform in [-1, 1), azimuth uniform.
                    let z: f64 = 2.0 * rng.gen::<f64>() - 1.0;
                    let phi: f64 = std::f64::consts::TAU * rng.gen::<f64>();
                    let u: f64 = rng.gen();
                    let rho = (1.0 - z * z).max(0.0).sqrt();
                    let (s, c) = phi.sin_cos();
                    *star = PackedStar {
                        v: [rho * c, rho * s, z],
                        mag: (BRIGHTEST_MAG + (u * span).ln_1p() / per_mag).min(mag_limit),
                        id: (chunk * CHUNK + k + 1) as u64,
                    };
                }
            });
        let name =
            format!("synthetic Tycho-2-like (seed {seed}, {count} stars, mag < {mag_limit})");
        let index =
            IndexedCatalog::from_parts(name, J2000, CubeGrid::for_star_count(count), stars, None);
        Self {
            seed,
            mag_limit,
            index,
        }
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn mag_limit(&self) -> f64 {
        self.mag_limit
    }

    /// The underlying index.
    pub fn index(&self) -> &IndexedCatalog {
        &self.index
    }

    pub fn into_index(self) -> IndexedCatalog {
        self.index
    }
}

impl Catalog for SyntheticCatalog {
    fn cone_into(
        &self,
        center: &Vector3<f64>,
        radius_rad: f64,
        mag_limit: f64,
        epoch_jyear: f64,
        out: &mut Vec<CatalogStar>,
    ) {
        self.index
            .cone_into(center, radius_rad, mag_limit, epoch_jyear, out)
    }

    fn len(&self) -> usize {
        self.index.len()
    }

    fn name(&self) -> &str {
        self.index.name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const SQ_DEG_SKY: f64 = 41_252.96;

    /// One full-size build shared by the statistics tests (it takes a fraction of a second).
    fn default_catalog() -> &'static SyntheticCatalog {
        static CAT: std::sync::OnceLock<SyntheticCatalog> = std::sync::OnceLock::new();
        CAT.get_or_init(|| {
            let t = std::time::Instant::now();
            let c = SyntheticCatalog::tycho2_like(2016);
            eprintln!("tycho2_like: {} stars in {:?}", c.len(), t.elapsed());
            c
        })
    }

    #[test]
    fn same_seed_same_catalog_other_seed_other_catalog() {
        let a = SyntheticCatalog::new(5, 200_000, 12.0).unwrap();
        let b = SyntheticCatalog::new(5, 200_000, 12.0).unwrap();
        let c = SyntheticCatalog::new(6, 200_000, 12.0).unwrap();
        let all = |s: &SyntheticCatalog| s.index().iter(2000.0).collect::<Vec<_>>();
        let (sa, sb, sc) = (all(&a), all(&b), all(&c));
        assert_eq!(sa.len(), 200_000);
        assert_eq!(sa, sb);
        assert_ne!(sa, sc);
        // Queries agree too (and the default is reproducible run to run).
        let q = Vector3::new(0.3, -0.4, 0.8).normalize();
        assert_eq!(
            a.cone(&q, 0.05, 12.0, 2000.0),
            b.cone(&q, 0.05, 12.0, 2000.0)
        );
        assert!(SyntheticCatalog::new(5, 10, -2.0).is_err());
        assert!(SyntheticCatalog::new(5, 10, f64::NAN).is_err());
        // A count beyond the limit is refused before the star table is allocated (4·10⁹
        // stars would be 160 GB).
        let e = SyntheticCatalog::new(5, 4_000_000_000, 12.0).err().unwrap();
        assert!(e.to_string().contains("at most 25000000"), "{e}");
    }

    /// The default has Tycho-2's census: 2.5 M stars below 12 (exact by construction),
    /// ~112 000 brighter than 9 (Tycho-2/Allen: ~120 000; accepted 90 000..140 000), ~5 000
    /// brighter than 6 (classical 4 800; accepted 3 500..7 000), all within [−1, 12].
    #[test]
    fn magnitude_distribution_is_tycho2_like() {
        let cat = default_catalog();
        assert_eq!(cat.len(), TYCHO2_LIKE_COUNT);
        let mut n9 = 0usize;
        let mut n6 = 0usize;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for s in cat.index().iter(2000.0) {
            n9 += (s.mag < 9.0) as usize;
            n6 += (s.mag < 6.0) as usize;
            lo = lo.min(s.mag);
            hi = hi.max(s.mag);
        }
        eprintln!("N(<9) = {n9}, N(<6) = {n6}, mags {lo}..{hi}");
        assert!((90_000..140_000).contains(&n9), "N(<9) = {n9}");
        assert!((3_500..7_000).contains(&n6), "N(<6) = {n6}");
        // Exact expectation of the model, to 4σ of the binomial.
        let expect9 = TYCHO2_LIKE_COUNT as f64 * (10f64.powf(0.45 * 10.0) - 1.0)
            / (10f64.powf(0.45 * 13.0) - 1.0);
        assert!(
            (n9 as f64 - expect9).abs() < 4.0 * expect9.sqrt(),
            "{n9} vs {expect9}"
        );
        assert!(lo >= BRIGHTEST_MAG && hi <= TYCHO2_LIKE_MAG_LIMIT);
        // The log-count slope between 9 and 12 is 0.45 (the truncation at −1 shifts it by
        // under 1e-5); binomial noise in N(<9) is ~0.0005.
        let slope = ((TYCHO2_LIKE_COUNT as f64).log10() - (n9 as f64).log10()) / 3.0;
        assert!((slope - 0.45).abs() < 0.01, "slope {slope}");
    }

    /// ~60.6 stars per square degree on average; cones of 1° radius anywhere hold that
    /// density within Poisson noise (±4σ, σ = √190), and a camera field of docs/spec.md §7
    /// (0.293° square, 0.0858 deg²) sees about 5.2 stars on average.
    #[test]
    fn stars_per_square_degree() {
        let cat = default_catalog();
        let mean_density = cat.len() as f64 / SQ_DEG_SKY;
        assert!((mean_density - 60.6).abs() < 0.1, "{mean_density}");
        let r = 1f64.to_radians();
        let cap_sq_deg = 2.0 * PI * (1.0 - r.cos()) * (180.0 / PI).powi(2);
        let expect = mean_density * cap_sq_deg;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut sum = 0.0;
        let trials = 400;
        for _ in 0..trials {
            let z: f64 = rng.gen_range(-1.0..1.0);
            let phi: f64 = rng.gen_range(0.0..2.0 * PI);
            let rho = (1.0 - z * z).sqrt();
            let c = Vector3::new(rho * phi.cos(), rho * phi.sin(), z);
            let n = cat.cone(&c, r, 12.0, 2000.0).len() as f64;
            assert!((n - expect).abs() < 4.5 * expect.sqrt(), "{n} vs {expect}");
            sum += n;
        }
        let mean = sum / trials as f64;
        assert!((mean - expect).abs() < 4.0 * (expect / trials as f64).sqrt());
        // Per camera field (0.293° x 0.293°).
        let per_image = mean_density * 0.293 * 0.293;
        assert!((per_image - 5.2).abs() < 0.1, "{per_image}");
    }

    /// A 0.3° cone on 2.5 M stars takes microseconds: time 20 000 queries (an average far
    /// below 100 µs even in an unoptimised build; release is ~1–2 µs).
    #[test]
    fn cone_queries_are_fast() {
        let cat = default_catalog();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let centers: Vec<Vector3<f64>> = (0..20_000)
            .map(|_| {
                let z: f64 = rng.gen_range(-1.0..1.0);
                let phi: f64 = rng.gen_range(0.0..2.0 * PI);
                let rho = (1.0 - z * z).sqrt();
                Vector3::new(rho * phi.cos(), rho * phi.sin(), z)
            })
            .collect();
        let r = 0.3f64.to_radians();
        let mut out = Vec::new();
        let mut found = 0;
        let t = std::time::Instant::now();
        for c in &centers {
            out.clear();
            cat.cone_into(c, r, 12.0, 2000.0, &mut out);
            found += out.len();
        }
        let per_query = t.elapsed().as_secs_f64() / centers.len() as f64;
        eprintln!(
            "0.3° cone on {} stars: {:.2} µs per query, {:.1} stars per cone",
            cat.len(),
            per_query * 1e6,
            found as f64 / centers.len() as f64
        );
        // 0.3° cone = 0.2827 deg² → ~17.1 stars.
        let mean = found as f64 / centers.len() as f64;
        assert!((mean - 17.1).abs() < 0.3, "{mean}");
        assert!(per_query < 100e-6, "{per_query} s per query");
    }

    /// The same answers as testing every star, on the full default catalog.
    #[test]
    fn default_catalog_index_equals_brute_force() {
        let cat = default_catalog();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for q in 0..20 {
            let z: f64 = rng.gen_range(-1.0..1.0);
            let phi: f64 = rng.gen_range(0.0..2.0 * PI);
            let rho = (1.0 - z * z).sqrt();
            let c = Vector3::new(rho * phi.cos(), rho * phi.sin(), z);
            let r = rng.gen_range(0.0..1.0f64).to_radians();
            let m = rng.gen_range(5.0..12.5);
            assert_eq!(
                cat.cone(&c, r, m, 2000.0),
                cat.index().cone_brute_force(&c, r, m, 2000.0),
                "query {q}"
            );
        }
    }
}
