//! Rendering a scenario's sky into star images (docs/spec.md §14.2): the simulation
//! (navcal-sim's attitudes, catalog, true strict camera and attitude noise) says where each
//! star is; this module turns that into pixels — flux from magnitude ([`photometry`]), the
//! pixel-integrated PSF ([`psf`]), optional smear along the star's path during the exposure,
//! and the sensor's background, noise, defects and electronics ([`sensor`]) — and writes
//! one image file per attitude with `attitude.csv`, `stars_truth.csv`, `defects.csv`,
//! `camera.toml`, `truth.json` and `scenario.toml`.
//!
//! Memory: one image at a time. Determinism: every draw comes from the scenario seed on a
//! ChaCha stream of its own per (purpose, image), like the simulation, so image k does not
//! depend on how many images are rendered.

pub mod photometry;
pub mod psf;
pub mod sensor;

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::render_section::RenderSection;
use crate::scenario::Scenario;
use crate::simulate::{rng_for, sequence_step, simulate, SimError, SimRow, Simulation};
use nalgebra::{Matrix3, Vector3};
use navcal_catalogs::Catalog;
use navcal_io::atomic::AtomicFile;
use navcal_models::frames::exp_so3;
use navcal_models::{CameraModel, ModelError, StrictCamera};

use navcal_images::formats::{
    write_image, Format, HeaderCard, HeaderValue, ImageFileError, SampleType, WriteOptions,
};
use navcal_images::Image;
pub use psf::Psf;
pub use sensor::{Defect, Sensor};

/// RNG purposes of the renderer (the simulation uses 1–3).
const STREAM_PIXEL_NOISE: u64 = 16;
const STREAM_COSMIC: u64 = 17;
const STREAM_HOT: u64 = 18;

/// Smear sub-positions are at most this far apart, px.
const SMEAR_STEP_PX: f64 = 0.25;

/// Errors of a rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Image(#[from] ImageFileError),
    #[error("cannot write `{}`: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("image {image}: star {star_id} cannot be projected during the exposure: {source}")]
    Projection {
        image: u64,
        star_id: u64,
        source: ModelError,
    },
}

/// One star to render: its light spread over sub-positions (one without smear).
#[derive(Clone, Debug, PartialEq)]
pub struct Spot {
    /// (s, l) of each sub-position, px; equal shares of the light.
    pub path: Vec<(f64, f64)>,
    pub electrons: f64,
}

/// What one star became in one image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpotTruth {
    /// Light that fell on the detector, e⁻.
    pub on_detector_e: f64,
    /// The star's largest pixel (its own light plus the background), e⁻.
    pub peak_e: f64,
    pub saturated: bool,
}

/// Renders one exposure: the spots' light, then the sensor. Returns the image in ADU and
/// each spot's truth.
pub fn render_image(
    width: usize,
    height: usize,
    psf: &Psf,
    sensor: &Sensor,
    spots: &[Spot],
    cosmic: &[Defect],
    noise: &mut rand_chacha::ChaCha8Rng,
) -> (Image, Vec<SpotTruth>) {
    let mut px = vec![0.0f32; width * height];
    let mut truths = Vec::with_capacity(spots.len());
    for spot in spots {
        let share = spot.electrons / spot.path.len().max(1) as f64;
        let (mut total, mut peak) = (0.0, 0.0f64);
        if spot.path.len() == 1 {
            let (x, y) = spot.path[0];
            (total, peak) = psf.deposit(&mut px, width, height, x, y, share);
        } else {
            // The peak of a smeared star is that of the sum: render it alone first.
            let mut own = vec![0.0f32; width * height];
            for &(x, y) in &spot.path {
                total += psf.deposit(&mut own, width, height, x, y, share).0;
            }
            for (d, v) in px.iter_mut().zip(&own) {
                *d += v;
                peak = peak.max(*v as f64);
            }
        }
        let peak_e = peak + sensor.background_e();
        truths.push(SpotTruth {
            on_detector_e: total,
            peak_e,
            saturated: sensor.saturates(peak_e),
        });
    }
    sensor.read_out(&mut px, cosmic, noise);
    (
        Image::new(width, height, px).expect("width x height pixels"),
        truths,
    )
}

/// Totals of a rendering.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSummary {
    pub images: usize,
    pub stars: usize,
    pub saturated: usize,
    pub out: PathBuf,
}

struct Csv {
    file: std::io::BufWriter<AtomicFile>,
    path: PathBuf,
}

impl Csv {
    fn create(path: PathBuf, header: &str) -> Result<Self, RenderError> {
        let f = AtomicFile::create(&path).map_err(|source| RenderError::Write {
            path: path.clone(),
            source,
        })?;
        let mut c = Self {
            file: std::io::BufWriter::new(f),
            path,
        };
        c.line(header)?;
        Ok(c)
    }

    fn line(&mut self, text: &str) -> Result<(), RenderError> {
        writeln!(self.file, "{text}").map_err(|source| RenderError::Write {
            path: self.path.clone(),
            source,
        })
    }

