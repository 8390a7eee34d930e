//! Background and noise maps of a star image (docs/spec.md §14.3, the SExtractor/SEP
//! approach): per tile a sigma-clipped estimate of the sky level (SExtractor's mode
//! `2.5·median − 1.5·mean` when the clipped histogram is only mildly skewed, the median
//! otherwise) and of its standard deviation, a 3 × 3 median filter over the tile grid (a
//! bright star filling one tile must not raise the sky under it), then bilinear
//! interpolation between tile centres.
//!
//! Speed (docs/benchmarks.md "Star extraction"): the clipping runs on a histogram of the
//! tile (SEP's way, O(n) instead of a sort per round), and the maps are never materialised:
//! [`Background::level_row`] and [`Background::noise_row`] evaluate one row of the
//! interpolation from the tile grid when a pass needs it (linear ramps between tile
//! centres, which vectorise), [`Background::level_at`] one pixel.
//!
//! The noise floor (docs/spec.md §14.3): a tile's clipped σ is never below what the data
//! must hold, `√(q²/12 + r²)`: `q²/12` the variance of rounding to the data's quantum `q`
//! (integer-valued data: the greatest common divisor of the pixel values' differences, 1
//! for raw counts, 257 for 8-bit data stretched to 16 bits; none for float data), `r` the
//! read noise when it is given. On a dark 8-bit frame whose sky is 1–2 DN the clipping
//! leaves one value and a σ of 0, and a threshold of k·0 detects every pixel. The sky's
//! photon noise is no floor: its level holds an unknown bias.

use crate::raster::Image;

/// Clipping at ±3σ about the median, as SExtractor.
const CLIP_SIGMA: f64 = 3.0;
const CLIP_ITERATIONS: usize = 8;
/// Histogram bins per σ of the tile (float data): the median and the clipping bounds are
/// resolved to 1/32 σ, far below a 64 × 64 tile's own statistical error (≈ σ/50).
const BINS_PER_SIGMA: f64 = 32.0;
/// Half-width of the histogram, σ: values beyond are dropped before the first round.
const HIST_HALF_SIGMA: f64 = 6.0;
/// The histogram is rebuilt about the clipped result when its bins are coarser than
/// σ/16 (a bright star inflated the first σ), at most this many times.
const MAX_REBUILDS: usize = 3;

/// Sky level and noise at every pixel, held as tile grids and interpolated on demand.
#[derive(Debug, Clone)]
pub struct Background {
    width: usize,
    height: usize,
    nx: usize,
    level_grid: Vec<f32>,
    noise_grid: Vec<f32>,
    /// Per column: the two bracketing tile columns and the weight of the second.
    cols: Vec<Bracket>,
    /// The columns' weights alone, contiguous (the row interpolation streams them).
    col_f: Vec<f32>,
    /// Per row: the two bracketing tile rows and the weight of the second.
    rows: Vec<Bracket>,
    /// Runs of columns sharing a bracket: `(first column, end column, left, right tile)`.
    segments: Vec<(usize, usize, usize, usize)>,
    /// Median of the tile noises after filtering: one number for thresholds that need it.
    global_noise: f32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Bracket {
    lo: usize,
    hi: usize,
    f: f32,
}

impl Background {
    /// Maps of `image` from tiles of `tile` × `tile` pixels (the last tile of a row or
    /// column takes the remainder; an image smaller than a tile is one tile), the noise no
    /// lower than the quantisation floor (the module's doc).
    pub fn estimate(image: &Image, tile: usize) -> Self {
        Self::estimate_with_read_noise(image, tile, None)
    }

    /// [`Background::estimate`] with the read noise `read_noise` (ADU) in the noise floor.
    pub fn estimate_with_read_noise(image: &Image, tile: usize, read_noise: Option<f64>) -> Self {
        let q = quantum(image);
        Self::estimate_with_floor(image, tile, floor_of(q, read_noise), q.unwrap_or(0.0))
    }

