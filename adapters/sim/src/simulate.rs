//! The paper's simulation (docs/spec.md §7): renders a [`Scenario`] against a catalog into
//! calibration observations (attitude sequence, centroid and attitude noise, optional
//! aberration and misidentified stars) and noise-free check observations (random
//! attitudes, docs/spec.md §6), plus the [`Truth`] needed to evaluate a calibration.
//!
//! For a star of inertial direction `v`, the camera direction is `u = M A_true v` (eq. 10,
//! eq. 9); its true centroid inverts the true strict model (docs/spec.md §3.2) with
//! [`CameraModel::project`], which fails loudly rather than returning a wrong pixel. The
//! reported attitude is `A_reported = exp(−[ε]×)·A_true`, one ε per image.
//!
//! Determinism: every draw comes from a ChaCha8Rng seeded with the scenario seed, on a
//! stream of its own per (purpose, image). Image `k`'s noise therefore does not depend on
//! how many images are simulated, the first `n` images of a run of `N` are those of a run
//! of `n`, the check set does not depend on the calibration set, and images can be
//! rendered in parallel with identical results.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use navcal_models::frames::{exp_so3, ra_dec, star_vector};
use navcal_models::{Attitude, ModelError, Mounting, Observation, StrictCamera};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::scenario::{GroundCamera, MountingDeg, Scenario, ScenarioError};
use navcal_catalogs::{Catalog, CatalogStar};
use navcal_io::observations::row::ObsRow;
use navcal_models::aberration::aberrate;
use navcal_models::projection::{field_radius, project_star};

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

/// RNG purposes: the high half of the ChaCha stream number, the image index the low half.
const STREAM_NOISE: u64 = 1;
const STREAM_WRONG_STAR: u64 = 2;
const STREAM_CHECK_ATTITUDE: u64 = 3;

/// Errors of a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("{set} image {image}: star {star_id} cannot be projected by the true model: {source}")]
    Projection {
        set: &'static str,
        image: u64,
        star_id: u64,
        source: ModelError,
    },
    #[error("true camera model: {0}")]
    Camera(ModelError),
    #[error("cannot read `{path}`: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write `{path}`: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("truth file `{path}`: {message}")]
    Parse { path: String, message: String },
}

/// One simulated observation, in the shape of an observation-file row (docs/spec.md §8).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimRow {
    pub image: u64,
    /// Reported attitude quaternion, scalar first.
    pub q: [f64; 4],
    pub s: f64,
    pub l: f64,
    /// Catalog direction of the identified star (not aberrated).
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// Spacecraft velocity, inertial, km/s (present when the scenario sets one).
    pub velocity_kms: Option<[f64; 3]>,
    pub star_id: u64,
    pub mag: f64,
    /// The image's time (s) and temperature (°C), with a `[drift]` (docs/spec.md §15).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temp_c: Option<f64>,
}

impl SimRow {
    /// Catalog unit vector of the row's star, as a file reader rebuilds it.
    pub fn catalog_direction(&self) -> Vector3<f64> {
        star_vector(self.ra_deg.to_radians(), self.dec_deg.to_radians())
    }

    /// Direction the star is seen in: aberrated when the row carries a velocity.
    pub fn apparent_direction(&self) -> Vector3<f64> {
        self.obs_row().star_direction()
    }

    /// The row of the observation file (docs/spec.md §8) that carries this observation.
    pub fn obs_row(&self) -> ObsRow {
        ObsRow {
            image: self.image,
            q: self.q,
            s: self.s,
            l: self.l,
            ra_deg: self.ra_deg,
            dec_deg: self.dec_deg,
            velocity_kms: self.velocity_kms,
            star_id: Some(self.star_id),
            mag: Some(self.mag),
            centroid_sigma_px: None,
            t: self.t,
            temp_c: self.temp_c,
        }
    }

    /// The models' observation, exactly as reading the written file at `line` gives it.
    pub fn to_observation(&self, line: u64) -> Observation {
        self.obs_row().to_observation(line)
    }
}

/// File rows for [`navcal_io::observations::writer::write_observations`].
pub fn obs_rows(rows: &[SimRow]) -> Vec<ObsRow> {
    rows.iter().map(SimRow::obs_row).collect()
}

/// Converts rows to observations, numbering lines as a one-header CSV file does (row `i`
/// is line `i + 2`).
pub fn to_observations(rows: &[SimRow]) -> Vec<Observation> {
    rows.iter()
        .enumerate()
        .map(|(i, r)| r.to_observation(csv_line(i)))
        .collect()
}

