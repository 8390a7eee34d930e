//! Star identification with a prior (docs/spec.md §14.4, `navcal identify`): which catalog
//! star each detection of an image is, from the image's telemetry attitude, the camera
//! file's mounting and internal model, and a catalog's cone queries, when the prior may be
//! off by up to ~0.5°.
//!
//! In the camera frame both kinds of prior error are one rotation `R` with `b ≈ R u`, `b` a
//! detection's line of sight (camera model) and `u = M A v` a star's predicted direction:
//! a mounting error is one `R` for the whole batch, an attitude error one `R` per image
//! (`R = M E Mᵀ` for `A_true = E A`). So:
//!
//! 1. every image with enough detections is solved on its own by pair-distance matching
//!    (`solve`: pattern hypotheses, verification, refinement by Wahba, ambiguity check);
//! 2. `common`/`auto`: the per-image rotations vote — the largest set that agrees (moves no
//!    star by more than twice the tolerance) is the consensus, and one Wahba fit over all its
//!    matched stars is the common rotation, applied to every image, even one with a single
//!    star; `auto` takes it when at least half the solved images (and at least two) agree,
//!    and corrects on its own every image whose solution disagrees; otherwise it works per
//!    image. `per-image`: each image's own rotation; an image that cannot be solved is
//!    reported unidentified, never guessed;
//! 3. final assignment in pixels (within twice the tolerance under the common rotation,
//!    which leaves each image its attitude error), a refit of the image's rotation to its
//!    pairs (in tilt only under the common rotation) and a second assignment, then magnitude
//!    consistency over the batch (`assign`).
//!
//! The correction reported for an image is `ε` in ADCS axes, `A_corrected = exp([ε]×) A`
//! (the sign of docs/spec.md §11.1's ε), from `E = Mᵀ R M`. The observation file keeps the
//! telemetry's attitude: the calibration estimates the mounting.

mod assign;
pub mod attitude_input;
pub mod catalog_choice;
mod join;
pub mod lost_in_space;
pub mod output;
pub mod request;
mod sky;
mod solve;
pub mod stars_input;

use std::collections::HashSet;
use std::str::FromStr;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{Matrix3, Rotation3, Vector3};
use navcal_catalogs::Catalog;
use navcal_io::camera_file::CameraFile;
use navcal_models::frames::Attitude;
use navcal_models::projection::field_radius;
use navcal_models::{CameraModel, ModelError, Mounting};
use rayon::prelude::*;

use assign::Assignment;
pub use assign::Pairing;
pub use join::{join_inputs, join_inputs_named};
pub use request::IdentifyRequest;
use sky::Sky;
use solve::{Hypothesis, SolveParams};
use stars_input::StarsFile;

/// One detected star of an image (a row of the stars file, docs/spec.md §14.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    pub image: u64,
    /// Centroid, px (docs/spec.md §2).
    pub s: f64,
    pub l: f64,
    /// Centroid standard deviation per axis, px.
    pub sigma_s: f64,
    pub sigma_l: f64,
    /// Background-subtracted flux (detector units); its magnitude is `−2.5 log₁₀ flux`
    /// plus a zero point.
    pub flux: f64,
    pub snr: f64,
    pub flags: u32,
}

/// One image to identify: its telemetry attitude and its detections.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageInput {
    pub image: u64,
    pub file: String,
    /// Telemetry quaternion as written, scalar first (`A(q)`, inertial → ADCS).
    pub q: [f64; 4],
    pub detections: Vec<Detection>,
}

/// How the prior's error is corrected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PriorMode {
    /// One rotation for the whole batch (the mounting is off).
    Common,
    /// One rotation per image (each attitude is off).
    PerImage,
    /// Common when the batch agrees on one, per image where an image disagrees.
    #[default]
    Auto,
}

impl PriorMode {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Common => "common",
            Self::PerImage => "per-image",
            Self::Auto => "auto",
        }
    }
}

impl FromStr for PriorMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "common" => Ok(Self::Common),
            "per-image" => Ok(Self::PerImage),
            "auto" => Ok(Self::Auto),
            other => Err(format!(
                "unknown prior mode {other:?}, expected common, per-image or auto"
            )),
        }
    }
}

