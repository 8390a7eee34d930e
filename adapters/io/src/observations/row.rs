//! One row of an observation file, field by field as written (any format), and its
//! conversion to an [`Observation`] with aberration applied when the row carries a velocity.

use nalgebra::Vector3;
use navcal_models::aberration::aberrate;
use navcal_models::frames::{star_vector, Attitude};
use navcal_models::Observation;

/// One row of an observation file, field by field as written (angles in degrees).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObsRow {
    pub image: u64,
    /// Reported attitude quaternion, scalar first, as written (not normalised).
    pub q: [f64; 4],
    pub s: f64,
    pub l: f64,
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// Spacecraft barycentric velocity, inertial, km/s.
    pub velocity_kms: Option<[f64; 3]>,
    /// Carried column `star_id`, when present and an unsigned integer.
    pub star_id: Option<u64>,
    /// Carried column `mag`, when present and a number.
    pub mag: Option<f64>,
    /// Carried columns `sigma_s, sigma_l`: the centroid's standard deviation per axis (px),
    /// when both are present and numbers (written by `navcal identify`, docs/spec.md §8.1).
    pub centroid_sigma_px: Option<[f64; 2]>,
    /// Column `t`: time of the image, s, when present and a number (docs/spec.md §8.1).
    pub t: Option<f64>,
    /// Column `temp_c`: temperature of the optics, °C, when present and a number.
    pub temp_c: Option<f64>,
}

impl ObsRow {
    /// Catalog direction corrected for aberration when the row carries a velocity (docs/spec.md §8).
    pub fn star_direction(&self) -> Vector3<f64> {
        let v = star_vector(self.ra_deg.to_radians(), self.dec_deg.to_radians());
        match self.velocity_kms {
            Some(vel) => aberrate(&v, &Vector3::from(vel)),
            None => v,
        }
    }

    /// The observation the reader delivers for this row at file line `line`.
    pub fn to_observation(&self, line: u64) -> Observation {
        Observation {
            image: self.image,
            attitude: Attitude::new(self.q),
            s: self.s,
            l: self.l,
            star: self.star_direction(),
            line,
            centroid_sigma_px: self.centroid_sigma_px,
            t: self.t,
            temp_c: self.temp_c,
        }
    }
}
