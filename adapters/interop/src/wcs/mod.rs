//! FITS World Coordinate System headers with the gnomonic projection and SIP distortion
//! (`RA---TAN-SIP`, Calabretta & Greisen 2002; Shupe et al. 2005), the form astrometry.net
//! solves and astropy, ds9 and plate solvers read: one image's pixel → sky map.
//!
//! Pixels: FITS numbers pixel centres from 1, navcal from 0 (docs/spec.md §2), so a navcal
//! pixel `(s, l)` is the FITS pixel `(s + 1, l + 1)`; NAXIS1 runs along s, as navcal's own
//! FITS images do. With `u = p1 − CRPIX1`, `v = p2 − CRPIX2`, SIP gives
//! `U = u + Σ A_p_q u^p v^q`, `V = v + Σ B_p_q u^p v^q`, the CD matrix the intermediate world
//! coordinates `(ξ, η) = CD (U, V)` (degrees, ξ towards east, η north, LONPOLE = 180°), and
//! the line of sight is `c + ξ e + η n` (radians) about the reference direction `c` of
//! CRVAL, with `e`, `n` its east and north unit vectors. The inverse polynomials AP, BP map
//! `(U, V)` back to `(u, v)`. Fitting a navcal calibration to this form is [`fit`].

pub mod fit;
pub mod import;

use std::path::Path;

use nalgebra::{Matrix2, Vector3};
use navcal_models::frames::{ra_dec, star_vector};

use crate::error::InteropError;
use crate::fits::{self, card, Header, Value};

/// A SIP polynomial: coefficients of `u^p v^q`, `p + q ≤ order`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sip {
    pub order: u32,
    pub terms: Vec<((u32, u32), f64)>,
}

impl Sip {
    pub fn eval(&self, u: f64, v: f64) -> f64 {
        self.terms
            .iter()
            .map(|&((p, q), c)| c * u.powi(p as i32) * v.powi(q as i32))
            .sum()
    }
}

/// Exponents `(p, q)` with `lo ≤ p + q ≤ hi`, by total degree, then decreasing `p`.
pub fn exponents(lo: u32, hi: u32) -> Vec<(u32, u32)> {
    (lo..=hi)
        .flat_map(|n| (0..=n).rev().map(move |p| (p, n - p)))
        .collect()
}

/// A TAN or TAN-SIP world coordinate system of one image.
#[derive(Clone, Debug, PartialEq)]
pub struct TanSip {
    /// Image size, when the header says it (IMAGEW/IMAGEH or NAXIS1/NAXIS2).
    pub size: Option<(u32, u32)>,
    /// CRPIX1, CRPIX2: FITS (1-based) pixel of the reference point.
    pub crpix: [f64; 2],
    /// CRVAL1, CRVAL2: right ascension and declination of the reference point, degrees.
    pub crval_deg: [f64; 2],
    /// CD matrix, degrees per pixel.
    pub cd: Matrix2<f64>,
    /// A, B (absent: a plain TAN projection).
    pub sip: Option<[Sip; 2]>,
    /// AP, BP.
    pub inverse: Option<[Sip; 2]>,
}

impl TanSip {
    /// Reference direction and its east and north unit vectors.
    pub fn frame(&self) -> [Vector3<f64>; 3] {
        let (a0, d0) = (
            self.crval_deg[0].to_radians(),
            self.crval_deg[1].to_radians(),
        );
        let c = star_vector(a0, d0);
        let e = Vector3::new(-a0.sin(), a0.cos(), 0.0);
        let n = Vector3::new(-d0.sin() * a0.cos(), -d0.sin() * a0.sin(), d0.cos());
        [c, e, n]
    }

    /// `(u, v)` of navcal pixel `(s, l)`.
    pub fn offsets(&self, s: f64, l: f64) -> (f64, f64) {
        (s + 1.0 - self.crpix[0], l + 1.0 - self.crpix[1])
    }

