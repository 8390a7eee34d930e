//! Background and noise maps of a star image (docs/spec.md §14.3, the SExtractor/SEP
//! approach): per tile a sigma-clipped estimate of the sky level (SExtractor's mode
//! `2.5·median − 1.5·mean` when the clipped histogram is only mildly skewed, the median
//! otherwise) and of its standard deviation, a 3 × 3 median filter over the tile grid (a
//! bright star filling one tile must not raise the sky under it), then bilinear
//! interpolation between tile centres to every pixel.

use crate::raster::Image;

/// Clipping at ±3σ about the median, as SExtractor.
const CLIP_SIGMA: f32 = 3.0;
const CLIP_ITERATIONS: usize = 8;

/// Sky level and noise at every pixel (row-major, the image's layout).
#[derive(Debug, Clone)]
pub struct Background {
    width: usize,
    height: usize,
    level: Vec<f32>,
    noise: Vec<f32>,
    /// Median of the tile noises after filtering: one number for thresholds that need it.
    global_noise: f32,
}

impl Background {
    /// Maps of `image` from tiles of `tile` × `tile` pixels (the last tile of a row or
    /// column takes the remainder; an image smaller than a tile is one tile).
    pub fn estimate(image: &Image, tile: usize) -> Self {
        let (w, h) = (image.width(), image.height());
        let tile = tile.max(8);
        let nx = w.div_ceil(tile).max(1);
        let ny = h.div_ceil(tile).max(1);
        let mut levels = vec![0f32; nx * ny];
        let mut noises = vec![0f32; nx * ny];
        // One scratch buffer for every tile: no allocation per tile.
        let mut scratch = Vec::with_capacity(tile * tile);
        for ty in 0..ny {
            let l0 = ty * tile;
            let l1 = ((ty + 1) * tile).min(h);
            for tx in 0..nx {
                let s0 = tx * tile;
                let s1 = ((tx + 1) * tile).min(w);
                scratch.clear();
                for l in l0..l1 {
                    scratch.extend_from_slice(&image.row(l)[s0..s1]);
                }
                let (level, noise) = clipped_mode(&mut scratch);
                levels[ty * nx + tx] = level;
                noises[ty * nx + tx] = noise;
            }
        }
        let levels = median_filter_3x3(&levels, nx, ny);
        let noises = median_filter_3x3(&noises, nx, ny);
        let mut sorted = noises.clone();
        let global_noise = median(&mut sorted);
        Self {
            width: w,
            height: h,
            level: interpolate(&levels, nx, ny, tile, w, h),
            noise: interpolate(&noises, nx, ny, tile, w, h),
            global_noise,
        }
    }

    /// A flat background (for tests and for callers that know the sky).
    pub fn flat(width: usize, height: usize, level: f32, noise: f32) -> Self {
        Self {
            width,
            height,
            level: vec![level; width * height],
            noise: vec![noise; width * height],
            global_noise: noise,
        }
    }

    pub fn level(&self) -> &[f32] {
        &self.level
    }

    pub fn noise(&self) -> &[f32] {
        &self.noise
    }

    pub fn level_at(&self, s: usize, l: usize) -> f32 {
        self.level[l * self.width + s]
    }

    pub fn noise_at(&self, s: usize, l: usize) -> f32 {
        self.noise[l * self.width + s]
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

/// Median of `v` (reorders it); 0 for an empty slice.
fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let k = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    *m
}

/// Sigma-clipped sky estimate of one tile: `(level, σ)`. The values are reordered and
/// the clipped ones dropped from the front of the buffer's use.
fn clipped_mode(values: &mut Vec<f32>) -> (f32, f32) {
    values.retain(|v| v.is_finite());
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let mut lo = f32::NEG_INFINITY;
    let mut hi = f32::INFINITY;
    let (mut mean, mut sd, mut med) = (0.0f64, 0.0f64, 0.0f32);
    for _ in 0..CLIP_ITERATIONS {
        values.retain(|&v| v >= lo && v <= hi);
        if values.is_empty() {
            break;
        }
        let n = values.len() as f64;
        let sum: f64 = values.iter().map(|&v| v as f64).sum();
        mean = sum / n;
        let ss: f64 = values.iter().map(|&v| (v as f64 - mean).powi(2)).sum();
        sd = (ss / (n - 1.0).max(1.0)).sqrt();
        med = median(values);
        let (nlo, nhi) = (med - CLIP_SIGMA * sd as f32, med + CLIP_SIGMA * sd as f32);
        if nlo == lo && nhi == hi {
            break;
        }
        lo = nlo;
        hi = nhi;
    }
    // SExtractor's rule: the mode estimate where the clipped distribution is close to
    // symmetric, the median where a crowded tile skews it.
    let level = if sd > 0.0 && ((mean - med as f64) / sd).abs() < 0.3 {
        (2.5 * med as f64 - 1.5 * mean) as f32
    } else {
        med
    };
    (level, sd as f32)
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

/// Bilinear interpolation of a tile grid to pixels; tile centres sit at
/// `(i + ½)·tile − ½` (the last tile's centre at the middle of its remainder), and
/// beyond the outermost centres the nearest two extrapolate linearly.
fn interpolate(grid: &[f32], nx: usize, ny: usize, tile: usize, w: usize, h: usize) -> Vec<f32> {
    let centre = |i: usize, len: usize| -> f64 {
        let a = (i * tile) as f64;
        let b = ((i + 1) * tile).min(len) as f64;
        (a + b) / 2.0 - 0.5
    };
    let cx: Vec<f64> = (0..nx).map(|i| centre(i, w)).collect();
    let cy: Vec<f64> = (0..ny).map(|i| centre(i, h)).collect();
    // Column weights once per image: (left tile, right tile, weight of the right one).
    let bracket = |c: &[f64], p: f64| -> (usize, usize, f32) {
        if c.len() == 1 {
            return (0, 0, 0.0);
        }
        // Beyond the outer centres (half a tile at most) the nearest pair extrapolates.
        let i = c.partition_point(|&x| x <= p).clamp(1, c.len() - 1) - 1;
        (i, i + 1, ((p - c[i]) / (c[i + 1] - c[i])) as f32)
    };
    let cols: Vec<(usize, usize, f32)> = (0..w).map(|s| bracket(&cx, s as f64)).collect();
    let mut out = vec![0f32; w * h];
    let mut row_grid = vec![0f32; nx];
    for l in 0..h {
        let (y0, y1, fy) = bracket(&cy, l as f64);
        for (x, g) in row_grid.iter_mut().enumerate() {
            *g = grid[y0 * nx + x] * (1.0 - fy) + grid[y1 * nx + x] * fy;
        }
        let row = &mut out[l * w..(l + 1) * w];
        for (v, &(x0, x1, fx)) in row.iter_mut().zip(&cols) {
            *v = row_grid[x0] * (1.0 - fx) + row_grid[x1] * fx;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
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
