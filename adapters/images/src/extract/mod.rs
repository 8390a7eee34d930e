//! Star extraction (docs/spec.md §14.3): an image in, its stars out — background and noise
//! maps ([`background`]), detection on the matched-filtered image with deblending and the
//! hot-pixel / cosmic-ray test ([`detect`]), then a centroid for each star: the windowed
//! intensity-weighted one ([`centroid`]) or the PSF fit solved by navcal's
//! Levenberg–Marquardt ([`psf_fit`]). [`crb`] is the Cramér–Rao bound the centroiders are
//! judged against (docs/images.md "Centroid accuracy") and [`accuracy`] the measurement
//! against it on synthetic frames; [`stars_file`] the `STARS.csv` writer and reader.

pub mod accuracy;
pub mod background;
pub mod centroid;
pub mod crb;
pub mod detect;
pub mod psf;
pub mod psf_fit;
pub mod request;
pub mod stars_file;

use std::fmt;
use std::ops::BitOr;
use std::str::FromStr;

pub use background::Background;
pub use request::ExtractRequest;
pub use stars_file::{read_stars, read_stars_with_lines, StarRow, StarsWriter, STARS_COLUMNS};

use crate::raster::Image;
use centroid::{weighted_centroid, WindowPixel};
use detect::{DetectSettings, DetectStats};
use psf_fit::{fit_psf, PsfFit, StampPixel};

/// FWHM / σ of a Gaussian.
const FWHM_PER_SIGMA: f64 = 2.354_820_045_030_949;

/// Flags of a star, a bit set written as `|`-separated words (docs/spec.md §14.3).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Flags(u8);

impl Flags {
    pub const NONE: Flags = Flags(0);
    /// A pixel of the star's window reached the saturation level.
    pub const SATURATED: Flags = Flags(1);
    /// The centroid window is cut by the image border.
    pub const EDGE: Flags = Flags(2);
    /// Split from a component that held several stars.
    pub const BLENDED: Flags = Flags(4);
    /// Sharper than the PSF allows (a hot pixel or cosmic ray on or near a star), not
    /// sharp enough to reject.
    pub const SUSPECT: Flags = Flags(8);
    /// The PSF fit failed; the weighted centroid is reported.
    pub const NO_FIT: Flags = Flags(16);

    const WORDS: [(Flags, &'static str); 5] = [
        (Flags::SATURATED, "saturated"),
        (Flags::EDGE, "edge"),
        (Flags::BLENDED, "blended"),
        (Flags::SUSPECT, "suspect"),
        (Flags::NO_FIT, "nofit"),
    ];

    pub fn contains(self, other: Flags) -> bool {
        self.0 & other.0 == other.0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn bits(self) -> u8 {
        self.0
    }
}

impl BitOr for Flags {
    type Output = Flags;
    fn bitor(self, o: Flags) -> Flags {
        Flags(self.0 | o.0)
    }
}

impl fmt::Display for Flags {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let words: Vec<&str> = Self::WORDS
            .iter()
            .filter(|(b, _)| self.contains(*b))
            .map(|(_, w)| *w)
            .collect();
        f.write_str(&words.join("|"))
    }
}

impl FromStr for Flags {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let mut out = Flags::NONE;
        for w in s.split('|').map(str::trim).filter(|w| !w.is_empty()) {
            let (b, _) = Self::WORDS.iter().find(|(_, n)| *n == w).ok_or_else(|| {
                format!(
                    "unknown flag {w:?} (flags are {} joined by `|`, or empty)",
                    Self::WORDS.map(|(_, n)| n).join(", ")
                )
            })?;
            out = out | *b;
        }
        Ok(out)
    }
}

/// One extracted star (a row of the stars file without its image columns).
#[derive(Debug, Clone, PartialEq)]
pub struct Star {
    /// Centroid, px (column s, row l; pixel centres at integers).
    pub s: f64,
    pub l: f64,
    /// 1σ of the centroid, px.
    pub sigma_s: f64,
    pub sigma_l: f64,
    /// Background-subtracted flux, ADU.
    pub flux: f64,
    /// flux / σ(flux).
    pub snr: f64,
    pub fwhm_px: f64,
    /// Highest background-subtracted pixel, ADU.
    pub peak: f64,
    /// Footprint pixels above the detection threshold.
    pub npix: u64,
    pub flags: Flags,
}

