//! Detection (docs/spec.md §14.3); [`run`] is the whole path after the background: the
//! image minus the background (evaluated row by row from the tile grid), defects cleaned,
//! convolved with a Gaussian of the PSF's σ (the matched filter, separable, one pass over a
//! ring of row-filtered rows), each filtered row thresholded at k·σ of the filtered noise as
//! it is made and its runs joined into 8-connected components by union–find, a minimum
//! area; components with several significant maxima split by a saddle criterion (deblended,
//! flagged blended); hot pixels and cosmic rays told from stars by sharpness.
//!
//! The sharpness test: a star centred on a pixel is the sharpest a PSF of σ can be, and the
//! mean of that pixel's two neighbours along either axis is then `r(σ)` times its value
//! ([`neighbour_ratio`]). A pixel whose weaker axis pair falls below half of that, by more
//! than 5 noise σ, is not light through the optics (a hot pixel: both axes dark; a cosmic-ray
//! track one pixel wide: dark across the track). [`clean_defects`] applies it to every pixel
//! 5 σ above the sky before the filter and replaces the defects by their neighbours' mean;
//! the detection applies it again to each candidate's peak (rejecting what the cleaning left,
//! e.g. a defect two pixels wide) and flags a peak 3.5 σ below the PSF's ratio suspect.

use super::background::Background;
use super::psf::neighbour_ratio;
use crate::raster::Image;

/// What the detection needs to know.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectSettings {
    /// Threshold in σ of the matched-filtered noise.
    pub threshold_sigma: f64,
    /// Minimum number of above-threshold (filtered) pixels of a detection.
    pub min_area: usize,
    /// PSF σ of the matched filter and of the sharpness test, px.
    pub psf_sigma_px: f64,
    /// A secondary maximum is its own star when it rises this many filtered-noise σ above
    /// the saddle between it and every brighter maximum of its component.
    pub deblend_sigma: f64,
}

/// A star candidate: its brightest pixel and footprint.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Brightest background-subtracted pixel near the filtered maximum.
    pub s: usize,
    pub l: usize,
    /// Footprint pixels (above threshold in the filtered image) assigned to this star.
    pub npix: usize,
    /// The component held more than one star.
    pub blended: bool,
    /// Sharper than the PSF allows, though not enough to reject.
    pub suspect: bool,
    /// Indices (into the candidate list) of the other stars split from the same component.
    pub neighbours: Vec<usize>,
}

/// Counts of what the detection dropped, for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DetectStats {
    pub components: usize,
    pub too_small: usize,
    /// Candidates rejected as hot pixels or cosmic rays after the cleaning.
    pub too_sharp: usize,
    /// Pixels the cleaning replaced as hot pixels or cosmic-ray hits.
    pub defect_pixels: usize,
}

/// The normalised 1-D Gaussian kernel of the matched filter (radius ⌈2.5σ⌉, at least 1).
pub fn kernel(sigma: f64) -> Vec<f32> {
    let r = (2.5 * sigma).ceil().max(1.0) as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    k.iter().map(|v| (v / sum) as f32).collect()
}

/// One row convolved with the symmetric kernel `k` (zero outside the row) into `dst`. The
/// interior runs tap by tap over whole slices (pairs of mirrored taps share a multiply),
/// which vectorises; the `r` pixels at each end are summed directly.
fn convolve_row(row: &[f32], k: &[f32], dst: &mut [f32]) {
    let w = row.len();
    let r = k.len() / 2;
    let direct = |s: usize| -> f32 {
        let a = s.saturating_sub(r);
        let b = (s + r + 1).min(w);
        row[a..b]
            .iter()
            .zip(&k[r + a - s..])
            .map(|(v, kk)| v * kk)
            .sum()
    };
    if w <= 2 * r {
        for (s, d) in dst.iter_mut().enumerate() {
            *d = direct(s);
        }
        return;
    }
    let n = w - 2 * r;
    let inner = &mut dst[r..w - r];
    for (d, v) in inner.iter_mut().zip(&row[r..w - r]) {
        *d = k[r] * v;
    }
    for t in 1..=r {
        let kk = k[r + t];
        let (left, right) = (&row[r - t..r - t + n], &row[r + t..r + t + n]);
        for ((d, a), b) in inner.iter_mut().zip(left).zip(right) {
            *d += kk * (a + b);
        }
    }
    for s in (0..r).chain(w - r..w) {
        dst[s] = direct(s);
    }
}

