//! `navcal.identify`: stars and attitudes (or none: lost in space) to the observation and
//! report columns `navcal identify` writes, through `navcal_images::identify`.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use numpy::{IntoPyArray, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use navcal_catalogs::Catalog;
use navcal_images::extract::Flags;
use navcal_images::identify::attitude_input::AttitudeRow;
use navcal_images::identify::catalog_choice::open_catalog;
use navcal_images::identify::lost_in_space::{identify_lost_in_space, LisOptions, LostInSpace};
use navcal_images::identify::output::observation_rows;
use navcal_images::identify::stars_input::{read_stars, StarsFile};
use navcal_images::identify::{
    identify, inputs_from_stars, join_inputs_named, Detection, Identification, IdentifyError,
    IdentifyOptions, IdentifyRequest, ImageInput, ImageStatus,
};
use navcal_io::camera_file::CameraFile;
use navcal_io::observations::row::ObsRow;
use navcal_io::{FileError, FileErrorKind};
use navcal_lis::{build_database, BuildParams, Database};

use super::ARCSEC;
use crate::errors::{file_error, raise};
use crate::read_camera;

/// The stars columns `identify` reads (docs/spec.md §14.4): `image, s, l, sigma_s,
/// sigma_l, flux, snr`, and `file`, `flags` when given; row `i` is line `i + 2` in errors.
fn stars_from_columns(cols: &Bound<'_, PyDict>, origin: &str) -> PyResult<StarsFile> {
    const NUMBERS: [&str; 6] = ["s", "l", "sigma_s", "sigma_l", "flux", "snr"];
    let table = StarColumns::new(cols, origin)?;
    let missing: Vec<String> = std::iter::once("image")
        .chain(NUMBERS)
        .filter(|n| table.position(n).is_none())
        .map(|n| format!("`{n}`"))
        .collect();
    if !missing.is_empty() {
        return Err(raise(
            "InputError",
            format!(
                "{origin}: missing column(s) {} (identify needs image, s, l, sigma_s, sigma_l, \
                 flux, snr of the stars file, docs/spec.md §14.3)",
                missing.join(", ")
            ),
        ));
    }
    let image = table.images()?;
    let n = image.len();
    let mut values: Vec<Vec<f64>> = Vec::with_capacity(NUMBERS.len());
    for name in NUMBERS {
        values.push(table.floats(name, n)?);
    }
    let files = table.strings("file", n)?;
    let flags = table.strings("flags", n)?;
    let mut out = StarsFile::default();
    let mut seen = HashSet::new();
    for i in 0..n {
        let flag = match &flags {
            Some(f) => table.flag(&f[i], i)?,
            None => Flags::NONE,
        };
        let v = |k: usize| values[k][i];
        out.detections.push(Detection {
            image: image[i],
            s: v(0),
            l: v(1),
            sigma_s: v(2),
            sigma_l: v(3),
            flux: v(4),
            snr: v(5),
            flags: u32::from(flag.bits()),
        });
        out.lines.push(i as u64 + 2);
        if seen.insert(image[i]) {
            let file = files.as_ref().map(|f| f[i].clone()).unwrap_or_default();
            out.files.push((image[i], file));
        }
    }
    Ok(out)
}

/// The columns of a stars table given as a dict of arrays, read one by one with the
/// stars file's checks.
struct StarColumns<'a, 'py> {
    cols: &'a Bound<'py, PyDict>,
    origin: &'a str,
    names: Vec<String>,
}

impl<'a, 'py> StarColumns<'a, 'py> {
    fn new(cols: &'a Bound<'py, PyDict>, origin: &'a str) -> PyResult<Self> {
        let names: Vec<String> = cols
            .keys()
            .iter()
            .map(|k| k.extract::<String>())
            .collect::<PyResult<_>>()?;
        Ok(Self {
            cols,
            origin,
            names,
        })
    }