    fn commit(self) -> Result<(), RenderError> {
        let path = self.path;
        let err = |source| RenderError::Write {
            path: path.clone(),
            source,
        };
        self.file
            .into_inner()
            .map_err(|e| err(e.into_error()))?
            .commit()
            .map_err(err)
    }
}

/// The file name of image `k`.
pub fn image_file_name(k: usize, format: Format) -> String {
    format!("image_{k:05}.{}", format.extension())
}

/// The scenario as rendered: the images carry the centroid noise, so the simulation's
/// centroid noise, check images and misidentifications are off.
pub fn rendered_scenario(scenario: &Scenario) -> Scenario {
    let mut s = *scenario;
    s.noise.centroid_sigma_px = 0.0;
    s.check.images = 0;
    s.wrong_star_fraction = 0.0;
    s
}

/// Renders every calibration image of `scenario` against `catalog` into `out` (created if
/// missing) as `format` files. `progress(done, total)` is called after each image.
pub fn render_scenario(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    out: &Path,
    format: Format,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RenderSummary, RenderError> {
    let sc = rendered_scenario(scenario);
    let sim = simulate(&sc, catalog)?;
    std::fs::create_dir_all(out).map_err(|source| RenderError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    let renderer = Renderer::new(&sc, &sim, out, format);
    let mut files = TruthFiles::create(out)?;
    let rows = &sim.calibration;
    let mut next = 0;
    let (mut n_stars, mut n_sat) = (0, 0);
    for k in 0..sc.images {
        let start = next;
        while next < rows.len() && rows[next].image == k as u64 {
            next += 1;
        }
        let image_rows: &[SimRow] = &rows[start..next];
        n_sat += renderer.render_one(k, image_rows, &mut files)?;
        n_stars += image_rows.len();
        progress(k + 1, sc.images);
    }
    files.attitude.commit()?;
    files.stars.commit()?;
    files.defects.commit()?;
    sim.truth
        .ground
        .camera_file()
        .write(out.join("camera.toml"))
        .map_err(|e| RenderError::Write {
            path: out.join("camera.toml"),
            source: std::io::Error::other(e.to_string()),
        })?;
    sim.truth.write(&out.join("truth.json"))?;
    scenario
        .write(&out.join("scenario.toml"))
        .map_err(|e| RenderError::Sim(e.into()))?;
    Ok(RenderSummary {
        images: sc.images,
        stars: n_stars,
        saturated: n_sat,
        out: out.to_path_buf(),
    })
}

/// The tables written beside the images.
struct TruthFiles {
    attitude: Csv,
    stars: Csv,
    defects: Csv,
}

impl TruthFiles {
    fn create(out: &Path) -> Result<Self, RenderError> {
        Ok(Self {
            attitude: Csv::create(out.join("attitude.csv"), "image,file,q0,q1,q2,q3,t")?,
            stars: Csv::create(
                out.join("stars_truth.csv"),
                "image,file,star_id,s,l,mag,electrons,snr,saturated",
            )?,
            defects: Csv::create(out.join("defects.csv"), "image,kind,s,l,electrons")?,
        })
    }
}

/// What rendering each image of a scenario shares.
struct Renderer<'a> {
    sc: &'a Scenario,
    sim: &'a Simulation,
    r: RenderSection,
    camera: StrictCamera,
    w: usize,
    h: usize,
    sensor: Sensor,
    psf: Psf,
    mounting: Matrix3<f64>,
    /// Fraction of a sequence step per second of exposure time.
    step: Vector3<f64>,
    sample: SampleType,
    out: &'a Path,
    format: Format,
}

impl<'a> Renderer<'a> {
    fn new(sc: &'a Scenario, sim: &'a Simulation, out: &'a Path, format: Format) -> Self {
        let r = sc.render;
        let camera = sc.true_camera();
        let d = camera.detector;
        let (w, h) = (d.width as usize, d.height as usize);
        let ifov_arcsec = (d.pixel_pitch_mm / camera.focal_mm).to_degrees() * 3600.0;
        let sky_e = photometry::sky_electrons(&r, ifov_arcsec);
        let sensor = Sensor::new(&r, w, h, sky_e, &mut rng_for(sc.seed, STREAM_HOT, 0));
        Self {
            sc,
            sim,
            r,
            camera,
            w,
            h,
            sensor,
            psf: Psf::from_section(&r),
            mounting: sc.true_mounting().matrix(),
            step: sequence_step(sc) / r.frame_interval_s,
            sample: if r.bit_depth <= 8 {
                SampleType::U8
            } else {
                SampleType::U16
            },
            out,
            format,
        }
    }

    /// Renders and writes image `k` of the stars `image_rows`, with its lines of the truth
    /// tables; returns how many of its stars saturate.
    fn render_one(
        &self,
        k: usize,
        image_rows: &[SimRow],
        files: &mut TruthFiles,
    ) -> Result<usize, RenderError> {
        let (sc, r) = (self.sc, &self.r);
        let a_true = self
            .sim
            .truth
            .true_attitude(k as u64)
            .expect("one truth attitude per image")
            .matrix();
        let spots = image_rows
            .iter()
            .map(|row| self.spot(k, &a_true, row))
            .collect::<Result<Vec<_>, RenderError>>()?;
        let cosmic = self
            .sensor
            .cosmic_rays(&mut rng_for(sc.seed, STREAM_COSMIC, k as u64));
        let (img, truths) = render_image(
            self.w,
            self.h,
            &self.psf,
            &self.sensor,
            &spots,
            &cosmic,
            &mut rng_for(sc.seed, STREAM_PIXEL_NOISE, k as u64),
        );

        let file = image_file_name(k, self.format);
        let q = self
            .sim
            .truth
            .reported_attitude(k as u64)
            .expect("one reported attitude per image")
            .q;
        let t = k as f64 * r.frame_interval_s;
        let mut opts = WriteOptions::new(self.sample);
        opts.fits_header = fits_cards(k, t, r, q);
        write_image(self.out.join(&file), &img, self.format, &opts)?;
        drop(img);

        files.attitude.line(&format!(
            "{k},{file},{},{},{},{},{t}",
            q[0], q[1], q[2], q[3]
        ))?;
        let n_sat = self.star_lines(k, &file, image_rows, &truths, &mut files.stars)?;
        for dft in self.sensor.hot_pixels() {
            files
                .defects
                .line(&format!("{k},hot,{},{},{}", dft.s, dft.l, dft.electrons))?;
        }
        for dft in &cosmic {
            files
                .defects
                .line(&format!("{k},cosmic,{},{},{}", dft.s, dft.l, dft.electrons))?;
        }
        Ok(n_sat)
    }

    /// The star `row` of image `k` as a spot: at its position, or along its smear during
    /// the exposure when smear is on.
    fn spot(&self, k: usize, a_true: &Matrix3<f64>, row: &SimRow) -> Result<Spot, RenderError> {
        let r = &self.r;
        let electrons = photometry::star_electrons(r, row.mag);
        if !r.smear {
            return Ok(Spot {
                path: vec![(row.s, row.l)],
                electrons,
            });
        }
        let v = row.apparent_direction();
        let at = |t: f64| {
            let u = self.mounting * exp_so3(&(-t * self.step)) * a_true * v;
            self.camera
                .project(&u)
                .map(|p| (p.x, p.y))
                .map_err(|source| RenderError::Projection {
                    image: k as u64,
                    star_id: row.star_id,
                    source,
                })
        };
        let half = r.exposure_s / 2.0;
        let (a, b) = (at(-half)?, at(half)?);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = (len / SMEAR_STEP_PX).ceil() as usize;
        let path = if n == 0 {
            vec![(row.s, row.l)]
        } else {
            (0..=n)
                .map(|i| at(-half + r.exposure_s * i as f64 / n as f64))
                .collect::<Result<_, _>>()?
        };
        Ok(Spot { path, electrons })
    }

    /// The lines of the star truth table of image `k`; returns how many stars saturate.
    fn star_lines(
        &self,
        k: usize,
        file: &str,
        image_rows: &[SimRow],
        truths: &[SpotTruth],
        stars: &mut Csv,
    ) -> Result<usize, RenderError> {
        let r = &self.r;
        let mut n_sat = 0;
        for (row, truth) in image_rows.iter().zip(truths) {
            let snr = photometry::expected_snr(
                r,
                photometry::star_electrons(r, row.mag),
                self.psf.variance(),
                self.sensor.background_e(),
            );
            stars.line(&format!(
                "{k},{file},{},{},{},{},{},{},{}",
                row.star_id,
                row.s,
                row.l,
                row.mag,
                photometry::star_electrons(r, row.mag),
                snr,
                u8::from(truth.saturated)
            ))?;
            n_sat += usize::from(truth.saturated);
        }
        Ok(n_sat)
    }
}

/// The FITS header of a rendered image: exposure, time and reported attitude.
fn fits_cards(
    k: usize,
    t: f64,
    r: &crate::render_section::RenderSection,
    q: [f64; 4],
) -> Vec<HeaderCard> {
    let f = HeaderValue::Float;
    let mut cards = vec![
        HeaderCard::new("CREATOR", HeaderValue::Text("navcal render".into()), ""),
        HeaderCard::new("IMAGE", HeaderValue::Int(k as i64), "image index"),
        HeaderCard::new("EXPTIME", f(r.exposure_s), "exposure time, s"),
        HeaderCard::new("OBSTIME", f(t), "mid-exposure time, s from image 0"),
        // FITS and SExtractor/SEP convention: GAIN is electrons per ADU (the inverse of the
        // render config's `gain_adu_per_e`), so other tools read the header right.
        HeaderCard::new("GAIN", f(1.0 / r.gain_adu_per_e), "electrons per ADU"),
        HeaderCard::new("BIASADU", f(r.bias_adu), "bias level, ADU"),
    ];
    for (i, qi) in q.iter().enumerate() {
        cards.push(HeaderCard::new(
            &format!("ATT_Q{i}"),
            f(*qi),
            "reported attitude, inertial to body, scalar first",
        ));
    }
    cards
}