/// File line of row index `i` in a CSV file with one header line.
pub fn csv_line(i: usize) -> u64 {
    i as u64 + 2
}

/// A calibration observation whose catalog star was deliberately replaced.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Misidentified {
    /// Index in the calibration rows.
    pub row: usize,
    /// Line in the calibration CSV (one header line).
    pub line: u64,
    pub image: u64,
    /// The star that made the centroid.
    pub true_star_id: u64,
    /// The star the row names instead.
    pub reported_star_id: u64,
}

/// Observations-per-image statistics of one image set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetStats {
    pub images: usize,
    pub rows: usize,
    pub mean_per_image: f64,
    pub min_per_image: usize,
    pub max_per_image: usize,
    pub empty_images: usize,
}

impl SetStats {
    fn from_counts(counts: &[usize]) -> Self {
        let rows: usize = counts.iter().sum();
        Self {
            images: counts.len(),
            rows,
            mean_per_image: if counts.is_empty() {
                0.0
            } else {
                rows as f64 / counts.len() as f64
            },
            min_per_image: counts.iter().copied().min().unwrap_or(0),
            max_per_image: counts.iter().copied().max().unwrap_or(0),
            empty_images: counts.iter().filter(|&&c| c == 0).count(),
        }
    }
}

/// Everything about a simulation that a calibration must not see and an evaluation needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    pub true_camera: StrictCamera,
    pub true_mounting: MountingDeg,
    /// Where the calibration starts from (table 2 "initial"); a docs/spec.md §8.3 camera file.
    pub ground: GroundCamera,
    pub scenario: Scenario,
    /// Half-angle of the catalog cone queried around each boresight, degrees.
    pub cone_radius_deg: f64,
    /// True attitude quaternion of calibration image `k` at index `k`.
    pub calibration_attitudes: Vec<[f64; 4]>,
    /// Attitude error ε of calibration image `k` (ADCS axes, arcsec):
    /// `A_reported = exp(−[ε]×)·A_true`.
    pub attitude_errors_arcsec: Vec<[f64; 3]>,
    /// Attitude of check image `k` (reported = true: check images are noise-free).
    pub check_attitudes: Vec<[f64; 4]>,
    pub misidentified: Vec<Misidentified>,
    pub calibration_stats: SetStats,
    pub check_stats: SetStats,
    /// With a `[drift]`: the dependence that describes it and the true coefficients
    /// (docs/spec.md §15); `true_camera` and `true_mounting` are then the reference values.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift: Option<crate::drift::DriftTruth>,
}

impl Truth {
    pub fn true_mounting(&self) -> Mounting {
        self.true_mounting.mounting()
    }

    /// True attitude of a calibration image.
    pub fn true_attitude(&self, image: u64) -> Option<Attitude> {
        self.calibration_attitudes
            .get(image as usize)
            .map(|q| Attitude::new(*q))
    }

    /// Reported attitude of a calibration image (its true attitude with the drawn error),
    /// the quaternion every row of the image carries.
    pub fn reported_attitude(&self, image: u64) -> Option<Attitude> {
        let a = self.true_attitude(image)?;
        let eps = self.attitude_errors_arcsec.get(image as usize)?;
        let eps = Vector3::from(*eps) * ARCSEC;
        Some(Attitude::from_matrix(&reported_attitude(&a.matrix(), &eps)))
    }

    /// Line numbers of the misidentified rows in the calibration CSV.
    pub fn misidentified_lines(&self) -> Vec<u64> {
        self.misidentified.iter().map(|m| m.line).collect()
    }

    /// Nominal IFOV in arcseconds (pixel pitch / ground focal length, docs/spec.md §7).
    pub fn ifov_arcsec(&self) -> f64 {
        self.ground.ifov_rad() / ARCSEC
    }

    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(self).expect("a truth always serialises")
    }

    pub fn from_json_str(text: &str, origin: &str) -> Result<Self, SimError> {
        serde_json::from_str(text).map_err(|e| SimError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })
    }

    pub fn write(&self, path: &Path) -> Result<(), SimError> {
        navcal_io::atomic::write_atomic(path, self.to_json_string()).map_err(|source| {
            SimError::Write {
                path: path.display().to_string(),
                source,
            }
        })
    }

    pub fn read(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json_str(&text, &path.display().to_string())
    }
}