    /// The 1-based column number of `name`, as a file's errors give it.
    fn position(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|c| c == name).map(|p| p + 1)
    }

    /// Row `i`'s error `kind` in the column `name`.
    fn cell_error(&self, kind: FileErrorKind, i: usize, name: &str) -> PyErr {
        raise(
            "InputError",
            FileError::new(self.origin, kind)
                .at_line(i as u64 + 2)
                .at_column(self.position(name).unwrap_or(0), name)
                .to_string(),
        )
    }

    /// The `image` column, unsigned or signed integers (none negative).
    fn images(&self) -> PyResult<Vec<u64>> {
        let origin = self.origin;
        let image = self.cols.get_item("image")?.expect("checked above");
        if let Ok(a) = image.extract::<PyReadonlyArray1<'_, u64>>() {
            return Ok(a.as_slice()?.to_vec());
        }
        let a: PyReadonlyArray1<'_, i64> = image.extract().map_err(|_| {
            raise(
                "InputError",
                format!("{origin}: column `image` is not a one-dimensional integer array"),
            )
        })?;
        let mut v = Vec::with_capacity(a.len());
        for (i, &x) in a.as_slice()?.iter().enumerate() {
            v.push(u64::try_from(x).map_err(|_| {
                self.cell_error(FileErrorKind::NotAnInteger(x.to_string()), i, "image")
            })?);
        }
        Ok(v)
    }

    /// The float64 column `name` of `n` finite values.
    fn floats(&self, name: &str, n: usize) -> PyResult<Vec<f64>> {
        let origin = self.origin;
        let a: PyReadonlyArray1<'_, f64> = self
            .cols
            .get_item(name)?
            .expect("checked above")
            .extract()
            .map_err(|_| {
                raise(
                    "InputError",
                    format!("{origin}: column `{name}` is not a one-dimensional float64 array"),
                )
            })?;
        let v = a.as_slice()?.to_vec();
        if v.len() != n {
            return Err(raise(
                "InputError",
                format!(
                    "{origin}: column `{name}` has {} values, column `image` {n}",
                    v.len()
                ),
            ));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(self.cell_error(FileErrorKind::NotFinite(v[i].to_string()), i, name));
        }
        Ok(v)
    }

    /// The optional string column `name` of `n` values (`None` values read as empty).
    fn strings(&self, name: &str, n: usize) -> PyResult<Option<Vec<String>>> {
        let origin = self.origin;
        let Some(v) = self.cols.get_item(name)? else {
            return Ok(None);
        };
        let v: Vec<Option<String>> = v.extract().map_err(|_| {
            raise(
                "InputError",
                format!("{origin}: column `{name}` is not a sequence of strings"),
            )
        })?;
        if v.len() != n {
            return Err(raise(
                "InputError",
                format!(
                    "{origin}: column `{name}` has {} values, column `image` {n}",
                    v.len()
                ),
            ));
        }
        Ok(Some(v.into_iter().map(Option::unwrap_or_default).collect()))
    }

    /// The flags `text` of row `i`.
    fn flag(&self, text: &str, i: usize) -> PyResult<Flags> {
        text.trim()
            .parse::<Flags>()
            .map_err(|e| self.cell_error(FileErrorKind::Invalid(e), i, "flags"))
    }
}