    /// `(U, V)`: the offsets after the forward SIP polynomials.
    pub fn focal(&self, u: f64, v: f64) -> (f64, f64) {
        match &self.sip {
            Some([a, b]) => (u + a.eval(u, v), v + b.eval(u, v)),
            None => (u, v),
        }
    }

    /// Unit line of sight (inertial) of navcal pixel `(s, l)`.
    pub fn pixel_to_world(&self, s: f64, l: f64) -> Vector3<f64> {
        let (u, v) = self.offsets(s, l);
        let (uu, vv) = self.focal(u, v);
        let xi = (self.cd * nalgebra::Vector2::new(uu, vv)).map(f64::to_radians);
        let [c, e, n] = self.frame();
        (c + xi.x * e + xi.y * n).normalize()
    }

    /// The header cards of this WCS (without SIMPLE/END), `comments` appended as COMMENT cards.
    pub fn cards(&self, comments: &[String]) -> Vec<String> {
        let sip = if self.sip.is_some() { "-SIP" } else { "" };
        let mut c = vec![
            card("WCSAXES", &Value::Int(2), "two image axes"),
            card(
                "CTYPE1",
                &Value::Text(format!("RA---TAN{sip}")),
                "gnomonic projection + SIP",
            ),
            card(
                "CTYPE2",
                &Value::Text(format!("DEC--TAN{sip}")),
                "gnomonic projection + SIP",
            ),
            card("CUNIT1", &Value::Text("deg".into()), ""),
            card("CUNIT2", &Value::Text("deg".into()), ""),
            card("RADESYS", &Value::Text("ICRS".into()), ""),
            card(
                "LONPOLE",
                &Value::Float(180.0),
                "native longitude of the pole",
            ),
            card(
                "CRVAL1",
                &Value::Float(self.crval_deg[0]),
                "RA of the reference point, deg",
            ),
            card(
                "CRVAL2",
                &Value::Float(self.crval_deg[1]),
                "Dec of the reference point, deg",
            ),
            card(
                "CRPIX1",
                &Value::Float(self.crpix[0]),
                "1-based: navcal s + 1",
            ),
            card(
                "CRPIX2",
                &Value::Float(self.crpix[1]),
                "1-based: navcal l + 1",
            ),
            card("CD1_1", &Value::Float(self.cd[(0, 0)]), "deg/px"),
            card("CD1_2", &Value::Float(self.cd[(0, 1)]), "deg/px"),
            card("CD2_1", &Value::Float(self.cd[(1, 0)]), "deg/px"),
            card("CD2_2", &Value::Float(self.cd[(1, 1)]), "deg/px"),
        ];
        if let Some((w, h)) = self.size {
            c.push(card("IMAGEW", &Value::Int(w as i64), "image width, px"));
            c.push(card("IMAGEH", &Value::Int(h as i64), "image height, px"));
        }
        let mut poly = |prefix: &str, p: &Sip| {
            c.push(card(
                &format!("{prefix}_ORDER"),
                &Value::Int(p.order as i64),
                "polynomial order",
            ));
            for &((i, j), v) in &p.terms {
                c.push(card(&format!("{prefix}_{i}_{j}"), &Value::Float(v), ""));
            }
        };
        if let Some([a, b]) = &self.sip {
            poly("A", a);
            poly("B", b);
        }
        if let Some([a, b]) = &self.inverse {
            poly("AP", a);
            poly("BP", b);
        }
        for m in comments {
            c.push(format!("{:<80.80}", format!("COMMENT {m}")));
        }
        c
    }

    /// Writes a data-less FITS file holding this WCS, atomically.
    pub fn write(&self, path: &Path, comments: &[String]) -> Result<(), InteropError> {
        let mut cards = vec![
            card("SIMPLE", &Value::Bool(true), "conforms to FITS"),
            card("BITPIX", &Value::Int(8), ""),
            card("NAXIS", &Value::Int(0), "a WCS header without data"),
        ];
        cards.extend(self.cards(comments));
        navcal_io::atomic::write_atomic(path, fits::header_bytes(&cards)).map_err(|source| {
            InteropError::Write {
                path: path.to_path_buf(),
                source,
            }
        })
    }

