//! The in-memory image every other module of this crate agrees on (docs/spec.md §14.1): a
//! row-major grid of `f32` values in detector units (ADU after BZERO/BSCALE), column index
//! `s`, row index `l`, pixel centres at integer coordinates, so pixel (s, l) covers
//! [s − ½, s + ½] × [l − ½, l + ½] as the observation files and camera models assume.
//!
//! `f32` because every supported file type (at most 16-bit integers, or `float` FITS) fits
//! it exactly except 32-bit integers and doubles, where 24 bits of mantissa are far below any
//! detector's noise; it halves the memory and bandwidth of the extraction's passes.

/// Errors of building an image from raw parts.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    #[error("image of {width} x {height} pixels needs {expected} values, got {got}")]
    WrongSize {
        width: usize,
        height: usize,
        expected: usize,
        got: usize,
    },
    #[error("an image must have at least one pixel, got {width} x {height}")]
    Empty { width: usize, height: usize },
}

/// A greyscale image: `width` columns (s) by `height` rows (l), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    width: usize,
    height: usize,
    pixels: Vec<f32>,
}

impl Image {
    /// An image from its row-major pixels (row l = 0 first).
    pub fn new(width: usize, height: usize, pixels: Vec<f32>) -> Result<Self, RasterError> {
        if width == 0 || height == 0 {
            return Err(RasterError::Empty { width, height });
        }
        let expected = width
            .checked_mul(height)
            .ok_or(RasterError::Empty { width, height })?;
        if pixels.len() != expected {
            return Err(RasterError::WrongSize {
                width,
                height,
                expected,
                got: pixels.len(),
            });
        }
        Ok(Self {
            width,
            height,
            pixels,
        })
    }

    /// An image of one constant value.
    pub fn filled(width: usize, height: usize, value: f32) -> Result<Self, RasterError> {
        Self::new(width, height, vec![value; width.saturating_mul(height)])
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// All pixels, row-major.
    pub fn pixels(&self) -> &[f32] {
        &self.pixels
    }

    pub fn pixels_mut(&mut self) -> &mut [f32] {
        &mut self.pixels
    }

    /// Row `l` (its `width` pixels, s = 0 first).
    pub fn row(&self, l: usize) -> &[f32] {
        &self.pixels[l * self.width..(l + 1) * self.width]
    }

    /// The value at column `s`, row `l`; `None` off the image.
    pub fn get(&self, s: usize, l: usize) -> Option<f32> {
        (s < self.width && l < self.height).then(|| self.pixels[l * self.width + s])
    }

    /// Set the value at column `s`, row `l`.
    ///
    /// # Panics
    /// Off the image (a programming error, not an input error).
    pub fn set(&mut self, s: usize, l: usize, v: f32) {
        assert!(
            s < self.width && l < self.height,
            "pixel ({s}, {l}) off the image"
        );
        self.pixels[l * self.width + s] = v;
    }

    pub fn into_pixels(self) -> Vec<f32> {
        self.pixels
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indexing_is_column_s_row_l() {
        let img = Image::new(3, 2, vec![0., 1., 2., 10., 11., 12.]).unwrap();
        assert_eq!(img.get(2, 0), Some(2.0));
        assert_eq!(img.get(0, 1), Some(10.0));
        assert_eq!(img.get(3, 0), None);
        assert_eq!(img.row(1), &[10., 11., 12.]);
    }

    #[test]
    fn wrong_size_is_an_error() {
        let e = Image::new(3, 2, vec![0.0; 5]).unwrap_err();
        assert!(e.to_string().contains("needs 6 values, got 5"), "{e}");
        assert!(Image::new(0, 2, vec![]).is_err());
    }
}