/// The attitude columns `image, q0..q3` (and `file` when given) as the attitude file's
/// rows, with its checks (unit quaternion within 1e-3, one row per image).
fn attitudes_from_columns(cols: &Bound<'_, PyDict>, origin: &str) -> PyResult<Vec<AttitudeRow>> {
    let image: Vec<u64> = {
        let v = cols.get_item("image")?.ok_or_else(|| {
            raise(
                "InputError",
                format!("{origin}: missing column `image` (attitudes are image, q0..q3)"),
            )
        })?;
        v.extract::<Vec<u64>>().map_err(|_| {
            raise(
                "InputError",
                format!("{origin}: column `image` is not a sequence of non-negative integers"),
            )
        })?
    };
    let mut q: Vec<Vec<f64>> = Vec::new();
    for name in ["q0", "q1", "q2", "q3"] {
        let v = cols.get_item(name)?.ok_or_else(|| {
            raise(
                "InputError",
                format!("{origin}: missing column `{name}` (attitudes are image, q0..q3)"),
            )
        })?;
        let v: Vec<f64> = v.extract().map_err(|_| {
            raise(
                "InputError",
                format!("{origin}: column `{name}` is not a sequence of numbers"),
            )
        })?;
        if v.len() != image.len() {
            return Err(raise(
                "InputError",
                format!(
                    "{origin}: column `{name}` has {} values, column `image` {}",
                    v.len(),
                    image.len()
                ),
            ));
        }
        q.push(v);
    }
    let files: Option<Vec<String>> = match cols.get_item("file")? {
        Some(v) => Some(v.extract().map_err(|_| {
            raise(
                "InputError",
                format!("{origin}: column `file` is not a sequence of strings"),
            )
        })?),
        None => None,
    };
    let mut rows = Vec::with_capacity(image.len());
    let mut seen: HashMap<u64, u64> = HashMap::new();
    for (i, &id) in image.iter().enumerate() {
        let line = i as u64 + 2;
        let qi = [q[0][i], q[1][i], q[2][i], q[3][i]];
        let norm = qi.iter().map(|v| v * v).sum::<f64>().sqrt();
        // The attitude file's tolerance (docs/spec.md §14.4).
        if (norm - 1.0).abs() > 1e-3 || norm.is_nan() {
            return Err(raise(
                "InputError",
                FileError::new(origin, FileErrorKind::QuaternionNorm { norm })
                    .at_line(line)
                    .to_string(),
            ));
        }
        if let Some(first) = seen.insert(id, line) {
            return Err(raise(
                "InputError",
                FileError::new(
                    origin,
                    FileErrorKind::Invalid(format!(
                        "image {id} has a second attitude (the first is on line {first})"
                    )),
                )
                .at_line(line)
                .to_string(),
            ));
        }
        rows.push(AttitudeRow {
            image: id,
            file: files
                .as_ref()
                .and_then(|f| f.get(i).cloned())
                .unwrap_or_default(),
            q: qi,
            line,
        });
    }
    Ok(rows)
}

/// The observation rows as columns, named as the observation file's (docs/spec.md §8.1).
fn observation_columns<'py>(py: Python<'py>, rows: &[ObsRow]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let f = |g: &dyn Fn(&ObsRow) -> f64| rows.iter().map(g).collect::<Vec<f64>>();
    out.set_item(
        "image",
        rows.iter()
            .map(|r| r.image)
            .collect::<Vec<u64>>()
            .into_pyarray(py),
    )?;
    for k in 0..4 {
        out.set_item(format!("q{k}"), f(&|r| r.q[k]).into_pyarray(py))?;
    }
    out.set_item("s", f(&|r| r.s).into_pyarray(py))?;
    out.set_item("l", f(&|r| r.l).into_pyarray(py))?;
    out.set_item("ra_deg", f(&|r| r.ra_deg).into_pyarray(py))?;
    out.set_item("dec_deg", f(&|r| r.dec_deg).into_pyarray(py))?;
    out.set_item(
        "star_id",
        rows.iter()
            .map(|r| r.star_id.unwrap_or(0))
            .collect::<Vec<u64>>()
            .into_pyarray(py),
    )?;
    out.set_item("mag", f(&|r| r.mag.unwrap_or(f64::NAN)).into_pyarray(py))?;
    for (k, name) in ["sigma_s", "sigma_l"].into_iter().enumerate() {
        out.set_item(
            name,
            f(&|r| r.centroid_sigma_px.map_or(f64::NAN, |s| s[k])).into_pyarray(py),
        )?;
    }
    Ok(out)
}