/// Which centroider measures each star.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Centroider {
    Weighted,
    Psf,
}

impl FromStr for Centroider {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "weighted" => Ok(Self::Weighted),
            "psf" => Ok(Self::Psf),
            _ => Err(format!("unknown centroider {s:?} (weighted or psf)")),
        }
    }
}

/// The settings of an extraction (docs/spec.md §14.3 lists their flags and defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct ExtractOptions {
    pub threshold_sigma: f64,
    pub min_area: usize,
    pub psf_sigma_px: f64,
    pub centroider: Centroider,
    /// Raw pixel value at and above which a pixel is saturated (not fitted).
    pub saturation: Option<f64>,
    /// Detector gain, e⁻/ADU: adds the stars' photon noise to the pixel σ.
    pub gain: Option<f64>,
    /// Read noise, ADU RMS: with the quantisation floor, the least per-pixel σ the noise
    /// map may hold (docs/spec.md §14.3).
    pub read_noise: Option<f64>,
    /// Background tile size, px.
    pub tile: usize,
    pub deblend_sigma: f64,
}

impl Default for ExtractOptions {
    /// The flags' defaults ([`request::ExtractRequest`], the one declaration).
    fn default() -> Self {
        request::ExtractRequest::default().options()
    }
}

/// Settings that cannot be used, or an image whose numbers cannot be measured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExtractError {
    #[error("{name} must be {what}, got {value}")]
    BadOption {
        name: &'static str,
        what: &'static str,
        value: f64,
    },
    /// A pixel is NaN or ±inf (a FITS float image, or a BZERO/BSCALE beyond f32's range).
    #[error("{count} pixel(s) are not finite numbers (the first at s = {s}, l = {l}: {value}); navcal extracts from finite pixel values only")]
    NonFinitePixels {
        count: usize,
        s: usize,
        l: usize,
        value: f32,
    },
    /// A measured star came out NaN or ±inf (pixel values too large to sum or square).
    #[error("the star at s = {s}, l = {l} has a non-finite {field} ({value}); the pixel values are too large to measure")]
    NonFiniteStar {
        s: f64,
        l: f64,
        field: &'static str,
        value: f64,
    },
    /// More candidates than a star field can hold: the noise is not what the noise map says
    /// (compression artefacts, a pattern, a frame of hot pixels), and the image is not
    /// measured (docs/spec.md §14.3).
    #[error("{count} detections on {width} x {height} pixels, more than the {limit} a star field can hold (at most {MAX_DETECTIONS_PER_MEGAPIXEL} per megapixel, at least {MIN_DETECTION_LIMIT} allowed); the noise is not white at the level the background map measured (sky noise {noise:.3} ADU): not measured")]
    TooManyDetections {
        count: usize,
        limit: usize,
        width: usize,
        height: usize,
        noise: f64,
    },
}

/// The most detections per megapixel before an image is refused as implausible: one per
/// 200 pixels, where the footprints of a PSF of σ ≈ 1 px touch. The densest real frames
/// measured (`cli/tests/real_skies.rs`: Milky Way fields of a 27.6° camera, 1160 and 1590
/// per megapixel) stay well below it; the dark 8-bit frames of issue 21 gave ~14 000.
pub const MAX_DETECTIONS_PER_MEGAPIXEL: usize = 5000;

/// The limit of a small image is never below this.
pub const MIN_DETECTION_LIMIT: usize = 100;

/// The most detections an image of `pixels` pixels may have.
pub fn detection_limit(pixels: usize) -> usize {
    (pixels.saturating_mul(MAX_DETECTIONS_PER_MEGAPIXEL) / 1_000_000).max(MIN_DETECTION_LIMIT)
}

/// Refuses an image with a NaN or infinite pixel, naming the first.
fn check_finite_pixels(image: &Image) -> Result<(), ExtractError> {
    let px = image.pixels();
    let Some(first) = px.iter().position(|v| !v.is_finite()) else {
        return Ok(());
    };
    let w = image.width().max(1);
    Err(ExtractError::NonFinitePixels {
        count: px[first..].iter().filter(|v| !v.is_finite()).count(),
        s: first % w,
        l: first / w,
        value: px[first],
    })
}