/// The output of [`simulate`].
#[derive(Clone, Debug, PartialEq)]
pub struct Simulation {
    /// Calibration rows, images `0..N` in order, each image's rows contiguous.
    pub calibration: Vec<SimRow>,
    /// Noise-free check rows, images `0..C` in order.
    pub check: Vec<SimRow>,
    pub truth: Truth,
}

impl Simulation {
    pub fn calibration_observations(&self) -> Vec<Observation> {
        to_observations(&self.calibration)
    }

    pub fn check_observations(&self) -> Vec<Observation> {
        to_observations(&self.check)
    }
}

/// The RNG of one (purpose, image): the scenario seed on stream `purpose << 32 | image`.
/// The simulation uses purposes 1–3; the renderer (navcal-images) its own from 16 on.
pub fn rng_for(seed: u64, purpose: u64, image: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream((purpose << 32) | (image & 0xffff_ffff));
    rng
}

fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// Inertial → camera matrix whose boresight (+z) points at (ra, dec) with camera +x at
/// `roll` from the local east towards north.
pub fn camera_attitude_matrix(ra: f64, dec: f64, roll: f64) -> Matrix3<f64> {
    let z = star_vector(ra, dec);
    let (sa, ca) = ra.sin_cos();
    let (sd, cd) = dec.sin_cos();
    // Still a unit vector perpendicular to z at the poles, where it is the east of the
    // meridian `ra`.
    let east = Vector3::new(-sa, ca, 0.0);
    let north = Vector3::new(-sd * ca, -sd * sa, cd);
    let (sr, cr) = roll.sin_cos();
    let x = (cr * east + sr * north).normalize();
    let y = z.cross(&x);
    Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()])
}

/// True attitude matrices of the calibration sequence (docs/spec.md §7): image `k` is the initial
/// attitude turned by `k·θ` about a body-fixed axis.
pub fn sequence_attitudes(scenario: &Scenario) -> Vec<Matrix3<f64>> {
    let a = &scenario.attitude;
    let m = scenario.true_mounting().matrix();
    let c0 = camera_attitude_matrix(
        a.initial_ra_deg.to_radians(),
        a.initial_dec_deg.to_radians(),
        a.initial_roll_deg.to_radians(),
    );
    let a0 = m.transpose() * c0;
    let step = sequence_step(scenario);
    (0..scenario.images)
        .map(|k| exp_so3(&(-(k as f64) * step)) * a0)
        .collect()
}

/// The body-frame rotation vector (rad) of one step of the sequence: image `k` is
/// `exp(−[k·w]×)·A₀`, so the attitude a fraction `f` of a step after image `k` is
/// `exp(−[f·w]×)·A_k` (one fixed axis) — the body rate times the frame interval.
pub fn sequence_step(scenario: &Scenario) -> Vector3<f64> {
    let a = &scenario.attitude;
    let m = scenario.true_mounting().matrix();
    let (so, co) = a.axis_from_boresight_deg.to_radians().sin_cos();
    let (sz, cz) = a.axis_azimuth_deg.to_radians().sin_cos();
    let axis_body = m.transpose() * Vector3::new(so * cz, so * sz, co);
    a.rotation_per_image_rad() * axis_body
}

struct ImageOut {
    rows: Vec<SimRow>,
    /// (index within `rows`, true star id, reported star id)
    wrong: Vec<(usize, u64, u64)>,
}

#[derive(Clone)]
struct Renderer<'a> {
    scenario: &'a Scenario,
    catalog: &'a dyn Catalog,
    camera: StrictCamera,
    mounting: Matrix3<f64>,
    cone_radius: f64,
    velocity_kms: Option<Vector3<f64>>,
    /// The image's time and temperature, with a `[drift]`.
    conditions: Option<navcal_models::dependence::Conditions>,
}

impl Renderer<'_> {
    /// The renderer of an image taken at `at`: the true camera and mounting there.
    fn at(&self, at: navcal_models::dependence::Conditions) -> Self {
        let Some(drift) = &self.scenario.drift else {
            return self.clone();
        };
        let mut r = self.clone();
        r.camera = drift.camera(&self.scenario.true_camera(), at);
        r.mounting = drift.mounting(&self.scenario.true_mounting(), at).matrix();
        r.conditions = Some(at);
        r
    }
}

