//! The readout orientation of docs/spec.md §8.3 applied to an image: a camera that reads out
//! mirrored or transposed stores a raster whose (column, row) are not (s, l). Applied when
//! an image is read, so everything downstream sees detector coordinates.
//!
//! Order: transpose first (stored column ↔ row), then flip s (s → W − 1 − s), then flip l
//! (l → H − 1 − l), W and H being the sizes after the transpose.

use crate::raster::Image;
use navcal_io::camera_file::Readout;

/// `stored` in detector coordinates.
pub fn apply(readout: Readout, stored: Image) -> Image {
    if readout == Readout::default() {
        return stored;
    }
    let (sw, sh) = (stored.width(), stored.height());
    let (w, h) = if readout.transpose {
        (sh, sw)
    } else {
        (sw, sh)
    };
    let src = stored.pixels();
    let mut out = Vec::with_capacity(w * h);
    for l in 0..h {
        let l0 = if readout.flip_l { h - 1 - l } else { l };
        for s in 0..w {
            let s0 = if readout.flip_s { w - 1 - s } else { s };
            // (s0, l0) in the transposed frame; back to the stored raster.
            let (c, r) = if readout.transpose {
                (l0, s0)
            } else {
                (s0, l0)
            };
            out.push(src[r * sw + c]);
        }
    }
    Image::new(w, h, out).expect("same pixel count")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img() -> Image {
        // 3 columns x 2 rows: value = 10 l + s.
        Image::new(3, 2, vec![0., 1., 2., 10., 11., 12.]).unwrap()
    }

    fn r(flip_s: bool, flip_l: bool, transpose: bool) -> Readout {
        Readout {
            flip_s,
            flip_l,
            transpose,
        }
    }

    #[test]
    fn identity_flips_and_transpose() {
        assert_eq!(apply(r(false, false, false), img()), img());
        let fs = apply(r(true, false, false), img());
        assert_eq!(fs.pixels(), &[2., 1., 0., 12., 11., 10.]);
        let fl = apply(r(false, true, false), img());
        assert_eq!(fl.pixels(), &[10., 11., 12., 0., 1., 2.]);
        let t = apply(r(false, false, true), img());
        assert_eq!((t.width(), t.height()), (2, 3));
        // Detector (s, l) = stored (l, s).
        assert_eq!(t.get(1, 2), Some(12.0));
        assert_eq!(t.get(0, 1), Some(1.0));
        let all = apply(r(true, true, true), img());
        // Transposed then both flips: stored (c, r) = (H−1−l, W−1−s) with W = 2, H = 3.
        assert_eq!(all.get(0, 0), Some(12.0));
        assert_eq!(all.get(1, 2), Some(0.0));
    }

    #[test]
    fn flips_are_involutions() {
        for (a, b) in [(true, false), (false, true), (true, true)] {
            let once = apply(r(a, b, false), img());
            assert_eq!(apply(r(a, b, false), once), img());
        }
    }
}