/// Separable convolution of a row-major image with the symmetric kernel `k` along rows
/// then columns, zero outside (the image is background-subtracted, so zero is the sky).
/// One pass: the row-filtered rows live in a ring of `k.len()` rows, and each output row
/// is summed in a row buffer (pairs of mirrored rows share a multiply) before it is
/// appended, so the only full-frame traffic is reading `src` and writing `out` once.
pub fn convolve(src: &[f32], w: usize, h: usize, k: &[f32], out: &mut Vec<f32>) {
    out.clear();
    out.reserve(w * h);
    convolve_rows(src, w, h, k, |_, row| out.extend_from_slice(row));
}

/// [`convolve`], handing each output row to `each(l, row)` while it is still in cache (the
/// detection thresholds it there) instead of collecting them.
fn convolve_rows(src: &[f32], w: usize, h: usize, k: &[f32], mut each: impl FnMut(usize, &[f32])) {
    let n = k.len();
    let r = n / 2;
    let mut ring = vec![0f32; n * w];
    let mut acc = vec![0f32; w];
    let mut next = 0;
    for l in 0..h {
        while next < (l + r + 1).min(h) {
            let slot = (next % n) * w;
            convolve_row(&src[next * w..(next + 1) * w], k, &mut ring[slot..slot + w]);
            next += 1;
        }
        let row = |i: usize| &ring[(i % n) * w..(i % n) * w + w];
        for (a, v) in acc.iter_mut().zip(row(l)) {
            *a = k[r] * v;
        }
        for t in 1..=r {
            let kk = k[r + t];
            match (l.checked_sub(t), l + t < h) {
                (Some(up), true) => {
                    for ((a, u), d) in acc.iter_mut().zip(row(up)).zip(row(l + t)) {
                        *a += kk * (u + d);
                    }
                }
                (Some(i), false) => {
                    for (a, v) in acc.iter_mut().zip(row(i)) {
                        *a += kk * v;
                    }
                }
                (None, true) => {
                    for (a, v) in acc.iter_mut().zip(row(l + t)) {
                        *a += kk * v;
                    }
                }
                (None, false) => {}
            }
        }
        each(l, &acc);
    }
}

/// How much sharper than the PSF the pixel (s, l) of `sub` is: the z-score of the weaker of
/// its two axis-neighbour pair means against `ratio` times its value (a neighbour beyond the
/// border is left out of its pair), and whether that pair falls below half the PSF's ratio.
fn sharpness(
    sub: &[f32],
    w: usize,
    h: usize,
    noise: f32,
    ratio: f32,
    s: usize,
    l: usize,
) -> (f32, bool) {
    let p = sub[l * w + s];
    let pair = |a: Option<f32>, b: Option<f32>| match (a, b) {
        (Some(a), Some(b)) => (0.5 * (a + b), 0.5f32),
        (Some(v), None) | (None, Some(v)) => (v, 1.0),
        (None, None) => (f32::INFINITY, 1.0),
    };
    let at = |ss: Option<usize>, ll: Option<usize>| match (ss, ll) {
        (Some(ss), Some(ll)) if ss < w && ll < h => Some(sub[ll * w + ss]),
        _ => None,
    };
    let (ms, vs) = pair(at(s.checked_sub(1), Some(l)), at(Some(s + 1), Some(l)));
    let (ml, vl) = pair(at(Some(s), l.checked_sub(1)), at(Some(s), Some(l + 1)));
    let (m, v) = if ms < ml { (ms, vs) } else { (ml, vl) };
    // Noise of (pair − r·peak) from the noise map.
    let sd = (noise * noise * (v + ratio * ratio)).sqrt().max(1e-12);
    ((m - ratio * p) / sd, m < 0.5 * ratio * p)
}