    /// [`Background::estimate`] with every tile's σ at least `floor` ADU; `quantum` is the
    /// data's step (0 for float data; see [`clipped_mode`]).
    fn estimate_with_floor(image: &Image, tile: usize, floor: f64, quantum: f64) -> Self {
        let (w, h) = (image.width(), image.height());
        let tile = tile.max(8);
        let nx = w.div_ceil(tile).max(1);
        let ny = h.div_ceil(tile).max(1);
        let mut levels = vec![0f32; nx * ny];
        let mut noises = vec![0f32; nx * ny];
        // One histogram buffer for every tile: no allocation per tile.
        let mut hist = Vec::new();
        for ty in 0..ny {
            let l0 = ty * tile;
            let l1 = ((ty + 1) * tile).min(h);
            for tx in 0..nx {
                let s0 = tx * tile;
                let s1 = ((tx + 1) * tile).min(w);
                let rows: Vec<&[f32]> = (l0..l1).map(|l| &image.row(l)[s0..s1]).collect();
                let (level, noise) = clipped_mode(&rows, &mut hist, quantum);
                levels[ty * nx + tx] = level;
                noises[ty * nx + tx] = noise.max(floor as f32);
            }
        }
        let levels = median_filter_3x3(&levels, nx, ny);
        let noises = median_filter_3x3(&noises, nx, ny);
        let mut sorted = noises.clone();
        let global_noise = median(&mut sorted);
        Self::from_grids(w, h, tile, nx, ny, levels, noises, global_noise)
    }

    /// A flat background (for tests and for callers that know the sky).
    pub fn flat(width: usize, height: usize, level: f32, noise: f32) -> Self {
        let tile = width.max(height).max(1);
        Self::from_grids(width, height, tile, 1, 1, vec![level], vec![noise], noise)
    }

    #[allow(clippy::too_many_arguments)]
    fn from_grids(
        w: usize,
        h: usize,
        tile: usize,
        nx: usize,
        ny: usize,
        level_grid: Vec<f32>,
        noise_grid: Vec<f32>,
        global_noise: f32,
    ) -> Self {
        // Tile centres sit at `(i + ½)·tile − ½` (the last tile's centre at the middle of
        // its remainder); beyond the outermost centres the nearest two extrapolate.
        let centres = |n: usize, len: usize| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let a = (i * tile).min(len) as f64;
                    let b = ((i + 1) * tile).min(len) as f64;
                    (a + b) / 2.0 - 0.5
                })
                .collect()
        };
        let bracket = |c: &[f64], p: f64| -> Bracket {
            if c.len() == 1 {
                return Bracket {
                    lo: 0,
                    hi: 0,
                    f: 0.0,
                };
            }
            let i = c.partition_point(|&x| x <= p).clamp(1, c.len() - 1) - 1;
            Bracket {
                lo: i,
                hi: i + 1,
                f: ((p - c[i]) / (c[i + 1] - c[i])) as f32,
            }
        };
        let cx = centres(nx, w);
        let cy = centres(ny, h);
        let cols: Vec<Bracket> = (0..w).map(|s| bracket(&cx, s as f64)).collect();
        let rows: Vec<Bracket> = (0..h).map(|l| bracket(&cy, l as f64)).collect();
        let mut segments = Vec::new();
        let mut s = 0;
        while s < w {
            let b = cols[s];
            let mut e = s + 1;
            while e < w && cols[e].lo == b.lo && cols[e].hi == b.hi {
                e += 1;
            }
            segments.push((s, e, b.lo, b.hi));
            s = e;
        }
        Self {
            width: w,
            height: h,
            nx,
            level_grid,
            noise_grid,
            col_f: cols.iter().map(|c| c.f).collect(),
            cols,
            rows,
            segments,
            global_noise,
        }
    }

    /// One row of a grid's interpolation into `out` (the image's width).
    fn grid_row(&self, grid: &[f32], l: usize, out: &mut [f32]) {
        assert_eq!(out.len(), self.width, "a row of the image's width");
        let r = self.rows[l];
        let nx = self.nx;
        let at = |x: usize| grid[r.lo * nx + x] + r.f * (grid[r.hi * nx + x] - grid[r.lo * nx + x]);
        for &(s0, s1, x0, x1) in &self.segments {
            let (a, b) = (at(x0), at(x1));
            let d = b - a;
            for (o, f) in out[s0..s1].iter_mut().zip(&self.col_f[s0..s1]) {
                *o = a + f * d;
            }
        }
    }

    fn grid_at(&self, grid: &[f32], s: usize, l: usize) -> f32 {
        let (r, c) = (self.rows[l], self.cols[s]);
        let g = |y: usize, x: usize| grid[y * self.nx + x];
        let a = g(r.lo, c.lo) + c.f * (g(r.lo, c.hi) - g(r.lo, c.lo));
        let b = g(r.hi, c.lo) + c.f * (g(r.hi, c.hi) - g(r.hi, c.lo));
        a + r.f * (b - a)
    }

    /// The sky level of row `l` into `out` (length: the image's width).
    pub fn level_row(&self, l: usize, out: &mut [f32]) {
        self.grid_row(&self.level_grid, l, out)
    }

    /// The noise σ of row `l` into `out` (length: the image's width).
    pub fn noise_row(&self, l: usize, out: &mut [f32]) {
        self.grid_row(&self.noise_grid, l, out)
    }

    pub fn level_at(&self, s: usize, l: usize) -> f32 {
        self.grid_at(&self.level_grid, s, l)
    }

    pub fn noise_at(&self, s: usize, l: usize) -> f32 {
        self.grid_at(&self.noise_grid, s, l)
    }

    pub fn global_noise(&self) -> f32 {
        self.global_noise
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }
}