    /// Reads the WCS of the first HDU of a FITS file that has one (`CTYPE1`).
    pub fn read(path: &Path) -> Result<Self, InteropError> {
        let bytes = std::fs::read(path)
            .map_err(|e| InteropError::input(path, format!("cannot read: {e}")))?;
        let hdus = fits::read_hdus(&bytes, path)?;
        let hdu = hdus
            .iter()
            .find(|h| h.header.has("CTYPE1"))
            .ok_or_else(|| InteropError::missing(path, "CTYPE1", "a world coordinate system"))?;
        Self::from_header(&hdu.header, path)
    }

    /// The WCS a header describes; a projection other than TAN, a LONPOLE other than 180°,
    /// a frame other than ICRS/FK5 are refused by name.
    pub fn from_header(h: &Header, path: &Path) -> Result<Self, InteropError> {
        let ct1 = h.string("CTYPE1").unwrap_or_default();
        let ct2 = h
            .string("CTYPE2")
            .ok_or_else(|| InteropError::missing(path, "CTYPE2", "the projection"))?;
        let sip = match (ct1.as_str(), ct2.as_str()) {
            ("RA---TAN", "DEC--TAN") => false,
            ("RA---TAN-SIP", "DEC--TAN-SIP") => true,
            _ => {
                return Err(InteropError::input(
                    path,
                    format!("CTYPE1/CTYPE2 = '{ct1}'/'{ct2}': navcal reads RA---TAN and RA---TAN-SIP (gnomonic) only"),
                ))
            }
        };
        if let Some(lp) = h.float(path, "LONPOLE")? {
            if (lp - 180.0).abs() > 1e-9 {
                return Err(InteropError::input(
                    path,
                    format!("LONPOLE = {lp}: navcal reads the default 180 only"),
                ));
            }
        }
        if let Some(sys) = h.string("RADESYS") {
            if !matches!(sys.as_str(), "ICRS" | "FK5") {
                return Err(InteropError::input(
                    path,
                    format!("RADESYS = '{sys}': navcal reads ICRS or FK5 (J2000) only"),
                ));
            }
        }
        let need = |k: &str, what: &str| h.require(path, k, what);
        let crpix = [
            need("CRPIX1", "the reference pixel")?,
            need("CRPIX2", "the reference pixel")?,
        ];
        let crval_deg = [
            need("CRVAL1", "the reference direction")?,
            need("CRVAL2", "the reference direction")?,
        ];
        let cd = read_cd(h, path)?;
        if cd.determinant().abs() <= 0.0 {
            return Err(InteropError::input(path, "the CD matrix is singular"));
        }
        let read_poly = |prefix: &str, lo: u32| -> Result<Option<Sip>, InteropError> {
            let key = format!("{prefix}_ORDER");
            let Some(order) = h.float(path, &key)? else {
                return Ok(None);
            };
            if !(order.fract() == 0.0 && (0.0..=9.0).contains(&order)) {
                return Err(InteropError::input(
                    path,
                    format!("{key} = {order}: must be an integer 0..9"),
                ));
            }
            let order = order as u32;
            let mut terms = Vec::new();
            for (p, q) in exponents(lo, order) {
                if let Some(v) = h.float(path, &format!("{prefix}_{p}_{q}"))? {
                    terms.push(((p, q), v));
                }
            }
            Ok(Some(Sip { order, terms }))
        };
        let sip = if sip {
            let a = read_poly("A", 0)?.ok_or_else(|| {
                InteropError::missing(path, "A_ORDER", "the SIP distortion CTYPE1 announces")
            })?;
            let b = read_poly("B", 0)?.ok_or_else(|| {
                InteropError::missing(path, "B_ORDER", "the SIP distortion CTYPE2 announces")
            })?;
            Some([a, b])
        } else {
            None
        };
        let inverse = match (read_poly("AP", 0)?, read_poly("BP", 0)?) {
            (Some(a), Some(b)) => Some([a, b]),
            _ => None,
        };
        let size = match (h.float(path, "IMAGEW")?, h.float(path, "IMAGEH")?) {
            (Some(w), Some(hh)) => Some((w as u32, hh as u32)),
            _ => match (h.float(path, "NAXIS1")?, h.float(path, "NAXIS2")?) {
                (Some(w), Some(hh)) if h.string("NAXIS").as_deref() == Some("2") => {
                    Some((w as u32, hh as u32))
                }
                _ => None,
            },
        };
        Ok(Self {
            size,
            crpix,
            crval_deg,
            cd,
            sip,
            inverse,
        })
    }
}