/// The per-image results as columns: the report's (docs/spec.md §14.4) at full precision,
/// and, lost in space, the solve's (§14.5).
fn report_columns<'py>(
    py: Python<'py>,
    id: &Identification,
    lis: Option<&navcal_images::identify::lost_in_space::LostInSpace>,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let r = &id.images;
    let ints = |g: &dyn Fn(usize) -> u64| (0..r.len()).map(g).collect::<Vec<u64>>();
    let nums = |g: &dyn Fn(usize) -> Option<f64>| {
        (0..r.len())
            .map(|i| g(i).unwrap_or(f64::NAN))
            .collect::<Vec<f64>>()
    };
    out.set_item("image", ints(&|i| r[i].image).into_pyarray(py))?;
    out.set_item("file", PyList::new(py, r.iter().map(|x| x.file.as_str()))?)?;
    out.set_item(
        "detections",
        ints(&|i| r[i].detections as u64).into_pyarray(py),
    )?;
    out.set_item("matched", ints(&|i| r[i].matched() as u64).into_pyarray(py))?;
    out.set_item(
        "unmatched_detections",
        ints(&|i| r[i].unmatched_detections() as u64).into_pyarray(py),
    )?;
    out.set_item(
        "unmatched_predictions",
        ints(&|i| r[i].unmatched_predictions() as u64).into_pyarray(py),
    )?;
    for (k, name) in [
        "correction_x_arcsec",
        "correction_y_arcsec",
        "correction_z_arcsec",
    ]
    .into_iter()
    .enumerate()
    {
        out.set_item(
            name,
            nums(&|i| r[i].correction.map(|e| e[k] / ARCSEC)).into_pyarray(py),
        )?;
    }
    out.set_item(
        "correction_arcsec",
        nums(&|i| r[i].correction.map(|e| e.norm() / ARCSEC)).into_pyarray(py),
    )?;
    out.set_item(
        "residual_rms_px",
        nums(&|i| r[i].residual_rms_px()).into_pyarray(py),
    )?;
    let (source, status, reason): (Vec<&str>, Vec<&str>, Vec<&str>) = r
        .iter()
        .map(|x| match &x.status {
            ImageStatus::Identified(s) => (s.name(), "identified", ""),
            ImageStatus::Unidentified(why) => ("", "unidentified", why.as_str()),
        })
        .fold((vec![], vec![], vec![]), |mut acc, (a, b, c)| {
            acc.0.push(a);
            acc.1.push(b);
            acc.2.push(c);
            acc
        });
    out.set_item("correction", PyList::new(py, source)?)?;
    out.set_item("status", PyList::new(py, status)?)?;
    out.set_item("reason", PyList::new(py, reason)?)?;
    if let Some(lis) = lis {
        let s = &lis.solves;
        let sn = |g: &dyn Fn(usize) -> Option<f64>| {
            (0..s.len())
                .map(|i| g(i).unwrap_or(f64::NAN))
                .collect::<Vec<f64>>()
        };
        out.set_item(
            "lis_status",
            PyList::new(
                py,
                s.iter()
                    .map(|x| if x.q.is_some() { "solved" } else { "unsolved" }),
            )?,
        )?;
        out.set_item("fov_deg", sn(&|i| s[i].fov_deg).into_pyarray(py))?;
        out.set_item(
            "false_match_probability",
            sn(&|i| s[i].false_match_probability).into_pyarray(py),
        )?;
        out.set_item("solve_ms", sn(&|i| Some(s[i].solve_ms)).into_pyarray(py))?;
        out.set_item(
            "lis_matched",
            s.iter()
                .map(|x| x.matched as u64)
                .collect::<Vec<u64>>()
                .into_pyarray(py),
        )?;
        for k in 0..4 {
            out.set_item(
                format!("q{k}"),
                sn(&|i| s[i].q.map(|_| lis.images[i].q[k])).into_pyarray(py),
            )?;
        }
        out.set_item(
            "lis_failure",
            PyList::new(py, s.iter().map(|x| x.failure.clone().unwrap_or_default()))?,
        )?;
    }
    Ok(out)
}

