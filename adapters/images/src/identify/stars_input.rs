//! The stars file as identification sees it (docs/spec.md §14.3, §14.4): the extraction's
//! `STARS.csv`, read by the extraction's own reader
//! ([`crate::extract::read_stars_with_lines`]: one format, one reader, errors naming
//! file:line:column), regrouped as detections with their file lines and image files.

use std::collections::HashSet;
use std::path::Path;

use navcal_io::error::extent_text;
use navcal_io::{FileError, FileErrorKind};
use navcal_models::frames::Detector;

use super::Detection;

/// A stars file: every detection in file order, with its image's file name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StarsFile {
    pub detections: Vec<Detection>,
    /// `(image, file)` in order of first appearance.
    pub files: Vec<(u64, String)>,
    /// File line of each detection (header is line 1).
    pub lines: Vec<u64>,
}

/// Reads a stars file.
impl StarsFile {
    /// Every detection on `detector` (its physical extent, docs/spec.md §2): the first that is
    /// not names its line of `path`. A centroid off the detector is a stars file of another
    /// camera, or the wrong `--camera`; identifying it would predict stars for a field it
    /// never saw.
    pub fn check_detector(&self, path: &Path, detector: &Detector) -> Result<(), FileError> {
        let ([s0, s1], [l0, l1]) = detector.extent();
        let off = |v: f64, lo: f64, hi: f64| !(v >= lo && v <= hi);
        for (d, &line) in self.detections.iter().zip(&self.lines) {
            let bad = if off(d.s, s0, s1) {
                Some(("s", d.s))
            } else if off(d.l, l0, l1) {
                Some(("l", d.l))
            } else {
                None
            };
            if let Some((col, v)) = bad {
                return Err(FileError::new(
                    path,
                    FileErrorKind::Invalid(format!(
                        "{col} = {v} is off the camera's {}: a stars file of another camera, or the wrong --camera",
                        extent_text(detector)
                    )),
                )
                .at_line(line));
            }
        }
        Ok(())
    }
}

pub fn read_stars(path: impl AsRef<Path>) -> Result<StarsFile, FileError> {
    let mut out = StarsFile::default();
    let mut seen = HashSet::new();
    for (line, row) in crate::extract::read_stars_with_lines(path)? {
        let st = &row.star;
        out.detections.push(Detection {
            image: row.image,
            s: st.s,
            l: st.l,
            sigma_s: st.sigma_s,
            sigma_l: st.sigma_l,
            flux: st.flux,
            snr: st.snr,
            flags: u32::from(st.flags.bits()),
        });
        out.lines.push(line);
        if seen.insert(row.image) {
            out.files.push((row.image, row.file));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("STARS.csv");
        std::fs::write(&p, text).unwrap();
        (dir, p)
    }

    #[test]
    fn reads_the_extraction_columns_with_lines_and_files() {
        let (_d, p) = write(
            "image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags\n\
             0,a.fits,10.5,20.25,0.1,0.2,1500,42,2.1,300,9,\n\
             \n\
             3,b.fits,1,2,0.3,0.3,10,5,2,3,4,edge\n\
             0,a.fits,11.5,21.25,0.1,0.2,1400,40,2.1,300,9,\n",
        );
        let f = read_stars(&p).unwrap();
        assert_eq!(f.detections.len(), 3);
        let d = f.detections[0];
        assert_eq!(
            (d.image, d.s, d.l, d.sigma_l, d.flux, d.snr),
            (0, 10.5, 20.25, 0.2, 1500.0, 42.0)
        );
        assert_eq!(
            f.detections[1].flags,
            u32::from(crate::extract::Flags::EDGE.bits())
        );
        assert_eq!(f.files, vec![(0, "a.fits".into()), (3, "b.fits".into())]);
        assert_eq!(f.lines, vec![2, 4, 5]);
    }

    #[test]
    fn bad_values_name_file_line_and_column() {
        let h = "image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags\n";
        let (_d, p) = write(&format!("{h}0,a,1,2,0.1,0.1,5,abc,2,3,4,\n"));
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains("STARS.csv:2:8 (column `snr`)"), "{e}");
        let (_d, p) = write("image,s,l,sigma_s,flux,snr\n0,1,2,0.1,5,7\n");
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains("STARS.csv:1") && e.contains("`sigma_l`"), "{e}");
        let (_d, p) = write("");
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
    }
}