/// The settings of an identification (defaults: docs/spec.md §14.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentifyOptions {
    pub mode: PriorMode,
    /// Faintest catalog magnitude predicted.
    pub mag_limit: f64,
    /// Epoch of the observations, Julian years (catalog proper motion).
    pub epoch_jyear: f64,
    /// Largest error of the prior searched, degrees.
    pub max_prior_error_deg: f64,
    /// Match tolerance, px.
    pub tolerance_px: f64,
    /// Matched stars an image needs to be identified on its own.
    pub min_stars: usize,
    /// Largest |catalog − measured| magnitude, after the batch zero point.
    pub max_mag_diff: f64,
    /// Brightest detections of an image that form the pairs of the pattern match.
    pub pattern_stars: usize,
    /// Detections below this SNR are not used.
    pub min_snr: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        Self {
            mode: PriorMode::Auto,
            mag_limit: 12.0,
            epoch_jyear: 2016.0,
            max_prior_error_deg: 0.6,
            tolerance_px: 3.0,
            min_stars: 4,
            max_mag_diff: 1.0,
            pattern_stars: 10,
            min_snr: 0.0,
        }
    }
}

/// Which rotation identified an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CorrectionSource {
    Common,
    PerImage,
}

impl CorrectionSource {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Common => "common",
            Self::PerImage => "per-image",
        }
    }
}

/// The outcome for one image.
#[derive(Clone, Debug, PartialEq)]
pub enum ImageStatus {
    Identified(CorrectionSource),
    Unidentified(String),
}

/// One image's identification.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageResult {
    pub image: u64,
    pub file: String,
    pub detections: usize,
    pub pairings: Vec<Pairing>,
    /// Catalog stars predicted on the detector under the correction.
    pub predicted_on_detector: usize,
    /// `ε` (rad, ADCS axes): `A_corrected = exp([ε]×) A_telemetry`.
    pub correction: Option<Vector3<f64>>,
    pub status: ImageStatus,
}

impl ImageResult {
    pub fn matched(&self) -> usize {
        self.pairings.len()
    }

    pub fn unmatched_detections(&self) -> usize {
        self.detections - self.pairings.len()
    }

    pub fn unmatched_predictions(&self) -> usize {
        self.predicted_on_detector
            .saturating_sub(self.pairings.len())
    }

    /// RMS of the pixel residuals (both axes together), px.
    pub fn residual_rms_px(&self) -> Option<f64> {
        (!self.pairings.is_empty()).then(|| {
            let ss: f64 = self
                .pairings
                .iter()
                .map(|p| p.residual_px[0].powi(2) + p.residual_px[1].powi(2))
                .sum();
            (ss / self.pairings.len() as f64).sqrt()
        })
    }
}

/// The common rotation a batch agreed on.
#[derive(Clone, Debug, PartialEq)]
pub struct CommonCorrection {
    /// `R` (camera frame): observed ≈ `R` · predicted.
    pub rotation: Matrix3<f64>,
    /// The corrected mounting `R M`, when its angles exist.
    pub mounting: Option<Mounting>,
    pub images_agreeing: usize,
    pub images_solved: usize,
}

impl CommonCorrection {
    /// Rotation vector of `R`, camera axes, rad.
    pub fn rotation_vector(&self) -> Vector3<f64> {
        log_rotation(&self.rotation)
    }
}

/// Everything an identification found.
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    pub mode: PriorMode,
    pub common: Option<CommonCorrection>,
    /// `mag − (−2.5 log₁₀ flux)`, median over the batch.
    pub zero_point: Option<f64>,
    /// Pairings dropped by the magnitude check.
    pub rejected_by_magnitude: usize,
    pub images: Vec<ImageResult>,
}

impl Identification {
    pub fn identified_images(&self) -> usize {
        self.images
            .iter()
            .filter(|r| matches!(r.status, ImageStatus::Identified(_)))
            .count()
    }

    pub fn matched(&self) -> usize {
        self.images.iter().map(|r| r.matched()).sum()
    }
}

/// Errors of an identification (invalid options, a model that cannot project).
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error("invalid identification option: {0}")]
    Option(String),
    #[error(
        "image {image}: catalog star {star_id} cannot be projected by the camera model: {source}"
    )]
    Projection {
        image: u64,
        star_id: u64,
        source: ModelError,
    },
}

fn log_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    Rotation3::from_matrix_unchecked(*r).scaled_axis()
}