/// The quantum of `image`'s values: the greatest common divisor of the differences of its
/// finite values when they are all integers below 2²² in magnitude (1 when they are all
/// equal), `None` for float data.
pub fn quantum(image: &Image) -> Option<f64> {
    let mut px = image.pixels().iter().copied().filter(|v| v.is_finite());
    let first = px.next()?;
    let integer = |v: f32| v.abs() < 4_194_304.0 && (v + MAGIC) - MAGIC == v;
    if !integer(first) {
        return None;
    }
    let mut g = 0u32;
    for v in px {
        if !integer(v) {
            return None;
        }
        if g != 1 {
            g = gcd(g, (v - first).abs() as u32);
        }
    }
    Some(if g == 0 { 1.0 } else { f64::from(g) })
}

fn gcd(mut a: u32, mut b: u32) -> u32 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// The least per-pixel σ of `image`, ADU: `√(q²/12 + r²)` of its [`quantum`] `q` (0 for
/// float data) and the read noise `r` (module doc).
pub fn noise_floor(image: &Image, read_noise: Option<f64>) -> f64 {
    floor_of(quantum(image), read_noise)
}

fn floor_of(quantum: Option<f64>, read_noise: Option<f64>) -> f64 {
    let (q, r) = (quantum.unwrap_or(0.0), read_noise.unwrap_or(0.0));
    (q * q / 12.0 + r * r).sqrt()
}

/// Median of `v` (reorders it); 0 for an empty slice.
fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let k = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    *m
}

/// 1.5·2²³: adding it to an f32 of magnitude below 2²² rounds it to an integer held in the
/// low mantissa bits (to-nearest), without the saturating float-to-int conversion's
/// branches: the integrality test and the histogram's bin index use it.
const MAGIC: f32 = 12_582_912.0;

/// Lanes of the chunked sums: independent accumulators the compiler keeps in one vector.
const LANES: usize = 8;

