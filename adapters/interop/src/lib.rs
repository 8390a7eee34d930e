//! navcal-interop: navcal's calibrations in the formats other ecosystems consume, and what
//! other tools solved read back into navcal's own files (docs/interop.md).
//!
//! Export (docs/spec.md §9 `navcal export`): a SPICE frames kernel and instrument kernel
//! ([`spice`]), a FITS WCS TAN-SIP header for one image of known attitude ([`wcs`]), an
//! OpenCV camera matrix with (k1, k2, p1, p2, k3) ([`opencv`]). Each is fitted or converted
//! from navcal's models through their own line of sight (eq. 13 of the paper, docs/spec.md §2),
//! and each says how far it is from navcal's model in pixels; a format that cannot represent
//! the model to the tolerance is an error stating the residual, never a degraded file.
//!
//! Import (`navcal import`): astrometry.net `.corr` match lists and `.wcs` headers
//! ([`astrometry_net`], [`wcs`]), tetra3 / cedar-solve solutions ([`tetra3`]) as observation
//! rows, and SPICE FK/IK ([`spice`]) or a WCS as a starting calibration ([`imported`]).
//!
//! May depend on `navcal-io` (calibration JSON, observation rows, atomic writes) and
//! `navcal-models` (frames, camera models); never on the simulator or the lab.

pub mod astrometry_net;
pub mod error;
pub mod export;
pub mod fits;
pub mod import;
pub mod imported;
pub mod lsq;
pub mod opencv;
pub mod sample;
pub mod spice;
pub mod tetra3;
pub mod wcs;

pub use error::InteropError;
