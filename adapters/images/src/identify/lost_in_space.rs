//! Identification with no attitude prior (docs/spec.md §14.5, `navcal identify` without
//! `--attitude`): each image is solved on its own by navcal-lis against a pattern database —
//! its detections become nominal camera-frame directions through the camera file's model,
//! brightest first — which gives the image's inertial → camera rotation and the tangent-plane
//! scale `k` (the field of view). The camera's attitude is then `A = Mᵀ R` (the camera
//! file's mounting `M`), and the images go through the prior-based identification of
//! docs/spec.md §14.4 per image (`PriorMode::PerImage`, prior error 0.2°) with that attitude
//! as the prior and the camera's focal length divided by the batch's median `k` (one camera,
//! one lens): the same assignment in pixels, refit and magnitude check. The attitude written
//! for an identified image is the lost-in-space one corrected by that refit.

use nalgebra::{Rotation3, Vector3};
use navcal_catalogs::Catalog;
use navcal_io::camera_file::CameraFile;
use navcal_lis::{solve, Database, Field, SolveParams};
use navcal_models::frames::Attitude;
use navcal_models::CameraModel;
use rayon::prelude::*;

use super::Identification;
use super::{
    identify, IdentifyError, IdentifyOptions, ImageInput, ImageResult, ImageStatus, PriorMode,
};

/// Settings of the lost-in-space step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LisOptions {
    /// Range of the horizontal field of view searched, degrees (`None`: the database's).
    pub fov_range_deg: Option<(f64, f64)>,
    /// Largest false-match probability accepted.
    pub false_match_threshold: f64,
    /// Brightest detections whose 4-sets are looked up.
    pub pattern_stars: usize,
}

impl Default for LisOptions {
    fn default() -> Self {
        Self {
            fov_range_deg: None,
            false_match_threshold: 1e-9,
            pattern_stars: 14,
        }
    }
}

/// One image's lost-in-space solve.
#[derive(Clone, Debug, PartialEq)]
pub struct LisSolve {
    pub image: u64,
    /// The solved attitude (scalar first, inertial → ADCS), when solved.
    pub q: Option<[f64; 4]>,
    pub fov_deg: Option<f64>,
    pub false_match_probability: Option<f64>,
    /// Stars the verification matched.
    pub matched: usize,
    pub solve_ms: f64,
    /// Why it was not solved.
    pub failure: Option<String>,
}

/// Everything a lost-in-space identification found.
#[derive(Clone, Debug, PartialEq)]
pub struct LostInSpace {
    /// The images with the solved attitudes (an unsolved image keeps its input's).
    pub images: Vec<ImageInput>,
    pub identification: Identification,
    pub solves: Vec<LisSolve>,
    /// Median field of view over the solved images, degrees, and the focal length used for
    /// the final assignment, px.
    pub fov_deg: Option<f64>,
    pub focal_px: f64,
}

/// The detector's footprint in the nominal tangent plane, from its outer pixel edges (so the
/// field of view is that of `W` pixels, `2 atan(W·pitch / 2f)` for a centred pinhole).
pub fn nominal_field(model: &dyn CameraModel) -> Field {
    let d = *model.detector();
    let ([s0, s1], [l0, l1]) = d.extent();
    let mut f = Field {
        x_min: f64::INFINITY,
        x_max: f64::NEG_INFINITY,
        y_min: f64::INFINITY,
        y_max: f64::NEG_INFINITY,
    };
    let n = 16;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (s, l) = (s0 + t * (s1 - s0), l0 + t * (l1 - l0));
        for (s, l) in [(s, l0), (s, l1), (s0, l), (s1, l)] {
            let u = model.line_of_sight(s, l);
            let (x, y) = (u.x / u.z, u.y / u.z);
            f.x_min = f.x_min.min(x);
            f.x_max = f.x_max.max(x);
            f.y_min = f.y_min.min(y);
            f.y_max = f.y_max.max(y);
        }
    }
    f
}

/// A solved image's attitude matrix (inertial → ADCS) and tangent-plane scale.
type AttitudeAndScale = (nalgebra::Matrix3<f64>, f64);

/// The camera with its focal length divided by `k` (the models with a parameter `f`); the
/// others are returned as they are.
fn rescaled(camera: &CameraFile, k: f64) -> CameraFile {
    let mut out = camera.clone();
    let names = out.internal.parameters();
    if let Some(j) = names.iter().position(|p| p.name == "f") {
        let mut v = out.internal.values();
        v[j] /= k;
        if out.internal.set_values(&v).is_err() {
            return camera.clone();
        }
    }
    out
}

