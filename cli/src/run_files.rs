//! What the commands' file lists share. Each command lists, beside its arguments, which
//! flags name a file it reads and which a file it writes (its `run_files`, `…_files`), and
//! hands them to `navcal_io::run_files` first, before any file is read or written, so that
//! no output overwrites an input of the same run, nor another output (docs/spec.md §10); the
//! rule itself lives in navcal-io.

use std::path::{Path, PathBuf};

/// A `--catalog` that names a file (not `synthetic…`).
pub(crate) fn catalog_file(spec: &str) -> Option<&Path> {
    let p = Path::new(spec);
    p.is_file().then_some(p)
}

/// The image files of IMAGE_OR_DIR arguments as the batch will read them (a directory that
/// cannot be listed is left to the batch to report).
pub(crate) fn images(inputs: &[PathBuf]) -> Vec<PathBuf> {
    navcal_images::batch::list_images(inputs).unwrap_or_else(|_| inputs.to_vec())
}