/// The images of a batch from its stars file alone (lost in space, docs/spec.md §14.5): in
/// order of first appearance, each with its detections and the identity quaternion as a
/// placeholder (not used).
pub fn inputs_from_stars(stars: &StarsFile) -> Vec<ImageInput> {
    let mut images: Vec<ImageInput> = stars
        .files
        .iter()
        .map(|(image, file)| ImageInput {
            image: *image,
            file: file.clone(),
            q: [1.0, 0.0, 0.0, 0.0],
            detections: Vec::new(),
        })
        .collect();
    let index: std::collections::HashMap<u64, usize> = images
        .iter()
        .enumerate()
        .map(|(k, a)| (a.image, k))
        .collect();
    for d in &stars.detections {
        images[index[&d.image]].detections.push(*d);
    }
    images
}

/// What phase 1 found for one image.
struct Solved {
    /// The detections used (index within the image, SNR cut applied).
    used: Vec<usize>,
    /// Their camera-frame lines of sight.
    dirs: Vec<Vector3<f64>>,
    /// Predicted inertial → camera matrix `M A`.
    c: Matrix3<f64>,
    own: Result<Hypothesis, solve::Unsolved>,
    /// `(b, u)` of the own solution's matches, for the common fit.
    pairs: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// Identifies the stars of `images` (docs/spec.md §14.4).
pub fn identify(
    camera: &CameraFile,
    catalog: &dyn Catalog,
    images: &[ImageInput],
    opts: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    identify_with_progress(camera, catalog, images, opts, &|_, _| {})
}

/// [`identify`], calling `progress(done, total)` as the images are solved on their own (the
/// longest phase; from the worker threads, in no particular order of images).
pub fn identify_with_progress(
    camera: &CameraFile,
    catalog: &dyn Catalog,
    images: &[ImageInput],
    opts: &IdentifyOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Identification, IdentifyError> {
    check_options(opts)?;
    let setup = Setup::new(camera, catalog, opts);
    let done = AtomicUsize::new(0);
    let solved: Vec<Solved> = images
        .par_iter()
        .map(|img| {
            let solved = setup.solve_alone(img);
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(n, images.len());
            solved
        })
        .collect();
    let consensus = setup.consensus(&solved);
    let mut results: Vec<ImageResult> = images
        .par_iter()
        .zip(solved.par_iter())
        .enumerate()
        .map(|(k, (img, sv))| setup.finish_image(&consensus, k, img, sv))
        .collect::<Result<_, IdentifyError>>()?;
    let (zero_point, rejected) = check_magnitudes(images, &mut results, opts.max_mag_diff);
    Ok(Identification {
        mode: opts.mode,
        common: consensus.common,
        zero_point,
        rejected_by_magnitude: rejected,
        images: results,
    })
}

/// What every phase of an identification shares: the camera, the catalog, the options and
/// the angles (rad) derived from them.
struct Setup<'a> {
    model: &'a dyn CameraModel,
    catalog: &'a dyn Catalog,
    opts: &'a IdentifyOptions,
    /// Mounting matrix `M`.
    m: Matrix3<f64>,
    field: f64,
    /// Match tolerance.
    tol: f64,
    params: SolveParams,
    /// Radius of the cone an image is solved in on its own.
    radius: f64,
}

/// What phase 2 found: the largest set of solved images that agree, and their rotation.
struct Consensus {
    inliers: HashSet<usize>,
    images_agreeing: usize,
    images_solved: usize,
    common: Option<CommonCorrection>,
}

impl<'a> Setup<'a> {
    fn new(camera: &'a CameraFile, catalog: &'a dyn Catalog, opts: &'a IdentifyOptions) -> Self {
        let model = camera.internal.as_ref();
        let ifov = 1.0 / model.focal_px();
        let tol = opts.tolerance_px * ifov;
        let field = field_radius(model);
        let max_rotation = opts.max_prior_error_deg.to_radians();
        Self {
            model,
            catalog,
            opts,
            m: camera.mounting.matrix(),
            field,
            tol,
            params: SolveParams {
                tol,
                max_rotation,
                min_stars: opts.min_stars,
                pattern_stars: opts.pattern_stars,
            },
            // The cone holds every star the true field can show when the prior is off by
            // the largest error searched.
            radius: field + max_rotation + 2.0 * tol,
        }
    }

