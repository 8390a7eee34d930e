//! `navcal.extract`: images (paths, directories or 2-D numpy arrays) to the stars
//! columns of `navcal extract`'s file, through `navcal_images::extract`.

use std::path::PathBuf;

use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use navcal_images::batch::list_images as list_image_files;
use navcal_images::extract::{extract, ExtractRequest, Star};
use navcal_images::formats::{read_image_for, read_raw, readout, ImageErrorKind, ImageFileError};
use navcal_images::Image;
use navcal_io::camera_file::CameraFile;

use super::SkippedImage;
use crate::errors::raise;
use crate::read_camera;

/// The image files of paths and directories (a directory's image files in name order), as
/// `navcal extract` lists its arguments.
#[pyfunction]
pub(crate) fn list_images(inputs: Vec<PathBuf>) -> PyResult<Vec<PathBuf>> {
    list_image_files(&inputs).map_err(|e| raise("InputError", e.to_string()))
}

/// A 2-D numpy array as an image: the raster as a file stores it (first index = row),
/// values converted to `f32` as the file readers convert samples.
fn array_image(a: &Bound<'_, PyAny>, name: &str) -> PyResult<Image> {
    fn pixels<T: numpy::Element + Copy>(
        a: &Bound<'_, PyAny>,
        f: impl Fn(T) -> f32,
    ) -> Option<(usize, usize, Vec<f32>)> {
        let a: PyReadonlyArray2<'_, T> = a.extract().ok()?;
        let v = a.as_array();
        let (h, w) = (v.nrows(), v.ncols());
        Some((w, h, v.iter().map(|&x| f(x)).collect()))
    }
    let got = pixels::<u8>(a, f32::from)
        .or_else(|| pixels::<u16>(a, f32::from))
        .or_else(|| pixels::<f32>(a, |x| x))
        .or_else(|| pixels::<f64>(a, |x| x as f32));
    let Some((w, h, px)) = got else {
        let what = match a.extract::<Bound<'_, numpy::PyUntypedArray>>() {
            Ok(u) => format!(
                "a {}-dimensional array of dtype {}",
                u.ndim(),
                u.dtype().str().map_or("?".into(), |s| s.to_string())
            ),
            Err(_) => format!("a {}", a.get_type().name()?),
        };
        return Err(raise(
            "InputError",
            format!(
                "{name}: {what}: an image is a path or a 2-D numpy array of uint8, uint16, \
                 float32 or float64"
            ),
        ));
    };
    Image::new(w, h, px).map_err(|e| raise("InputError", format!("{name}: {e}")))
}

/// One image of the batch, read as `navcal extract` reads a file: the camera's readout
/// orientation applied and its detector size checked (without a camera: as stored).
fn read_one(item: &Bound<'_, PyAny>, k: usize, camera: Option<&CameraFile>) -> PyResult<Image> {
    if let Ok(path) = item.extract::<PathBuf>() {
        let read = match camera {
            Some(c) => read_image_for(
                &path,
                c.readout,
                c.detector.width as usize,
                c.detector.height as usize,
            ),
            None => read_raw(&path),
        };
        return read.map_err(|e| raise("InputError", e.to_string()));
    }
    let name = format!("<array {k}>");
    let img = array_image(item, &name)?;
    let Some(c) = camera else { return Ok(img) };
    let img = readout::apply(c.readout, img);
    let (w, h) = (c.detector.width as usize, c.detector.height as usize);
    if img.width() != w || img.height() != h {
        return Err(raise(
            "InputError",
            ImageFileError::new(
                &name,
                ImageErrorKind::WrongSize(format!(
                    "{} x {} pixels (after the readout orientation), the camera's detector is {w} x {h}",
                    img.width(),
                    img.height()
                )),
            )
            .to_string(),
        ));
    }
    Ok(img)
}

/// Extracts the stars of `images` (paths or 2-D arrays, numbered from 0 in this order, as
/// `navcal extract` numbers its files), returning the stars file's columns
/// (docs/spec.md §14.3) and the skipped images `(image, name, reason)`. A bad image raises
/// unless `skip_bad_images`, when it is skipped as the CLI skips it; with every image bad
/// the CLI's error is raised.
#[pyfunction]
#[pyo3(signature = (images, *, names, camera_path=None, camera_json=None, options,
    skip_bad_images=false))]
pub(crate) fn extract_images<'py>(
    py: Python<'py>,
    images: Vec<Bound<'py, PyAny>>,
    names: Vec<String>,
    camera_path: Option<PathBuf>,
    camera_json: Option<String>,
    options: &str,
    skip_bad_images: bool,
) -> PyResult<(Bound<'py, PyDict>, Vec<SkippedImage>)> {
    let opts = ExtractRequest::from_json(options)
        .map_err(|e| raise("ConfigError", e))?
        .options();
    // The CLI's flag names, underscored as the Python arguments are.
    opts.validate()
        .map_err(|e| raise("ConfigError", e.to_string().replace('-', "_")))?;
    let camera = match (&camera_path, &camera_json) {
        (None, None) => None,
        _ => Some(read_camera(camera_path, camera_json.as_deref())?),
    };
    let mut rows: Vec<(u64, usize, Star)> = Vec::new();
    let mut skipped = Vec::new();
    for (k, item) in images.iter().enumerate() {
        let img = read_one(item, k, camera.as_ref());
        let found = img.and_then(|img| {
            py.detach(|| extract(&img, &opts))
                .map_err(|e| raise("InputError", format!("{}: {e}", names[k])))
        });
        match found {
            Ok(ex) => rows.extend(ex.stars.into_iter().map(|s| (k as u64, k, s))),
            Err(e) if skip_bad_images => {
                skipped.push((k, names[k].clone(), e.value(py).to_string()))
            }
            Err(e) => return Err(e),
        }
    }
    if skipped.len() == images.len() && !images.is_empty() {
        return Err(raise(
            "InputError",
            format!(
                "no image could be read ({} given, all skipped)",
                images.len()
            ),
        ));
    }
    let out = PyDict::new(py);
    let f = |g: fn(&Star) -> f64| rows.iter().map(|(_, _, s)| g(s)).collect::<Vec<f64>>();
    out.set_item(
        "image",
        rows.iter()
            .map(|r| r.0)
            .collect::<Vec<u64>>()
            .into_pyarray(py),
    )?;
    out.set_item(
        "file",
        PyList::new(py, rows.iter().map(|r| names[r.1].as_str()))?,
    )?;
    out.set_item("s", f(|s| s.s).into_pyarray(py))?;
    out.set_item("l", f(|s| s.l).into_pyarray(py))?;
    out.set_item("sigma_s", f(|s| s.sigma_s).into_pyarray(py))?;
    out.set_item("sigma_l", f(|s| s.sigma_l).into_pyarray(py))?;
    out.set_item("flux", f(|s| s.flux).into_pyarray(py))?;
    out.set_item("snr", f(|s| s.snr).into_pyarray(py))?;
    out.set_item("fwhm_px", f(|s| s.fwhm_px).into_pyarray(py))?;
    out.set_item("peak", f(|s| s.peak).into_pyarray(py))?;
    out.set_item(
        "npix",
        rows.iter()
            .map(|r| r.2.npix)
            .collect::<Vec<u64>>()
            .into_pyarray(py),
    )?;
    out.set_item(
        "flags",
        PyList::new(py, rows.iter().map(|r| r.2.flags.to_string()))?,
    )?;
    Ok((out, skipped))
}