/// Count, mean and standard deviation of the finite values of a tile, and whether they
/// are all integers (a camera's raw counts).
fn moments(rows: &[&[f32]]) -> (usize, f64, f64, bool) {
    let reference = rows
        .iter()
        .flat_map(|r| r.iter())
        .copied()
        .find(|v| v.is_finite())
        .unwrap_or(0.0);
    let (mut n, mut sum, mut sq) = (0usize, 0f64, 0f64);
    let mut integral = true;
    for row in rows {
        // Per row in f32 lanes about a reference value (64 values: no precision lost that
        // matters for a starting point), then f64 across rows.
        let (mut c, mut a, mut q) = ([0u32; LANES], [0f32; LANES], [0f32; LANES]);
        let mut frac = [0f32; LANES];
        let mut chunks = row.chunks_exact(LANES);
        for ch in &mut chunks {
            for i in 0..LANES {
                let v = ch[i];
                let ok = v.abs() < f32::INFINITY;
                let d = if ok { v - reference } else { 0.0 };
                c[i] += ok as u32;
                a[i] += d;
                q[i] += d * d;
                frac[i] += if ok {
                    ((v + MAGIC) - MAGIC - v).abs()
                } else {
                    0.0
                };
            }
        }
        for &v in chunks.remainder() {
            if v.is_finite() {
                let d = v - reference;
                n += 1;
                sum += d as f64;
                sq += (d * d) as f64;
                integral &= (v + MAGIC) - MAGIC == v;
            }
        }
        n += c.iter().sum::<u32>() as usize;
        sum += a.iter().map(|&v| v as f64).sum::<f64>();
        sq += q.iter().map(|&v| v as f64).sum::<f64>();
        integral &= frac.iter().all(|&f| f == 0.0);
    }
    if n == 0 {
        return (0, 0.0, 0.0, integral);
    }
    let mean = sum / n as f64;
    let var = ((sq - sum * mean) / (n as f64 - 1.0).max(1.0)).max(0.0);
    (n, reference as f64 + mean, var.sqrt(), integral)
}

/// A histogram of a tile: bin `b` (1-based; 0 and `nb + 1` hold what falls below and
/// above) covers `[lo + (b − 1)·width, lo + b·width)`.
struct Histogram {
    lo: f64,
    width: f64,
    nb: usize,
}

impl Histogram {
    /// Bins about `centre` ± `HIST_HALF_SIGMA`·σ: of σ/32 for float data, and for integer
    /// data of an odd whole number of counts centred on integers (so a bin's centre is the
    /// mean of the integers in it).
    fn new(centre: f64, sigma: f64, integral: bool) -> Self {
        let half = HIST_HALF_SIGMA * sigma;
        if integral {
            let mut width = (sigma / BINS_PER_SIGMA).floor().max(1.0);
            if (width as u64).is_multiple_of(2) {
                width += 1.0;
            }
            let nb = (2.0 * half / width).ceil() as usize + 1;
            let first_centre = centre.round() - (nb / 2) as f64 * width;
            Self {
                lo: first_centre - 0.5 * width,
                width,
                nb,
            }
        } else {
            let width = sigma / BINS_PER_SIGMA;
            Self {
                lo: centre - half,
                width,
                nb: (2.0 * half / width).ceil() as usize,
            }
        }
    }

    fn centre(&self, b: usize) -> f64 {
        self.lo + (b as f64 - 0.5) * self.width
    }

    /// The real bin whose centre is the first at or above `v` (clamped to 1..=nb).
    fn first_at_or_above(&self, v: f64) -> usize {
        let b = ((v - self.lo) / self.width + 0.5).ceil();
        (b.max(1.0) as usize).min(self.nb + 1)
    }

    fn last_at_or_below(&self, v: f64) -> usize {
        let b = ((v - self.lo) / self.width + 0.5).floor();
        (b.max(0.0) as usize).min(self.nb)
    }

    fn fill(&self, rows: &[&[f32]], counts: &mut Vec<u32>) {
        counts.clear();
        counts.resize(self.nb + 2, 0);
        let (lo, inv, top) = (
            self.lo as f32,
            (1.0 / self.width) as f32,
            (self.nb + 1) as f32,
        );
        let base = MAGIC.to_bits();
        for row in rows {
            for &v in *row {
                // round(t + ½) = ⌊t⌋ + 1 is the 1-based bin; NaN lands in bin 0 (`max`
                // drops it), ±∞ in the outer bins.
                let y = ((v - lo) * inv + 0.5).max(0.0).min(top);
                counts[((y + MAGIC).to_bits() - base) as usize] += 1;
            }
        }
    }
}

/// Below this many quanta of σ the median and the mode of integer data are the step's
/// multiples, off by up to half a step (on a sky of 1.4 DN, σ 0.5 DN: the median is 1 DN,
/// 0.8σ low, and a 5σ threshold on the matched-filtered image becomes ~2σ): the clipped
/// mean is the sky level there.
const COARSE_QUANTA: f64 = 1.5;