/// Refuses a star with a non-finite measured value: it would be written as a number.
fn check_finite_star(star: &Star) -> Result<(), ExtractError> {
    let fields = [
        ("s", star.s),
        ("l", star.l),
        ("sigma_s", star.sigma_s),
        ("sigma_l", star.sigma_l),
        ("flux", star.flux),
        ("snr", star.snr),
        ("fwhm_px", star.fwhm_px),
        ("peak", star.peak),
    ];
    match fields.iter().find(|(_, v)| !v.is_finite()) {
        None => Ok(()),
        Some(&(field, value)) => Err(ExtractError::NonFiniteStar {
            s: star.s,
            l: star.l,
            field,
            value,
        }),
    }
}

impl ExtractOptions {
    pub fn validate(&self) -> Result<(), ExtractError> {
        let bad = |name, what, value| Err(ExtractError::BadOption { name, what, value });
        if !(self.threshold_sigma > 0.0 && self.threshold_sigma.is_finite()) {
            return bad("threshold-sigma", "positive", self.threshold_sigma);
        }
        if !(self.psf_sigma_px >= 0.3 && self.psf_sigma_px <= 20.0) {
            return bad("psf-sigma-px", "in [0.3, 20]", self.psf_sigma_px);
        }
        if self.min_area == 0 {
            return bad("min-area", "at least 1", 0.0);
        }
        if self.tile < 8 {
            return bad("background-tile", "at least 8 px", self.tile as f64);
        }
        if let Some(g) = self.gain.filter(|g| !(*g > 0.0 && g.is_finite())) {
            return bad("gain", "positive", g);
        }
        if let Some(r) = self.read_noise.filter(|r| !(*r >= 0.0 && r.is_finite())) {
            return bad("read-noise", "non-negative", r);
        }
        if let Some(s) = self.saturation.filter(|s| !(*s > 0.0 && s.is_finite())) {
            return bad("saturation", "positive", s);
        }
        if self.deblend_sigma.is_nan() || self.deblend_sigma < 0.0 {
            return bad("deblend sigma", "non-negative", self.deblend_sigma);
        }
        Ok(())
    }
}

/// The stars of one image and what the detection dropped.
#[derive(Debug, Clone)]
pub struct Extraction {
    /// Brightest first.
    pub stars: Vec<Star>,
    pub stats: DetectStats,
    /// Median sky noise σ of the image, ADU.
    pub noise: f64,
}

/// Extract the stars of `image`.
pub fn extract(image: &Image, opts: &ExtractOptions) -> Result<Extraction, ExtractError> {
    opts.validate()?;
    let bg = Background::estimate_with_read_noise(image, opts.tile, opts.read_noise);
    extract_with_background(image, &bg, opts)
}

/// [`extract`] over a background already estimated (or known).
pub fn extract_with_background(
    image: &Image,
    bg: &Background,
    opts: &ExtractOptions,
) -> Result<Extraction, ExtractError> {
    opts.validate()?;
    check_finite_pixels(image)?;
    let settings = DetectSettings {
        threshold_sigma: opts.threshold_sigma,
        min_area: opts.min_area,
        psf_sigma_px: opts.psf_sigma_px,
        deblend_sigma: opts.deblend_sigma,
    };
    let detect::Detection {
        sub,
        defects,
        candidates: cands,
        stats,
    } = detect::run(image, bg, &settings);
    let limit = detection_limit(image.width() * image.height());
    if cands.len() > limit {
        return Err(ExtractError::TooManyDetections {
            count: cands.len(),
            limit,
            width: image.width(),
            height: image.height(),
            noise: bg.global_noise() as f64,
        });
    }
    let ctx = Measure {
        image,
        sub: &sub,
        bg,
        defects: &defects,
        opts,
        half: (3.0 * opts.psf_sigma_px).ceil().max(2.0) as i64,
    };
    let mut fits: Vec<Option<PsfFit>> = vec![None; cands.len()];
    let mut stars: Vec<Option<Star>> = Vec::with_capacity(cands.len());
    for (i, c) in cands.iter().enumerate() {
        let (star, fit) = ctx.measure(c, &cands, &fits, true);
        fits[i] = fit;
        stars.push(star);
    }
    // A blended star is fitted once more over its whole window, with the latest fits of
    // its twins subtracted (the first pass fitted it over the pixels nearer it than any
    // twin, with only the twins fitted before it subtracted).
    if opts.centroider == Centroider::Psf {
        for (i, c) in cands.iter().enumerate() {
            if c.neighbours.is_empty() || fits[i].is_none() {
                continue;
            }
            let (star, fit) = ctx.measure(c, &cands, &fits, false);
            if fit.is_some() {
                fits[i] = fit;
                stars[i] = star;
            }
        }
    }
    let mut stars: Vec<Star> = stars.into_iter().flatten().collect();
    stars.iter().try_for_each(check_finite_star)?;
    stars.sort_by(|a, b| b.flux.total_cmp(&a.flux));
    Ok(Extraction {
        stars,
        stats,
        noise: bg.global_noise() as f64,
    })
}