/// z-score below which (with the pair under half the PSF's ratio) a pixel is a defect.
const REJECT_Z: f32 = -5.0;
/// z-score below which a kept star is flagged suspect.
const SUSPECT_Z: f32 = -3.5;

/// Noise σ above which a pixel is tested as a possible defect before the filter.
pub const DEFECT_SIGMA: f32 = 5.0;

/// The columns `s` of `row` with `row[s] > factor·noise[s]`, in order, into `out`. Such
/// pixels are rare, so chunks are first tested as a whole (a branch-free reduction that
/// vectorises) and only a chunk with a hit is searched.
fn above(row: &[f32], noise: &[f32], factor: f32, out: &mut Vec<usize>) {
    const C: usize = 32;
    out.clear();
    let mut s0 = 0;
    let scan = |rc: &[f32], nc: &[f32], s0: usize, out: &mut Vec<usize>| {
        let hit = rc
            .iter()
            .zip(nc)
            .fold(false, |a, (v, n)| a | (*v > factor * n));
        if hit {
            for (j, (v, n)) in rc.iter().zip(nc).enumerate() {
                if *v > factor * n {
                    out.push(s0 + j);
                }
            }
        }
    };
    let (rows, noises) = (row.chunks_exact(C), noise.chunks_exact(C));
    let (rr, nr) = (rows.remainder(), noises.remainder());
    for (rc, nc) in rows.zip(noises) {
        scan(rc, nc, s0, out);
        s0 += C;
    }
    scan(rr, nr, s0, out);
}

/// Tests the pixels `bright` of `sub` (background-subtracted; pixel index and its noise σ,
/// the pixels more than [`DEFECT_SIGMA`] σ above the sky) for defects — sharper than a PSF
/// of σ allows — and replaces each defect with the mean of its non-defect 8-neighbours, so
/// that a defect neither becomes a detection nor hides a star beside it. Returns the defect
/// mask and the number of defects.
pub fn clean_defects(
    sub: &mut Image,
    bright: &[(usize, f32)],
    psf_sigma_px: f64,
) -> (Vec<bool>, usize) {
    let (w, h) = (sub.width(), sub.height());
    let ratio = neighbour_ratio(psf_sigma_px) as f32;
    let mut defect = vec![false; w * h];
    let mut any = Vec::new();
    for &(i, noise) in bright {
        let (s, l) = (i % w, i / w);
        let (z, below) = sharpness(sub.pixels(), w, h, noise, ratio, s, l);
        if below && z < REJECT_Z {
            defect[i] = true;
            any.push(i);
        }
    }
    let replacement: Vec<f32> = any
        .iter()
        .map(|&i| {
            let (s, l) = ((i % w) as i64, (i / w) as i64);
            let (mut sum, mut n) = (0f32, 0u32);
            for dl in -1..=1 {
                for ds in -1..=1 {
                    let (ss, ll) = (s + ds, l + dl);
                    if ss < 0 || ll < 0 || ss >= w as i64 || ll >= h as i64 {
                        continue;
                    }
                    let j = ll as usize * w + ss as usize;
                    if !defect[j] {
                        sum += sub.pixels()[j];
                        n += 1;
                    }
                }
            }
            if n > 0 {
                sum / n as f32
            } else {
                0.0
            }
        })
        .collect();
    let px = sub.pixels_mut();
    for (&i, v) in any.iter().zip(replacement) {
        px[i] = v;
    }
    let count = any.len();
    (defect, count)
}

/// Union–find over run indices.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

#[derive(Clone, Copy)]
struct Run {
    l: usize,
    s0: usize,
    s1: usize, // exclusive
}