/// CD from `CDi_j`, else `PCi_j` × `CDELTi`, else `CDELTi` alone.
fn read_cd(h: &Header, path: &Path) -> Result<Matrix2<f64>, InteropError> {
    let keys = ["1_1", "1_2", "2_1", "2_2"];
    if keys.iter().any(|k| h.has(&format!("CD{k}"))) {
        let v: Vec<f64> = keys
            .iter()
            .map(|k| Ok(h.float(path, &format!("CD{k}"))?.unwrap_or(0.0)))
            .collect::<Result<_, InteropError>>()?;
        return Ok(Matrix2::new(v[0], v[1], v[2], v[3]));
    }
    let cdelt1 = h.float(path, "CDELT1")?;
    let cdelt2 = h.float(path, "CDELT2")?;
    let (Some(c1), Some(c2)) = (cdelt1, cdelt2) else {
        return Err(InteropError::missing(
            path,
            "CD1_1",
            "the pixel scale and rotation (CDi_j, or PCi_j with CDELTi)",
        ));
    };
    let pc = |k: &str, d: f64| -> Result<f64, InteropError> {
        Ok(h.float(path, &format!("PC{k}"))?.unwrap_or(d))
    };
    Ok(Matrix2::new(
        c1 * pc("1_1", 1.0)?,
        c1 * pc("1_2", 0.0)?,
        c2 * pc("2_1", 0.0)?,
        c2 * pc("2_2", 1.0)?,
    ))
}

/// `(ξ, η)` in degrees of direction `w` about the WCS's reference direction; `None` behind it.
pub fn gnomonic(frame: &[Vector3<f64>; 3], w: &Vector3<f64>) -> Option<(f64, f64)> {
    let [c, e, n] = frame;
    let z = w.dot(c);
    (z > 1e-9).then(|| ((w.dot(e) / z).to_degrees(), (w.dot(n) / z).to_degrees()))
}

/// CRVAL (degrees) of a direction.
pub fn crval_of(c: &Vector3<f64>) -> [f64; 2] {
    let (ra, dec) = ra_dec(c);
    [ra.to_degrees(), dec.to_degrees()]
}

/// The attitude of the camera frame a WCS implies for a `width × height` detector, taken as
/// the body frame (mounting zero): +z the line of sight of the detector centre, +x opposite
/// to the direction of increasing s there (navcal's image is inverted, docs/spec.md §2), +y
/// completing the right-handed frame. The same definition for every image of a camera, so
/// a constant mounting relates it to an ADCS frame.
pub fn camera_attitude(wcs: &TanSip, width: u32, height: u32) -> navcal_models::frames::Attitude {
    let (sc, lc) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let z = wcs.pixel_to_world(sc, lc);
    let ds = wcs.pixel_to_world(sc + 1.0, lc) - z;
    let x = -(ds - ds.dot(&z) * z).normalize();
    let y = z.cross(&x);
    let a = nalgebra::Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    navcal_models::frames::Attitude::from_matrix(&a)
}