/// What measuring one candidate needs: the image, its cleaned background-subtracted copy,
/// the maps, the defect mask and the window half-size.
struct Measure<'a> {
    image: &'a Image,
    sub: &'a Image,
    bg: &'a Background,
    defects: &'a [bool],
    opts: &'a ExtractOptions,
    half: i64,
}

impl Measure<'_> {
    /// The star of candidate `c`: the weighted centroid, then (if asked) the PSF fit.
    /// `voronoi`: leave out the pixels nearer a twin; the fits of twins already made are
    /// subtracted from the fitted values either way.
    fn measure(
        &self,
        c: &detect::Candidate,
        cands: &[detect::Candidate],
        fits: &[Option<PsfFit>],
        voronoi: bool,
    ) -> (Option<Star>, Option<PsfFit>) {
        let opts = self.opts;
        let twins: Vec<(&detect::Candidate, Option<&PsfFit>)> = c
            .neighbours
            .iter()
            .map(|&j| (&cands[j], fits[j].as_ref()))
            .collect();
        let Window {
            pixels,
            mut stamp,
            flags,
        } = self.window(c, &twins, voronoi);
        let peak = self.sub.pixels()[c.l * self.image.width() + c.s] as f64;
        let Some(wc) = weighted_centroid(&pixels, opts.gain)
            .filter(|wc| wc.sigma_flux.is_finite() && wc.sigma_flux > 0.0)
        else {
            // No noise to weigh it by (float data of zero noise): no star to report.
            return (None, None);
        };
        let star = Star {
            s: wc.s,
            l: wc.l,
            sigma_s: wc.sigma_s,
            sigma_l: wc.sigma_l,
            flux: wc.flux,
            snr: wc.flux / wc.sigma_flux,
            fwhm_px: wc.fwhm_px,
            peak,
            npix: c.npix as u64,
            flags,
        };
        if opts.centroider != Centroider::Psf {
            return (Some(star), None);
        }
        self.fit(c, star, &mut stamp)
    }

    /// The pixels of the window around candidate `c`, for the weighted centroid and for the
    /// fit (with the light of the `twins` already fitted subtracted), and the flags they
    /// raise.
    fn window(
        &self,
        c: &detect::Candidate,
        twins: &[(&detect::Candidate, Option<&PsfFit>)],
        voronoi: bool,
    ) -> Window {
        let (w, h) = (self.image.width(), self.image.height());
        let (opts, half) = (self.opts, self.half);
        let (cs, cl) = (c.s as i64, c.l as i64);
        let (s0, s1) = ((cs - half).max(0), (cs + half).min(w as i64 - 1));
        let (l0, l1) = ((cl - half).max(0), (cl + half).min(h as i64 - 1));
        let mut flags = candidate_flags(c, s1 - s0 < 2 * half || l1 - l0 < 2 * half);
        let mut window = Vec::with_capacity(((2 * half + 1) * (2 * half + 1)) as usize);
        let mut stamp = Vec::with_capacity(window.capacity());
        for l in l0..=l1 {
            for s in s0..=s1 {
                let d2 = |a: i64, b: i64| (s - a).pow(2) + (l - b).pow(2);
                let nearer_twin = twins
                    .iter()
                    .any(|(o, _)| d2(o.s as i64, o.l as i64) < d2(cs, cl));
                if voronoi && nearer_twin {
                    continue;
                }
                let (su, lu) = (s as usize, l as usize);
                let i = lu * w + su;
                if self.defects[i] {
                    // Its value is the neighbours' mean: the weighted centroid takes that,
                    // the fit leaves the pixel out.
                    flags = flags | Flags::SUSPECT;
                }
                let raw = self.image.pixels()[i] as f64;
                let noise = self.bg.noise_at(su, lu) as f64;
                let saturated = opts.saturation.is_some_and(|sat| raw >= sat);
                if saturated {
                    flags = flags | Flags::SATURATED;
                }
                if !nearer_twin {
                    window.push(WindowPixel {
                        s: s as f64,
                        l: l as f64,
                        value: self.sub.pixels()[i] as f64,
                        noise,
                    });
                }
                if !saturated && !self.defects[i] {
                    stamp.push(StampPixel {
                        s,
                        l,
                        value: raw - twin_light(twins, s as f64, l as f64),
                        noise,
                        sigma: noise,
                    });
                }
            }
        }
        Window {
            pixels: window,
            stamp,
            flags,
        }
    }

    /// The PSF fit of candidate `c` over `stamp`, started from its weighted centroid `star`,
    /// which stands (flagged) when the fit fails.
    fn fit(
        &self,
        c: &detect::Candidate,
        mut star: Star,
        stamp: &mut [StampPixel],
    ) -> (Option<Star>, Option<PsfFit>) {
        let opts = self.opts;
        let x0 = [
            c.s as f64,
            c.l as f64,
            star.flux.max(star.peak),
            self.bg.level_at(c.s, c.l) as f64,
            opts.psf_sigma_px,
        ];
        // A fit whose σ is not a positive number (no degrees of freedom left, at a corner)
        // measured nothing: the weighted centroid stands, flagged.
        let measured = |f: &PsfFit| {
            [f.sigma_s, f.sigma_l, f.sigma_flux]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0)
        };
        match fit_psf(stamp, x0, opts.gain)
            .ok()
            .filter(measured)
            .ok_or(())
        {
            Ok(f) => {
                star.s = f.s;
                star.l = f.l;
                star.sigma_s = f.sigma_s;
                star.sigma_l = f.sigma_l;
                star.flux = f.flux;
                star.snr = f.flux / f.sigma_flux;
                star.fwhm_px = FWHM_PER_SIGMA * f.width;
                (Some(star), Some(f))
            }
            Err(_) => {
                star.flags = star.flags | Flags::NO_FIT;
                (Some(star), None)
            }
        }
    }
}