/// Identifies the stars (a stars file, or its columns) as `navcal identify` does
/// (docs/spec.md §14.4; without attitudes, lost in space, §14.5). Returns the observation
/// columns, the per-image columns and a dict of the batch's results (common correction,
/// zero point, field of view).
#[pyfunction]
#[pyo3(signature = (*, stars_path=None, stars_columns=None, stars_origin, camera_path=None,
    camera_json=None, catalog, catalog_format=None, attitude_path=None, attitude_columns=None,
    attitude_origin="<attitude>", options="{}", lis_db=None, fov_deg=None, lis_mag_limit=7.0,
    false_match_threshold=1e-9))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn identify_stars<'py>(
    py: Python<'py>,
    stars_path: Option<PathBuf>,
    stars_columns: Option<Bound<'py, PyDict>>,
    stars_origin: String,
    camera_path: Option<PathBuf>,
    camera_json: Option<String>,
    catalog: String,
    catalog_format: Option<String>,
    attitude_path: Option<PathBuf>,
    attitude_columns: Option<Bound<'py, PyDict>>,
    attitude_origin: &str,
    options: &str,
    lis_db: Option<PathBuf>,
    fov_deg: Option<(f64, f64)>,
    lis_mag_limit: f64,
    false_match_threshold: f64,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    // The identification options' one schema (`IdentifyRequest`, as the CLI's flags),
    // checked before any file is read.
    let opts = IdentifyRequest::from_json(options)
        .map_err(|e| raise("ConfigError", e))?
        .checked()
        .map_err(|e| raise("ConfigError", e.to_string()))?;
    let camera = read_camera(camera_path, camera_json.as_deref())?;
    let stars = match (&stars_path, &stars_columns) {
        (Some(p), _) => read_stars(p).map_err(|e| file_error(&e))?,
        (None, Some(c)) => stars_from_columns(c, &stars_origin)?,
        (None, None) => return Err(raise("InputError", "no stars given".into())),
    };
    stars
        .check_detector(std::path::Path::new(&stars_origin), &camera.detector)
        .map_err(|e| file_error(&e))?;
    let attitudes = AttitudeInput {
        path: attitude_path,
        columns: attitude_columns,
        origin: attitude_origin,
    };
    // Joined before the catalog is opened: a bad pairing of the inputs is found at once.
    let joined = attitudes.join(&stars, &stars_origin)?;
    let catalog_box = open_catalog(&catalog, catalog_format.as_deref())
        .map_err(|e| raise("InputError", format!("catalog {catalog}: {e}")))?;
    let cat = catalog_box.as_ref();
    let info = PyDict::new(py);
    let (images, id, lis) = match joined {
        Some(images) => {
            let id = py
                .detach(|| identify(&camera, cat, &images, &opts))
                .map_err(identify_error)?;
            (images, id, None)
        }
        None => {
            let request = LisRequest {
                lis_db,
                fov_deg,
                mag_limit: lis_mag_limit,
                epoch: opts.epoch_jyear,
                false_match_threshold,
            };
            let found = request.run(py, &camera, cat, &stars, &opts)?;
            info.set_item("fov_deg", found.fov_deg)?;
            info.set_item("focal_px", found.focal_px)?;
            let images = found.images.clone();
            let id = found.identification.clone();
            (images, id, Some(found))
        }
    };
    let rows = observation_rows(&images, &id);
    if rows.is_empty() {
        return Err(raise(
            "InputError",
            format!("{stars_origin}: no star was identified: no observations"),
        ));
    }
    batch_info(py, &info, &id, stars.detections.len())?;
    let obs = observation_columns(py, &rows)?;
    let report = report_columns(py, &id, lis.as_ref())?;
    Ok((obs, report, info))
}

fn identify_error(e: IdentifyError) -> PyErr {
    match e {
        IdentifyError::Option(_) => raise("ConfigError", e.to_string()),
        other => raise("SolveError", other.to_string()),
    }
}

/// The attitudes given to `identify`: a file, columns, or neither (lost in space).
struct AttitudeInput<'a, 'py> {
    path: Option<PathBuf>,
    columns: Option<Bound<'py, PyDict>>,
    origin: &'a str,
}