/// Sigma-clipped sky estimate of one tile (its rows): `(level, σ)`; `quantum` the data's
/// step (0 for float data).
#[allow(clippy::needless_range_loop)] // bins b0..=b1 index counts and centres alike
fn clipped_mode(rows: &[&[f32]], counts: &mut Vec<u32>, quantum: f64) -> (f32, f32) {
    let (n, mean0, sd0, integral) = moments(rows);
    if n == 0 {
        return (0.0, 0.0);
    }
    if sd0 == 0.0 {
        return (mean0 as f32, 0.0);
    }
    let mut hist = Histogram::new(mean0, sd0, integral);
    let (mut mean, mut sd, mut med) = (mean0, sd0, mean0);
    for build in 0..=MAX_REBUILDS {
        hist.fill(rows, counts);
        let (mut b0, mut b1) = (1, hist.nb);
        let exact = integral && hist.width == 1.0;
        for _ in 0..CLIP_ITERATIONS {
            let (mut cnt, mut sum) = (0u64, 0f64);
            for b in b0..=b1 {
                cnt += counts[b] as u64;
                sum += counts[b] as f64 * hist.centre(b);
            }
            if cnt == 0 {
                break;
            }
            mean = sum / cnt as f64;
            let mut ss = 0f64;
            for b in b0..=b1 {
                ss += counts[b] as f64 * (hist.centre(b) - mean).powi(2);
            }
            sd = (ss / (cnt as f64 - 1.0).max(1.0)).sqrt();
            // The upper median (element n/2 of the sorted values), as a sort would give:
            // exact for integer data in bins of one count, interpolated linearly in rank
            // within its bin otherwise.
            let k = cnt / 2;
            let mut cum = 0u64;
            for b in b0..=b1 {
                let c = counts[b] as u64;
                if cum + c > k {
                    med = if exact {
                        hist.centre(b)
                    } else {
                        let into = (k - cum) as f64 + 0.5;
                        hist.centre(b) + (into / c as f64 - 0.5) * hist.width
                    };
                    break;
                }
                cum += c;
            }
            let nb0 = b0.max(hist.first_at_or_above(med - CLIP_SIGMA * sd));
            let nb1 = b1.min(hist.last_at_or_below(med + CLIP_SIGMA * sd));
            if (nb0, nb1) == (b0, b1) || nb0 > nb1 {
                break;
            }
            (b0, b1) = (nb0, nb1);
        }
        let coarse = hist.width > sd / 16.0 && !(integral && hist.width <= 1.0);
        if !coarse || sd == 0.0 || build == MAX_REBUILDS {
            break;
        }
        hist = Histogram::new(med, sd, integral);
    }
    // SExtractor's rule: the mode estimate where the clipped distribution is close to
    // symmetric, the median where a crowded tile skews it.
    let level = if quantum > 0.0 && sd < COARSE_QUANTA * quantum {
        mean
    } else if sd > 0.0 && ((mean - med) / sd).abs() < 0.3 {
        2.5 * med - 1.5 * mean
    } else {
        med
    };
    (level as f32, sd as f32)
}