/// Solves every image of `images` with no prior against `db`, then identifies its stars
/// (module documentation). The input quaternions are not used.
pub fn identify_lost_in_space(
    camera: &CameraFile,
    catalog: &dyn Catalog,
    db: &Database,
    images: &[ImageInput],
    opts: &IdentifyOptions,
    lis: &LisOptions,
) -> Result<LostInSpace, IdentifyError> {
    let model = camera.internal.as_ref();
    let (fmin, fmax) = lis
        .fov_range_deg
        .unwrap_or((db.header().fov_min_deg, db.header().fov_max_deg));
    if !(fmin > 0.0 && fmin <= fmax) {
        return Err(IdentifyError::Option(format!(
            "the field-of-view range {fmin}..{fmax} deg is empty"
        )));
    }
    let p = lis.false_match_threshold;
    if !(p > 0.0 && p < 1.0) {
        // A probability of 1 or more accepts any chance match as a solution.
        return Err(IdentifyError::Option(format!(
            "--false-match-threshold {p}: must be a probability in (0, 1)"
        )));
    }
    let mut params = SolveParams::for_range(fmin, fmax, opts.tolerance_px / model.focal_px());
    params.false_match_threshold = p;
    params.pattern_stars = lis.pattern_stars.max(4);
    let solver = NoPrior {
        db,
        model,
        m: camera.mounting.matrix(),
        field: nominal_field(model),
        params,
        min_snr: opts.min_snr,
    };
    let solved: Vec<(LisSolve, Option<AttitudeAndScale>)> = images
        .par_iter()
        .map(|img| solver.solve_image(img))
        .collect();

    let mut scales: Vec<f64> = solved.iter().filter_map(|s| s.1.map(|x| x.1)).collect();
    scales.sort_by(f64::total_cmp);
    let k = scales.get(scales.len() / 2).copied();
    let scaled = rescaled(camera, k.unwrap_or(1.0));
    let fov_deg = k.map(|k| solver.field.fov_x(k).to_degrees());

    let mut inputs: Vec<ImageInput> = images.to_vec();
    let mut to_identify: Vec<ImageInput> = Vec::new();
    for (img, (_, s)) in inputs.iter_mut().zip(&solved) {
        if let Some((a, _)) = s {
            img.q = Attitude::from_matrix(a).q;
            to_identify.push(img.clone());
        }
    }
    let per_image = IdentifyOptions {
        mode: PriorMode::PerImage,
        max_prior_error_deg: 0.2,
        ..*opts
    };
    let found = identify(&scaled, catalog, &to_identify, &per_image)?;
    let results = merge_results(&mut inputs, &solved, found.images.clone());
    let identification = Identification {
        images: results,
        ..found
    };
    Ok(LostInSpace {
        images: inputs,
        identification,
        solves: solved.into_iter().map(|s| s.0).collect(),
        fov_deg,
        focal_px: scaled.internal.focal_px(),
    })
}

/// What solving an image with no prior needs.
struct NoPrior<'a> {
    db: &'a Database,
    model: &'a dyn CameraModel,
    /// Mounting matrix `M`.
    m: nalgebra::Matrix3<f64>,
    field: Field,
    params: SolveParams,
    min_snr: f64,
}

impl NoPrior<'_> {
    /// The solve of `img` from its detections above the SNR cut, brightest first.
    fn solve_image(&self, img: &ImageInput) -> (LisSolve, Option<AttitudeAndScale>) {
        let mut used: Vec<usize> = (0..img.detections.len())
            .filter(|&i| img.detections[i].snr >= self.min_snr)
            .collect();
        used.sort_by(|&a, &b| {
            img.detections[b]
                .flux
                .total_cmp(&img.detections[a].flux)
                .then(a.cmp(&b))
        });
        let dirs: Vec<Vector3<f64>> = used
            .iter()
            .map(|&i| {
                self.model
                    .line_of_sight(img.detections[i].s, img.detections[i].l)
            })
            .collect();
        let out = solve(self.db, &dirs, &self.field, &self.params);
        let ms = out.elapsed.as_secs_f64() * 1e3;
        match out.result {
            Ok(sol) => {
                let a = self.m.transpose() * sol.rotation;
                (
                    LisSolve {
                        image: img.image,
                        q: Some(Attitude::from_matrix(&a).q),
                        fov_deg: Some(sol.fov_deg),
                        false_match_probability: Some(sol.false_match_probability),
                        matched: sol.matches.len(),
                        solve_ms: ms,
                        failure: None,
                    },
                    Some((a, sol.scale)),
                )
            }
            Err(why) => (
                LisSolve {
                    image: img.image,
                    q: None,
                    fov_deg: None,
                    false_match_probability: None,
                    matched: 0,
                    solve_ms: ms,
                    failure: Some(why.to_string()),
                },
                None,
            ),
        }
    }
}

/// One result per image of `inputs`: the identification's, in order, of the solved ones
/// (whose written attitude becomes the lost-in-space one with the refit's correction), the
/// solve's failure for the others.
fn merge_results(
    inputs: &mut [ImageInput],
    solved: &[(LisSolve, Option<AttitudeAndScale>)],
    identified: Vec<ImageResult>,
) -> Vec<ImageResult> {
    let mut by_image = identified.into_iter();
    let mut results: Vec<ImageResult> = Vec::with_capacity(inputs.len());
    for (img, (lis_solve, s)) in inputs.iter_mut().zip(solved) {
        if s.is_some() {
            let r = by_image.next().expect("one result per identified input");
            if let (Some(e), ImageStatus::Identified(_)) = (r.correction, &r.status) {
                let a = Rotation3::new(e).into_inner() * Attitude::new(img.q).matrix();
                img.q = Attitude::from_matrix(&a).q;
            }
            results.push(r);
        } else {
            results.push(ImageResult {
                image: img.image,
                file: img.file.clone(),
                detections: img.detections.len(),
                pairings: Vec::new(),
                predicted_on_detector: 0,
                correction: None,
                status: ImageStatus::Unidentified(lis_solve.failure.clone().unwrap_or_default()),
            });
        }
    }
    results
}