/// A star's position in degrees and the unit vector a file reader rebuilds from them, so
/// that the simulation renders exactly the direction the written file carries.
fn file_direction(star: &CatalogStar) -> (f64, f64, Vector3<f64>) {
    let (ra, dec) = ra_dec(&star.direction);
    let (ra_deg, dec_deg) = (ra.to_degrees(), dec.to_degrees());
    (
        ra_deg,
        dec_deg,
        star_vector(ra_deg.to_radians(), dec_deg.to_radians()),
    )
}

impl Renderer<'_> {
    /// Renders one image. `noise` carries the image's RNG when the image is noisy; the
    /// attitude error ε is then drawn first, the centroid noise after, per kept star.
    fn render(
        &self,
        set: &'static str,
        image: u64,
        a_true: &Matrix3<f64>,
        a_reported: &Matrix3<f64>,
        mut noise: Option<&mut ChaCha8Rng>,
        mut wrong_rng: Option<&mut ChaCha8Rng>,
    ) -> Result<ImageOut, SimError> {
        let d = self.camera.detector;
        let c = self.mounting * a_true;
        let boresight = c.transpose() * Vector3::z();
        let mut stars = self.catalog.cone(
            &boresight,
            self.cone_radius,
            self.scenario.catalog.mag_limit,
            self.scenario.catalog.epoch_jyear,
        );
        // A deterministic order independent of the catalog's index layout.
        stars.sort_by_key(|s| s.id);
        let q = Attitude::from_matrix(a_reported).q;
        let sigma = self.scenario.noise.centroid_sigma_px;
        let mut out = ImageOut {
            rows: Vec::with_capacity(stars.len()),
            wrong: Vec::new(),
        };
        for star in &stars {
            let (ra_deg, dec_deg, v_file) = file_direction(star);
            let v = match &self.velocity_kms {
                Some(vel) => aberrate(&v_file, vel),
                None => v_file,
            };
            let p = match project_star(&self.camera, &c, &v) {
                Ok(Some(p)) => p,
                Ok(None) => continue,
                Err(source) => {
                    return Err(SimError::Projection {
                        set,
                        image,
                        star_id: star.id,
                        source,
                    })
                }
            };
            let (s, l) = match noise.as_deref_mut() {
                Some(rng) => {
                    let ns: f64 = rng.sample(StandardNormal);
                    let nl: f64 = rng.sample(StandardNormal);
                    (p.x + sigma * ns, p.y + sigma * nl)
                }
                None => (p.x, p.y),
            };
            if !d.contains(s, l) {
                continue;
            }
            let mut replacement = None;
            if let Some(rng) = wrong_rng.as_deref_mut() {
                // Always draw, so the fraction does not shift other stars' choices.
                let draw: f64 = rng.gen();
                let pick: f64 = rng.gen();
                if draw < self.scenario.wrong_star_fraction {
                    let mut near = self.catalog.cone(
                        &star.direction,
                        self.scenario.wrong_star_radius_deg.to_radians(),
                        self.scenario.catalog.mag_limit,
                        self.scenario.catalog.epoch_jyear,
                    );
                    near.retain(|n| n.id != star.id);
                    near.sort_by_key(|s| s.id);
                    if !near.is_empty() {
                        let i = ((pick * near.len() as f64) as usize).min(near.len() - 1);
                        replacement = Some(near.swap_remove(i));
                    }
                }
            }
            let (ra_deg, dec_deg, named) = match &replacement {
                Some(r) => {
                    out.wrong.push((out.rows.len(), star.id, r.id));
                    let (ra_deg, dec_deg, _) = file_direction(r);
                    (ra_deg, dec_deg, r)
                }
                None => (ra_deg, dec_deg, star),
            };
            out.rows.push(SimRow {
                image,
                q,
                s,
                l,
                ra_deg,
                dec_deg,
                velocity_kms: self.scenario.velocity_kms,
                star_id: named.id,
                mag: named.mag,
                t: self.conditions.and_then(|c| c.t),
                temp_c: self.conditions.and_then(|c| c.temp_c),
            });
        }
        Ok(out)
    }
}

/// The attitude the ADCS reports for the true attitude `a_true` with error ε (rad):
/// `exp(−[ε]×)·A_true`.
pub fn reported_attitude(a_true: &Matrix3<f64>, eps: &Vector3<f64>) -> Matrix3<f64> {
    exp_so3(&(-eps)) * a_true
}

/// A uniformly distributed random attitude (normalised 4-D Gaussian quaternion).
fn random_attitude(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    loop {
        let q: [f64; 4] = [
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        ];
        if q.iter().map(|v| v * v).sum::<f64>() > 1e-6 {
            return Attitude::new(q).matrix();
        }
    }
}