/// The pixels of one candidate's window.
struct Window {
    /// For the weighted centroid: background-subtracted, cleaned.
    pixels: Vec<WindowPixel>,
    /// For the PSF fit: raw, without saturated or defect pixels.
    stamp: Vec<StampPixel>,
    flags: Flags,
}

/// The flags a candidate carries from the detection, and `edge` when its window is cut by
/// the border.
fn candidate_flags(c: &detect::Candidate, edge: bool) -> Flags {
    let mut flags = Flags::NONE;
    if edge {
        flags = flags | Flags::EDGE;
    }
    if c.blended {
        flags = flags | Flags::BLENDED;
    }
    if c.suspect {
        flags = flags | Flags::SUSPECT;
    }
    flags
}

/// The light the fitted `twins` put into the pixel `(s, l)`.
fn twin_light(twins: &[(&detect::Candidate, Option<&PsfFit>)], s: f64, l: f64) -> f64 {
    twins
        .iter()
        .filter_map(|(_, f)| *f)
        .map(|f| f.flux * psf::pixel_fraction(s, l, f.s, f.l, f.width))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_print_and_parse_as_words() {
        let f = Flags::SATURATED | Flags::BLENDED;
        assert_eq!(f.to_string(), "saturated|blended");
        assert_eq!("blended | saturated".parse::<Flags>().unwrap(), f);
        assert_eq!("".parse::<Flags>().unwrap(), Flags::NONE);
        assert!("hot".parse::<Flags>().unwrap_err().contains("unknown flag"));
    }

    #[test]
    fn bad_options_are_errors() {
        let o = ExtractOptions {
            psf_sigma_px: 0.0,
            ..ExtractOptions::default()
        };
        let e = o.validate().unwrap_err().to_string();
        assert!(e.contains("psf-sigma-px"), "{e}");
    }
}