    /// Phase 1: the image solved by pair-distance matching, trusting nothing of its prior
    /// but the cone.
    fn solve_alone(&self, img: &ImageInput) -> Solved {
        let opts = self.opts;
        let c = self.m * Attitude::new(img.q).matrix();
        let used: Vec<usize> = (0..img.detections.len())
            .filter(|&i| img.detections[i].snr >= opts.min_snr)
            .collect();
        let dirs: Vec<Vector3<f64>> = used
            .iter()
            .map(|&i| {
                let d = &img.detections[i];
                self.model.line_of_sight(d.s, d.l)
            })
            .collect();
        if dirs.len() < opts.min_stars {
            let detections = dirs.len();
            return Solved {
                used,
                dirs,
                c,
                own: Err(solve::Unsolved::TooFewDetections { detections }),
                pairs: Vec::new(),
            };
        }
        let flux: Vec<f64> = used.iter().map(|&i| img.detections[i].flux).collect();
        let mut sky = Sky::new(
            self.catalog,
            &c,
            self.radius,
            opts.mag_limit,
            opts.epoch_jyear,
            self.tol,
        );
        let own = solve::solve_image(&mut sky, &dirs, &flux, &self.params);
        let pairs = match &own {
            Ok(h) => h
                .matches
                .iter()
                .map(|&(d, k)| (dirs[d], sky.predicted[k]))
                .collect(),
            Err(_) => Vec::new(),
        };
        Solved {
            used,
            dirs,
            c,
            own,
            pairs,
        }
    }

    /// Two rotations agree when they move no star of the field by more than twice the
    /// tolerance: tilt (x, y) directly, roll about the boresight (z) times the field radius.
    fn agree(&self, a: &Matrix3<f64>, b: &Matrix3<f64>) -> bool {
        let d = log_rotation(&(a * b.transpose()));
        d.xy().norm() + d.z.abs() * self.field <= 2.0 * self.tol
    }

    /// Phase 2: the consensus of the per-image rotations, and one Wahba fit over all the
    /// matches of the images that agree.
    fn consensus(&self, solved: &[Solved]) -> Consensus {
        let solved_idx: Vec<usize> = (0..solved.len())
            .filter(|&k| solved[k].own.is_ok())
            .collect();
        let inliers = if self.opts.mode == PriorMode::PerImage {
            Vec::new()
        } else {
            self.largest_agreeing_set(solved, &solved_idx)
        };
        let consensus = match self.opts.mode {
            PriorMode::PerImage => false,
            PriorMode::Common => !inliers.is_empty(),
            PriorMode::Auto => inliers.len() >= 2 && 2 * inliers.len() >= solved_idx.len(),
        };
        let common = if consensus {
            solve::wahba(
                inliers
                    .iter()
                    .flat_map(|&k| solved[k].pairs.iter().copied()),
            )
            .map(|r| CommonCorrection {
                rotation: r,
                mounting: Mounting::from_matrix(&(r * self.m)),
                images_agreeing: inliers.len(),
                images_solved: solved_idx.len(),
            })
        } else {
            None
        };
        Consensus {
            images_agreeing: inliers.len(),
            images_solved: solved_idx.len(),
            inliers: inliers.into_iter().collect(),
            common,
        }
    }

    /// The largest set of the solved images `solved_idx` whose rotations all agree with one
    /// of them (the first such set on a tie).
    fn largest_agreeing_set(&self, solved: &[Solved], solved_idx: &[usize]) -> Vec<usize> {
        let rotation_of = |k: usize| solved[k].own.as_ref().map(|h| h.rotation).ok();
        let mut inliers: Vec<usize> = Vec::new();
        for &k in solved_idx {
            let rk = rotation_of(k).unwrap();
            let set: Vec<usize> = solved_idx
                .iter()
                .copied()
                .filter(|&j| self.agree(&rotation_of(j).unwrap(), &rk))
                .collect();
            if set.len() > inliers.len() {
                inliers = set;
            }
        }
        inliers
    }