/// 3 × 3 median of the tile grid. Beyond the grid's border a tile is extrapolated linearly
/// from the two nearest (`2·g₀ − g₁`), so a sky gradient is not bent at the image edges, as
/// a truncated or mirrored window would.
fn median_filter_3x3(grid: &[f32], nx: usize, ny: usize) -> Vec<f32> {
    let at = |x: i64, y: i64| -> f32 {
        // Extrapolate one axis at a time; a grid one tile wide is constant along it.
        let ext = |i: i64, n: usize| -> (usize, usize, f32) {
            let last = n as i64 - 1;
            if i < 0 && n > 1 {
                (0, 1, -1.0)
            } else if i > last && n > 1 {
                (last as usize, last as usize - 1, -1.0)
            } else {
                (i.clamp(0, last) as usize, i.clamp(0, last) as usize, 0.0)
            }
        };
        let (x0, x1, fx) = ext(x, nx);
        let (y0, y1, fy) = ext(y, ny);
        let g = |xx: usize, yy: usize| grid[yy * nx + xx];
        // v = g(x0) + f·(g(x1) − g(x0)) along each axis with f = −1: 2·g0 − g1.
        let row = |yy: usize| g(x0, yy) + fx * (g(x1, yy) - g(x0, yy));
        row(y0) + fy * (row(y1) - row(y0))
    };
    let mut out = vec![0f32; grid.len()];
    let mut window = Vec::with_capacity(9);
    for y in 0..ny {
        for x in 0..nx {
            window.clear();
            for dy in -1..=1 {
                for dx in -1..=1 {
                    window.push(at(x as i64 + dx, y as i64 + dy));
                }
            }
            out[y * nx + x] = median(&mut window);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_quantum_and_the_floor_of_integer_data() {
        let img = |v: Vec<f32>| Image::new(v.len(), 1, v).unwrap();
        assert_eq!(quantum(&img(vec![1.0, 2.0, 1.0, 1.0])), Some(1.0));
        assert_eq!(
            quantum(&img(vec![257.0, 514.0, 257.0, 1028.0])),
            Some(257.0)
        );
        assert_eq!(quantum(&img(vec![3.0, 3.0])), Some(1.0));
        assert_eq!(quantum(&img(vec![1.0, 1.5])), None);
        let f = noise_floor(&img(vec![1.0, 2.0]), None);
        assert!((f - 12f64.powf(-0.5)).abs() < 1e-12, "{f}");
        let f = noise_floor(&img(vec![1.0, 2.5]), Some(3.0));
        assert_eq!(f, 3.0);
        // A tile of 1s with a few 2s: clipping leaves the 1s and σ = 0; the floor holds.
        let mut v = vec![1f32; 64 * 64];
        for i in (0..v.len()).step_by(40) {
            v[i] = 2.0;
        }
        let bg = Background::estimate(&Image::new(64, 64, v).unwrap(), 64);
        let n = bg.global_noise() as f64;
        assert!((n - 0.288_675).abs() < 1e-5, "{n}");
    }
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn flat_sky_with_a_gradient_and_stars_is_recovered() {
        let (w, h) = (256, 192);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 10.0).unwrap();
        let sky = |s: usize, l: usize| 1000.0 + 0.2 * s as f64 + 0.1 * l as f64;
        let mut px = vec![0f32; w * h];
        for l in 0..h {
            for s in 0..w {
                px[l * w + s] = (sky(s, l) + noise.sample(&mut rng)) as f32;
            }
        }
        // Bright "stars": a few hundred pixels far above the sky.
        for k in 0..40 {
            let (s, l) = ((k * 37) % w, (k * 53) % h);
            px[l * w + s] += 5000.0;
        }
        let img = Image::new(w, h, px).unwrap();
        let bg = Background::estimate(&img, 64);
        // Inside the outer tile centres the map interpolates; beyond them (the outer half
        // tile) it extrapolates, which doubles the tile estimates' own noise at the corners.
        let (mut inner, mut outer) = (0f64, 0f64);
        for l in (0..h).step_by(3) {
            for s in (0..w).step_by(3) {
                let e = (bg.level_at(s, l) as f64 - sky(s, l)).abs();
                if (32..w - 32).contains(&s) && (32..h - 32).contains(&l) {
                    inner = inner.max(e);
                } else {
                    outer = outer.max(e);
                }
            }
        }
        eprintln!("worst sky error: {inner} ADU inside, {outer} ADU at the edges");
        // The tile estimate's own noise is ~2·10/√4096 ≈ 0.3 ADU (the mode estimator is
        // noisier than the mean).
        assert!(inner < 1.0, "worst sky error inside {inner}");
        assert!(outer < 2.5, "worst sky error at the edges {outer}");
        // A tile's σ also holds the sky gradient across it (uniform over 0.2·64 and 0.1·64
        // ADU): √(10² + 12.8²/12 + 6.4²/12) = 10.82 ADU, a little less after clipping.
        let expected = (100.0f64 + 12.8f64.powi(2) / 12.0 + 6.4f64.powi(2) / 12.0).sqrt();
        let got = bg.global_noise() as f64;
        assert!((got - expected).abs() < 0.4, "noise {got} vs {expected}");
    }
}