/// Detect star candidates in `sub` (the background-subtracted image) given the per-pixel
/// noise σ.
pub fn detect(
    sub: &Image,
    bg: &Background,
    settings: &DetectSettings,
) -> (Vec<Candidate>, DetectStats) {
    let k = kernel(settings.psf_sigma_px);
    // σ of white noise after the 2-D filter: sqrt(Σ k²) = Σ k1² for a separable kernel.
    let knorm: f32 = k.iter().map(|v| v * v).sum();
    let thr = settings.threshold_sigma as f32 * knorm;
    let mut labels = filter_and_label(sub, bg, &k, thr);
    let groups = labels.components();
    let mut stats = DetectStats {
        components: groups.len(),
        ..DetectStats::default()
    };
    let detector = Detector {
        sub,
        bg,
        deblend_scale: settings.deblend_sigma as f32 * knorm,
        ratio: neighbour_ratio(settings.psf_sigma_px) as f32,
    };
    let mut out: Vec<Candidate> = Vec::new();
    for g in &groups {
        let area: usize = g
            .iter()
            .map(|&i| labels.runs[i].s1 - labels.runs[i].s0)
            .sum();
        if area < settings.min_area {
            stats.too_small += 1;
            continue;
        }
        detector.component_stars(&labels, g, &mut out, &mut stats);
    }
    (out, stats)
}

/// The matched-filtered image and its runs of above-threshold pixels, joined into
/// 8-connected components by union–find.
struct Labels {
    filt: Vec<f32>,
    w: usize,
    h: usize,
    runs: Vec<Run>,
    parent: Vec<u32>,
}

/// Filters `sub` with the kernel `k` and labels the pixels above `thr` filtered-noise σ,
/// row by row as the filter produces them, so no second pass over the image is needed.
fn filter_and_label(sub: &Image, bg: &Background, k: &[f32], thr: f32) -> Labels {
    let (w, h) = (sub.width(), sub.height());
    let mut filt = Vec::with_capacity(w * h);
    let mut runs: Vec<Run> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    let mut prev = 0..0;
    let mut nrow = vec![0f32; w];
    let mut hits = Vec::new();
    convolve_rows(sub.pixels(), w, h, k, |l, frow| {
        filt.extend_from_slice(frow);
        bg.noise_row(l, &mut nrow);
        above(frow, &nrow, thr, &mut hits);
        let start = runs.len();
        push_runs(&hits, l, prev.clone(), &mut runs, &mut parent);
        prev = start..runs.len();
    });
    Labels {
        filt,
        w,
        h,
        runs,
        parent,
    }
}

/// Appends the runs of the sorted columns `hits` of row `l`, each joined to the previous
/// row's runs `prev` that touch it (8-connected: overlap widened by one pixel).
fn push_runs(
    hits: &[usize],
    l: usize,
    prev: std::ops::Range<usize>,
    runs: &mut Vec<Run>,
    parent: &mut Vec<u32>,
) {
    let mut k = 0;
    while k < hits.len() {
        let s0 = hits[k];
        let mut s = s0 + 1;
        k += 1;
        while k < hits.len() && hits[k] == s {
            s += 1;
            k += 1;
        }
        let id = runs.len() as u32;
        runs.push(Run { l, s0, s1: s });
        parent.push(id);
        for p in prev.clone() {
            let q: Run = runs[p];
            if q.s0 <= s && s0 <= q.s1 {
                let (a, b) = (find(parent, id), find(parent, p as u32));
                if a != b {
                    parent[a.max(b) as usize] = a.min(b);
                }
            }
        }
    }
}

impl Labels {
    fn idx(&self, s: usize, l: usize) -> usize {
        l * self.w + s
    }

    /// The runs of each component (runs stay in raster order within a component).
    fn components(&mut self) -> Vec<Vec<usize>> {
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let mut slot = vec![u32::MAX; self.runs.len()];
        for i in 0..self.runs.len() {
            let root = find(&mut self.parent, i as u32) as usize;
            if slot[root] == u32::MAX {
                slot[root] = groups.len() as u32;
                groups.push(Vec::new());
            }
            groups[slot[root] as usize].push(i);
        }
        groups
    }

    /// Local maxima of the filtered image inside the component `g`, brightest first.
    fn local_maxima(&self, g: &[usize]) -> Vec<(usize, usize)> {
        let mut maxima: Vec<(usize, usize)> = Vec::new();
        for &ri in g {
            let run = self.runs[ri];
            for s in run.s0..run.s1 {
                if self.is_local_max(s, run.l) {
                    maxima.push((s, run.l));
                }
            }
        }
        maxima.sort_by(|a, b| {
            self.filt[self.idx(b.0, b.1)].total_cmp(&self.filt[self.idx(a.0, a.1)])
        });
        maxima
    }