    /// Which rotation image `k` is assigned under, or why it is not identified.
    fn choose_rotation(
        &self,
        consensus: &Consensus,
        k: usize,
        sv: &Solved,
    ) -> Result<(Matrix3<f64>, CorrectionSource), String> {
        match (self.opts.mode, &consensus.common) {
            (PriorMode::PerImage, _) | (PriorMode::Auto, None) => match &sv.own {
                Ok(h) => Ok((h.rotation, CorrectionSource::PerImage)),
                Err(e) => Err(e.to_string()),
            },
            (PriorMode::Common, None) => Err(format!(
                "no common correction: {} of {} solved images agree",
                consensus.images_agreeing, consensus.images_solved
            )),
            (PriorMode::Common, Some(c)) => Ok((c.rotation, CorrectionSource::Common)),
            (PriorMode::Auto, Some(c)) => match sv.own.as_ref().ok().map(|h| h.rotation) {
                Some(r) if !consensus.inliers.contains(&k) && !self.agree(&r, &c.rotation) => {
                    Ok((r, CorrectionSource::PerImage))
                }
                _ => Ok((c.rotation, CorrectionSource::Common)),
            },
        }
    }

    /// Phase 3 for image `k`: its rotation, its assignment in pixels and its correction.
    fn finish_image(
        &self,
        consensus: &Consensus,
        k: usize,
        img: &ImageInput,
        sv: &Solved,
    ) -> Result<ImageResult, IdentifyError> {
        let choice = self.choose_rotation(consensus, k, sv);
        let mut result = ImageResult {
            image: img.image,
            file: img.file.clone(),
            detections: img.detections.len(),
            pairings: Vec::new(),
            predicted_on_detector: 0,
            correction: None,
            status: ImageStatus::Unidentified(String::new()),
        };
        let (r, source) = match choice {
            Ok(x) => x,
            Err(reason) => {
                result.status = ImageStatus::Unidentified(reason);
                return Ok(result);
            }
        };
        if sv.used.is_empty() {
            result.status = ImageStatus::Unidentified("no detections".into());
            return Ok(result);
        }
        let (a, r) = self.assign_refined(img, sv, r, source)?;
        result.pairings = a
            .pairings
            .into_iter()
            .map(|p| Pairing {
                detection: sv.used[p.detection],
                ..p
            })
            .collect();
        result.predicted_on_detector = a.predicted_on_detector;
        result.correction = Some(self.m.transpose() * log_rotation(&r));
        result.status = if result.pairings.is_empty() {
            ImageStatus::Unidentified(
                "no detection within the tolerance of a predicted star".into(),
            )
        } else {
            ImageStatus::Identified(source)
        };
        Ok(result)
    }

    /// The image's assignment under `r`, refitted and assigned again when it pairs two or
    /// more stars; with the rotation of the final assignment.
    ///
    /// The common rotation leaves each image its own attitude error (arcseconds) on top of
    /// the camera model's, so it is assigned within twice the tolerance; a per-image
    /// rotation absorbs it.
    fn assign_refined(
        &self,
        img: &ImageInput,
        sv: &Solved,
        mut r: Matrix3<f64>,
        source: CorrectionSource,
    ) -> Result<(Assignment, Matrix3<f64>), IdentifyError> {
        let used: Vec<Detection> = sv.used.iter().map(|&i| img.detections[i]).collect();
        let assign_tol = match source {
            CorrectionSource::Common => 2.0 * self.opts.tolerance_px,
            CorrectionSource::PerImage => self.opts.tolerance_px,
        };
        let a = self.assign_under(img.image, &(r * sv.c), &used, assign_tol)?;
        if a.pairings.len() < 2 {
            return Ok((a, r));
        }
        let Some(r2) = solve::wahba(
            a.pairings
                .iter()
                .map(|p| (sv.dirs[p.detection], sv.c * p.star.direction)),
        ) else {
            return Ok((a, r));
        };
        r = refit(r, r2, source);
        let a = self.assign_under(img.image, &(r * sv.c), &used, assign_tol)?;
        Ok((a, r))
    }

