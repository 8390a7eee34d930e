//! Joining a batch's stars file and attitude file into its images (docs/spec.md §14.4): by
//! the `file` column's base name when both files name their images, else by the `image`
//! number; every mismatch is an error naming both files.

use std::collections::HashMap;
use std::path::Path;

use navcal_io::{FileError, FileErrorKind};

use super::attitude_input::AttitudeRow;
use super::stars_input::StarsFile;
use super::{Detection, ImageInput};

/// The images of a batch from its stars file and its attitude file: in attitude-file order,
/// each with its detections. When the attitude file names its images (a non-empty `file`
/// column), rows and images are paired by the file's base name, so images extracted in
/// another order still get their own attitude: an image of the stars file that no row names,
/// is an error naming both (a row naming no image of the stars file is an image without
/// detections, kept as such). Without names they
/// are paired by the `image` number, and a detection of an image without an attitude is an
/// error at its line of the stars file.
pub fn join_inputs(
    stars: &StarsFile,
    stars_path: &Path,
    attitudes: &[AttitudeRow],
) -> Result<Vec<ImageInput>, FileError> {
    join_inputs_named(stars, stars_path, attitudes, Path::new("the attitude file"))
}

/// [`join_inputs`], with the attitude file's path for its errors.
pub fn join_inputs_named(
    stars: &StarsFile,
    stars_path: &Path,
    attitudes: &[AttitudeRow],
    attitude_path: &Path,
) -> Result<Vec<ImageInput>, FileError> {
    // Names pair only when both files give them (a stars file written by hand may not).
    let by_name = !attitudes.is_empty()
        && attitudes.iter().all(|a| !a.file.is_empty())
        && stars.files.iter().all(|(_, f)| !f.is_empty());
    // The stars file's image number → the attitude row it is paired with.
    let index: HashMap<u64, usize> = if by_name {
        pair_by_file(stars, stars_path, attitudes, attitude_path)?
    } else {
        attitudes
            .iter()
            .enumerate()
            .map(|(k, a)| (a.image, k))
            .collect()
    };
    let mut images: Vec<ImageInput> = attitudes
        .iter()
        .map(|a| ImageInput {
            image: a.image,
            file: a.file.clone(),
            q: a.q,
            detections: Vec::new(),
        })
        .collect();
    for (d, line) in stars.detections.iter().zip(&stars.lines) {
        let Some(&k) = index.get(&d.image) else {
            return Err(FileError::new(
                stars_path,
                FileErrorKind::Invalid(format!(
                    "image {} has detections but no row in the attitude file",
                    d.image
                )),
            )
            .at_line(*line));
        };
        // The written image number is the attitude file's (the telemetry's numbering).
        let image = images[k].image;
        images[k].detections.push(Detection { image, ..*d });
    }
    for img in &mut images {
        if img.file.is_empty() {
            if let Some((_, f)) = stars.files.iter().find(|(i, _)| *i == img.image) {
                img.file = f.clone();
            }
        }
    }
    Ok(images)
}

/// A file's base name (the last path component), as the pairing compares them.
fn base_name(file: &str) -> &str {
    file.rsplit(['/', '\\']).next().unwrap_or(file)
}

/// Pairs each image of the stars file with the attitude row that names its file. An
/// attitude row naming no image of the stars file is an image in which the extraction found
/// no star (the stars file lists only images with detections), so it is kept without
/// detections, as when pairing by number.
fn pair_by_file(
    stars: &StarsFile,
    stars_path: &Path,
    attitudes: &[AttitudeRow],
    attitude_path: &Path,
) -> Result<HashMap<u64, usize>, FileError> {
    let invalid = |path: &Path, line: u64, message: String| {
        FileError::new(path, FileErrorKind::Invalid(message)).at_line(line)
    };
    let mut rows: HashMap<&str, usize> = HashMap::new();
    for (k, a) in attitudes.iter().enumerate() {
        if let Some(first) = rows.insert(base_name(&a.file), k) {
            return Err(invalid(
                attitude_path,
                a.line,
                format!(
                    "`{}` has a second attitude row (the first is on line {})",
                    base_name(&a.file),
                    attitudes[first].line
                ),
            ));
        }
    }
    let first_line = |image: u64| {
        stars
            .detections
            .iter()
            .zip(&stars.lines)
            .find(|(d, _)| d.image == image)
            .map_or(1, |(_, l)| *l)
    };
    let mut index = HashMap::new();
    let mut used = vec![false; attitudes.len()];
    for (image, file) in &stars.files {
        let name = base_name(file);
        let Some(&k) = rows.get(name) else {
            return Err(invalid(
                stars_path,
                first_line(*image),
                format!(
                    "image {image} `{file}` has no row in {} (its rows name their images in \
                     the `file` column, {}, and none is `{name}`)",
                    attitude_path.display(),
                    shortened(
                        &attitudes
                            .iter()
                            .map(|a| base_name(&a.file))
                            .collect::<Vec<_>>(),
                        4
                    )
                ),
            ));
        };
        if used[k] {
            return Err(invalid(
                stars_path,
                first_line(*image),
                format!(
                    "image {image} `{file}`: another image of this file has the same name \
                     `{name}`, so the attitude row on line {} of {} cannot tell them apart",
                    attitudes[k].line,
                    attitude_path.display()
                ),
            ));
        }
        used[k] = true;
        index.insert(*image, k);
    }
    Ok(index)
}

/// `a, b, c` and `… and N more` past `max` names.
fn shortened(names: &[&str], max: usize) -> String {
    let mut out = names
        .iter()
        .take(max)
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > max {
        out.push_str(&format!(" and {} more", names.len() - max));
    }
    out
}