impl AttitudeInput<'_, '_> {
    /// The images of `stars` joined with the attitudes, when there are any.
    fn join(&self, stars: &StarsFile, stars_origin: &str) -> PyResult<Option<Vec<ImageInput>>> {
        let attitudes = match (&self.path, &self.columns) {
            (Some(p), _) => navcal_images::identify::attitude_input::read_attitudes(p)
                .map_err(|e| file_error(&e))?,
            (None, Some(c)) => attitudes_from_columns(c, self.origin)?,
            (None, None) => return Ok(None),
        };
        // Errors name the attitude file as the CLI's do (its path, or the columns' origin).
        let att_origin = self
            .path
            .clone()
            .unwrap_or_else(|| PathBuf::from(self.origin));
        join_inputs_named(stars, Path::new(stars_origin), &attitudes, &att_origin)
            .map(Some)
            .map_err(|e| file_error(&e))
    }
}

/// What lost in space needs beyond the identification's options.
struct LisRequest {
    lis_db: Option<PathBuf>,
    fov_deg: Option<(f64, f64)>,
    /// Faintest magnitude of a database built in memory.
    mag_limit: f64,
    epoch: f64,
    false_match_threshold: f64,
}

impl LisRequest {
    /// Solves the images of `stars` with no prior, then identifies their stars.
    fn run(
        &self,
        py: Python<'_>,
        camera: &CameraFile,
        cat: &dyn Catalog,
        stars: &StarsFile,
        opts: &IdentifyOptions,
    ) -> PyResult<LostInSpace> {
        let db = self.database(py, cat)?;
        let inputs = inputs_from_stars(stars);
        let lis_opts = LisOptions {
            fov_range_deg: self.fov_deg,
            false_match_threshold: self.false_match_threshold,
            ..LisOptions::default()
        };
        py.detach(|| identify_lost_in_space(camera, cat, &db, &inputs, opts, &lis_opts))
            .map_err(identify_error)
    }

    /// The database file given, or one built in memory for the field-of-view range given.
    fn database(&self, py: Python<'_>, cat: &dyn Catalog) -> PyResult<Database> {
        if let Some(p) = &self.lis_db {
            return Database::open(p).map_err(|e| raise("InputError", e.to_string()));
        }
        let Some((lo, hi)) = self.fov_deg else {
            return Err(raise(
                "ConfigError",
                "lost in space (no attitude) needs a pattern database: lis_db=PATH \
                 (built by `navcal lis-db build`), or fov_deg=(MIN, MAX) to build \
                 one in memory"
                    .into(),
            ));
        };
        let params = BuildParams {
            fov_min_deg: lo,
            fov_max_deg: hi,
            mag_limit: self.mag_limit,
            epoch_jyear: self.epoch,
            ..BuildParams::default()
        };
        py.detach(|| build_database(cat, &params))
            .map_err(|e| raise("ConfigError", e.to_string()))
    }
}

/// The batch's results into `info`: counts, zero point and the common correction.
fn batch_info(
    py: Python<'_>,
    info: &Bound<'_, PyDict>,
    id: &Identification,
    detections: usize,
) -> PyResult<()> {
    info.set_item("mode", id.mode.name())?;
    info.set_item("identified_images", id.identified_images())?;
    info.set_item("images", id.images.len())?;
    info.set_item("detections", detections)?;
    info.set_item("zero_point", id.zero_point)?;
    info.set_item("rejected_by_magnitude", id.rejected_by_magnitude)?;
    match &id.common {
        Some(c) => {
            let common = PyDict::new(py);
            let v = c.rotation_vector() / ARCSEC;
            common.set_item("rotation_vector_arcsec", vec![v.x, v.y, v.z])?;
            common.set_item("images_agreeing", c.images_agreeing)?;
            common.set_item("images_solved", c.images_solved)?;
            common.set_item("mounting_deg", c.mounting.map(|m| m.degrees().to_vec()))?;
            info.set_item("common", common)?;
        }
        None => info.set_item("common", py.None())?,
    }
    Ok(())
}