    /// Mutual nearest neighbours in pixels between `used` and the catalog stars predicted
    /// with the inertial → camera matrix `c`.
    fn assign_under(
        &self,
        image: u64,
        c: &Matrix3<f64>,
        used: &[Detection],
        assign_tol: f64,
    ) -> Result<Assignment, IdentifyError> {
        let boresight = c.transpose() * Vector3::z();
        let stars = self.catalog.cone(
            &boresight,
            self.field + 4.0 * self.tol,
            self.opts.mag_limit,
            self.opts.epoch_jyear,
        );
        assign::assign(
            self.model,
            c,
            &stars,
            used,
            self.field + 2.0 * self.tol,
            assign_tol,
        )
        .map_err(|(star_id, source)| IdentifyError::Projection {
            image,
            star_id,
            source,
        })
    }
}

/// The rotation `r` of an image refitted to its matches, `r2`.
fn refit(r: Matrix3<f64>, r2: Matrix3<f64>, source: CorrectionSource) -> Matrix3<f64> {
    match source {
        CorrectionSource::PerImage => r2,
        // What is left after the common rotation is the image's attitude error, arcseconds;
        // its roll about the boresight moves no star measurably, and a few stars fix it
        // poorly, so only the tilt is taken.
        CorrectionSource::Common => {
            let mut d = log_rotation(&(r2 * r.transpose()));
            d.z = 0.0;
            Rotation3::new(d).into_inner() * r
        }
    }
}

/// Magnitude consistency over the batch: drops every pairing more than `max_mag_diff` from
/// the batch zero point; returns the zero point and how many pairings were dropped.
fn check_magnitudes(
    images: &[ImageInput],
    results: &mut [ImageResult],
    max_mag_diff: f64,
) -> (Option<f64>, usize) {
    let offset = |img: &ImageInput, p: &Pairing| {
        assign::instrumental_mag(img.detections[p.detection].flux).map(|m| p.star.mag - m)
    };
    let mut offsets: Vec<f64> = images
        .iter()
        .zip(results.iter())
        .flat_map(|(img, r)| r.pairings.iter().filter_map(move |p| offset(img, p)))
        .collect();
    let zero_point = assign::zero_point(&mut offsets);
    let mut rejected = 0;
    if let Some(zp) = zero_point {
        for (img, r) in images.iter().zip(results.iter_mut()) {
            let before = r.pairings.len();
            r.pairings
                .retain(|p| offset(img, p).is_none_or(|o| (o - zp).abs() <= max_mag_diff));
            rejected += before - r.pairings.len();
            if before > 0 && r.pairings.is_empty() {
                r.status = ImageStatus::Unidentified(format!(
                    "every match is more than {max_mag_diff} mag from the batch zero point"
                ));
            }
        }
    }
    (zero_point, rejected)
}

pub(crate) fn check_options(o: &IdentifyOptions) -> Result<(), IdentifyError> {
    let bad = |m: String| Err(IdentifyError::Option(m));
    // A match farther than 100 px is no match, and the candidate pairs grow with its
    // square (a tolerance of 1e9 px filled the memory).
    if !(o.tolerance_px.is_finite() && o.tolerance_px > 0.0 && o.tolerance_px <= 100.0) {
        return bad(format!(
            "the tolerance must be from 0 to 100 pixels (above 0), got {}",
            o.tolerance_px
        ));
    }
    if !(o.max_prior_error_deg.is_finite()
        && o.max_prior_error_deg > 0.0
        && o.max_prior_error_deg < 10.0)
    {
        return bad(format!(
            "the largest prior error must be in (0, 10) degrees, got {}",
            o.max_prior_error_deg
        ));
    }
    if o.min_stars < 3 {
        return bad(format!(
            "an image needs at least 3 stars to be identified on its own (2 always fit some rotation), got {}",
            o.min_stars
        ));
    }
    if o.pattern_stars < 3 {
        return bad(format!(
            "the pattern needs at least 3 stars, got {}",
            o.pattern_stars
        ));
    }
    if !(o.max_mag_diff.is_finite() && o.max_mag_diff > 0.0) {
        return bad(format!(
            "the magnitude tolerance must be positive, got {}",
            o.max_mag_diff
        ));
    }
    if !o.min_snr.is_finite() {
        return bad(format!(
            "the SNR cut must be a finite number, got {}",
            o.min_snr
        ));
    }
    // The faintest star of any catalog navcal reads is about G 21: a limit far outside the
    // catalogs' range is a typo, not a choice.
    if !(o.mag_limit >= -2.0 && o.mag_limit <= 25.0) {
        return bad(format!(
            "the magnitude limit must be in [-2, 25] (catalog magnitudes), got {}",
            o.mag_limit
        ));
    }
    // Proper motion is propagated linearly from the catalog epoch, which is a fair model
    // for centuries, not millennia.
    if !(o.epoch_jyear >= 1800.0 && o.epoch_jyear <= 2300.0) {
        return bad(format!(
            "the epoch must be in [1800, 2300] Julian years (linear proper motion from the catalog epoch), got {}",
            o.epoch_jyear
        ));
    }
    Ok(())
}