/// Simulates the scenario's calibration and check images against `catalog`.
pub fn simulate(scenario: &Scenario, catalog: &dyn Catalog) -> Result<Simulation, SimError> {
    scenario.validate()?;
    let camera = scenario.true_camera();
    let field = field_radius(&camera);
    let beta = scenario.beta().map(Vector3::from);
    let velocity_kms = scenario.velocity_kms.map(Vector3::from);
    // Margin: aberration shifts stars by up to |β|; 2 % and 30" cover the strict model's
    // departures from the border sampling.
    let cone_radius = field * 1.02 + 30.0 * ARCSEC + beta.map_or(0.0, |b| b.norm());
    let renderer = Renderer {
        scenario,
        catalog,
        camera: camera.clone(),
        mounting: scenario.true_mounting().matrix(),
        cone_radius,
        velocity_kms,
        conditions: None,
    };
    let drift = scenario.drift;
    let sigma_att = scenario.noise.attitude_sigma_arcsec * ARCSEC;
    let seed = scenario.seed;
    let with_wrong = scenario.wrong_star_fraction > 0.0;

    let truth_attitudes = sequence_attitudes(scenario);
    let calibration: Vec<(ImageOut, [f64; 3])> = truth_attitudes
        .par_iter()
        .enumerate()
        .map(|(k, a_true)| {
            let mut rng = rng_for(seed, STREAM_NOISE, k as u64);
            let eps = sigma_att * normal3(&mut rng);
            let a_rep = reported_attitude(a_true, &eps);
            let mut wrong = with_wrong.then(|| rng_for(seed, STREAM_WRONG_STAR, k as u64));
            let image = drift.map(|d| renderer.at(d.conditions(k as u64)));
            let out = image.as_ref().unwrap_or(&renderer).render(
                "calibration",
                k as u64,
                a_true,
                &a_rep,
                Some(&mut rng),
                wrong.as_mut(),
            )?;
            Ok((out, (eps / ARCSEC).into()))
        })
        .collect::<Result<_, SimError>>()?;

    let check_truth: Vec<Matrix3<f64>> = (0..scenario.check.images)
        .map(|k| random_attitude(&mut rng_for(seed, STREAM_CHECK_ATTITUDE, k as u64)))
        .collect();
    let check: Vec<ImageOut> = check_truth
        .par_iter()
        .enumerate()
        .map(|(k, a)| {
            // Check images at the reference conditions (t = 0, the mean temperature).
            let image = drift.map(|d| {
                renderer.at(navcal_models::dependence::Conditions {
                    t: Some(0.0),
                    temp_c: Some(d.temp_mean_c),
                })
            });
            image
                .as_ref()
                .unwrap_or(&renderer)
                .render("check", k as u64, a, a, None, None)
        })
        .collect::<Result<_, SimError>>()?;

    let mut rows = Vec::new();
    let mut misidentified = Vec::new();
    let mut counts = Vec::with_capacity(calibration.len());
    let mut errors = Vec::with_capacity(calibration.len());
    for (out, eps) in calibration {
        for (i, true_id, reported_id) in out.wrong {
            let row = rows.len() + i;
            misidentified.push(Misidentified {
                row,
                line: csv_line(row),
                image: out.rows[i].image,
                true_star_id: true_id,
                reported_star_id: reported_id,
            });
        }
        counts.push(out.rows.len());
        rows.extend(out.rows);
        errors.push(eps);
    }
    let check_counts: Vec<usize> = check.iter().map(|o| o.rows.len()).collect();
    let check_rows: Vec<SimRow> = check.into_iter().flat_map(|o| o.rows).collect();

    let truth = Truth {
        true_camera: camera,
        true_mounting: scenario.camera.mounting,
        ground: scenario.ground_camera(),
        scenario: *scenario,
        cone_radius_deg: cone_radius.to_degrees(),
        calibration_attitudes: truth_attitudes
            .iter()
            .map(|a| Attitude::from_matrix(a).q)
            .collect(),
        attitude_errors_arcsec: errors,
        check_attitudes: check_truth
            .iter()
            .map(|a| Attitude::from_matrix(a).q)
            .collect(),
        misidentified,
        calibration_stats: SetStats::from_counts(&counts),
        check_stats: SetStats::from_counts(&check_counts),
        drift: drift.map(|d| d.truth()),
    };
    Ok(Simulation {
        calibration: rows,
        check: check_rows,
        truth,
    })
}