    /// Ties are broken by raster order, so a flat top gives one maximum.
    fn is_local_max(&self, s: usize, l: usize) -> bool {
        let v = self.filt[self.idx(s, l)];
        for dl in -1i64..=1 {
            for ds in -1i64..=1 {
                if ds == 0 && dl == 0 {
                    continue;
                }
                let (ss, ll) = (s as i64 + ds, l as i64 + dl);
                if ss < 0 || ll < 0 || ss >= self.w as i64 || ll >= self.h as i64 {
                    continue;
                }
                let u = self.filt[self.idx(ss as usize, ll as usize)];
                let earlier = dl < 0 || (dl == 0 && ds < 0);
                if u > v || (earlier && u == v) {
                    return false;
                }
            }
        }
        true
    }

    /// Footprint pixels of the component `g` per peak: each goes to the nearest peak.
    fn footprints(&self, g: &[usize], peaks: &[(usize, usize)]) -> Vec<usize> {
        let mut npix = vec![0usize; peaks.len()];
        for &ri in g {
            let run = self.runs[ri];
            for s in run.s0..run.s1 {
                let j = nearest(peaks, s, run.l);
                npix[j] += 1;
            }
        }
        npix
    }
}

/// What turning a component into stars needs beyond its labels.
struct Detector<'a> {
    sub: &'a Image,
    bg: &'a Background,
    /// Deblending threshold per unit of the local noise σ (filtered).
    deblend_scale: f32,
    /// The PSF's neighbour ratio of the sharpness test.
    ratio: f32,
}

impl Detector<'_> {
    /// The stars of the component `g` onto `out`: deblended, each moved to its brightest raw
    /// pixel and tested for sharpness.
    fn component_stars(
        &self,
        labels: &Labels,
        g: &[usize],
        out: &mut Vec<Candidate>,
        stats: &mut DetectStats,
    ) {
        let peaks = self.deblend(labels, &labels.local_maxima(g));
        let npix = labels.footprints(g, &peaks);
        let (w, h) = (self.sub.width(), self.sub.height());
        let first = out.len();
        let blended = peaks.len() > 1;
        for (j, &peak) in peaks.iter().enumerate() {
            let (bs, bl) = self.brightest_near(peak);
            let noise = self.bg.noise_at(bs, bl);
            let (z, below) = sharpness(self.sub.pixels(), w, h, noise, self.ratio, bs, bl);
            if below && z < REJECT_Z {
                stats.too_sharp += 1;
                continue;
            }
            let suspect = z < SUSPECT_Z;
            out.push(Candidate {
                s: bs,
                l: bl,
                npix: npix[j],
                blended,
                suspect,
                neighbours: Vec::new(),
            });
        }
        link_neighbours(out, first);
    }

    /// The maxima (brightest first) that rise far enough above the saddle to every brighter
    /// peak to be stars of their own; the brightest always is.
    fn deblend(&self, labels: &Labels, maxima: &[(usize, usize)]) -> Vec<(usize, usize)> {
        let mut peaks: Vec<(usize, usize)> = Vec::new();
        for &m in maxima {
            let vm = labels.filt[labels.idx(m.0, m.1)];
            let need = self.deblend_scale * self.bg.noise_at(m.0, m.1);
            let separate = peaks.iter().all(|&p| {
                let saddle = line_min(&labels.filt, labels.w, m, p);
                vm - saddle >= need
            });
            if peaks.is_empty() || separate {
                peaks.push(m);
            }
        }
        peaks
    }

    /// The brightest raw pixel within one pixel of the filtered maximum `(ps, pl)`.
    fn brightest_near(&self, (ps, pl): (usize, usize)) -> (usize, usize) {
        let (w, h) = (self.sub.width(), self.sub.height());
        let px = self.sub.pixels();
        let (mut bs, mut bl) = (ps, pl);
        for ll in pl.saturating_sub(1)..(pl + 2).min(h) {
            for ss in ps.saturating_sub(1)..(ps + 2).min(w) {
                if px[ll * w + ss] > px[bl * w + bs] {
                    (bs, bl) = (ss, ll);
                }
            }
        }
        (bs, bl)
    }
}

/// Links the stars `out[first..]` split from one component to each other.
fn link_neighbours(out: &mut [Candidate], first: usize) {
    if out.len() - first > 1 {
        let ids: Vec<usize> = (first..out.len()).collect();
        for &i in &ids {
            out[i].neighbours = ids.iter().copied().filter(|&j| j != i).collect();
        }
    } else if let Some(c) = out.get_mut(first) {
        // Its twin was rejected as too sharp: what is left is one star.
        c.blended = false;
    }
}

/// What the detection path hands the centroiders: the background-subtracted image with
/// its defects cleaned, the defect mask, the candidates and the counts.
#[derive(Debug, Clone)]
pub struct Detection {
    pub sub: Image,
    pub defects: Vec<bool>,
    pub candidates: Vec<Candidate>,
    pub stats: DetectStats,
}

/// The detection path after the background: subtract it (row by row from the tile grid),
/// clean the defects, filter, threshold, label and deblend.
pub fn run(image: &Image, bg: &Background, settings: &DetectSettings) -> Detection {
    let w = image.width();
    let mut px = Vec::with_capacity(w * image.height());
    let (mut level, mut noise) = (vec![0f32; w], vec![0f32; w]);
    let (mut hits, mut bright) = (Vec::new(), Vec::new());
    for (l, src) in image.pixels().chunks_exact(w).enumerate() {
        bg.level_row(l, &mut level);
        bg.noise_row(l, &mut noise);
        let start = px.len();
        px.extend(src.iter().zip(&level).map(|(v, b)| v - b));
        above(&px[start..], &noise, DEFECT_SIGMA, &mut hits);
        bright.extend(hits.iter().map(|&s| (start + s, noise[s])));
    }
    let mut sub = Image::new(w, image.height(), px).expect("same size as the image");
    let (defects, cleaned) = clean_defects(&mut sub, &bright, settings.psf_sigma_px);
    let (candidates, mut stats) = detect(&sub, bg, settings);
    stats.defect_pixels = cleaned;
    Detection {
        sub,
        defects,
        candidates,
        stats,
    }
}

fn nearest(peaks: &[(usize, usize)], s: usize, l: usize) -> usize {
    let d = |p: &(usize, usize)| {
        let ds = p.0 as i64 - s as i64;
        let dl = p.1 as i64 - l as i64;
        ds * ds + dl * dl
    };
    (0..peaks.len()).min_by_key(|&j| d(&peaks[j])).unwrap_or(0)
}

/// The lowest filtered value on the straight segment between two pixels (the saddle
/// between two maxima, sampled at the nearest pixel of each unit step).
fn line_min(filt: &[f32], w: usize, a: (usize, usize), b: (usize, usize)) -> f32 {
    let (ds, dl) = (b.0 as f64 - a.0 as f64, b.1 as f64 - a.1 as f64);
    let n = ds.abs().max(dl.abs()).ceil().max(1.0) as usize;
    let mut m = f32::INFINITY;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let s = (a.0 as f64 + t * ds).round() as usize;
        let l = (a.1 as f64 + t * dl).round() as usize;
        m = m.min(filt[l * w + s]);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separable_convolution_matches_the_direct_sum() {
        let (w, h) = (9, 7);
        let src: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 11) as f32).collect();
        let k = kernel(0.8);
        let r = k.len() as i64 / 2;
        let mut out = Vec::new();
        convolve(&src, w, h, &k, &mut out);
        for l in 0..h as i64 {
            for s in 0..w as i64 {
                let mut acc = 0f64;
                for dl in -r..=r {
                    for ds in -r..=r {
                        let (ss, ll) = (s + ds, l + dl);
                        if ss >= 0 && ll >= 0 && ss < w as i64 && ll < h as i64 {
                            acc += (k[(ds + r) as usize] * k[(dl + r) as usize]) as f64
                                * src[(ll * w as i64 + ss) as usize] as f64;
                        }
                    }
                }
                let got = out[(l * w as i64 + s) as usize] as f64;
                assert!((got - acc).abs() < 1e-4, "({s},{l}): {got} vs {acc}");
            }
        }
    }
}
