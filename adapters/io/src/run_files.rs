//! No output overwrites an input of the same run (docs/spec.md §10): [`RunFiles`] collects a
//! command's input and output flags and [`RunFiles::check`] refuses, before anything is
//! read or written, an output that is the same file as an input or as another output (or
//! whose folder does not exist, so a long run does not fail only at its end).
//!
//! "The same file" is decided twice, so neither spelling nor links fool it: by the
//! canonical path (symbolic links, `..` and `./` resolved; for an output that does not exist
//! yet, its folder's canonical path and its name), and by file identity (device and inode)
//! when both exist, which also catches hard links and bind mounts.

use std::path::{Path, PathBuf};

/// An output flag naming the same file as an input flag or another output flag, or a
/// folder that does not exist.
#[derive(Debug, thiserror::Error)]
pub enum SameFileError {
    #[error(
        "{output_flag} {} is the same file as {input_flag} {}: navcal never writes over an input of the same run; choose another output name",
        output.display(), input.display()
    )]
    OverwritesInput {
        output_flag: String,
        output: PathBuf,
        input_flag: String,
        input: PathBuf,
    },
    #[error("{flag} {}: directory {} does not exist", path.display(), dir.display())]
    MissingFolder {
        flag: String,
        path: PathBuf,
        dir: PathBuf,
    },
    #[error(
        "{first_flag} {} and {second_flag} {} are the same file: one output would overwrite the other; choose two names",
        first.display(), second.display()
    )]
    TwoOutputs {
        first_flag: String,
        first: PathBuf,
        second_flag: String,
        second: PathBuf,
    },
}

/// One named file of a run and how it is identified.
#[derive(Clone, Debug)]
struct Named {
    flag: String,
    path: PathBuf,
    canonical: Option<PathBuf>,
    #[cfg(unix)]
    identity: Option<(u64, u64)>,
}

impl Named {
    fn new(flag: &str, path: &Path) -> Self {
        Self {
            flag: flag.to_string(),
            path: path.to_path_buf(),
            canonical: canonical(path),
            #[cfg(unix)]
            identity: std::fs::metadata(path).ok().map(|m| {
                use std::os::unix::fs::MetadataExt;
                (m.dev(), m.ino())
            }),
        }
    }

    fn same_as(&self, other: &Named) -> bool {
        #[cfg(unix)]
        if let (Some(a), Some(b)) = (self.identity, other.identity) {
            if a == b {
                return true;
            }
        }
        matches!((&self.canonical, &other.canonical), (Some(a), Some(b)) if a == b)
    }
}

/// The canonical path of `path`, or of its folder joined with its name when it does not
/// exist yet; `None` when neither resolves (a missing folder: the writer reports that).
fn canonical(path: &Path) -> Option<PathBuf> {
    if let Ok(c) = std::fs::canonicalize(path) {
        return Some(c);
    }
    let name = path.file_name()?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::canonicalize(dir).ok().map(|d| d.join(name))
}

/// The files one command reads and writes, by flag.
#[derive(Clone, Debug, Default)]
pub struct RunFiles {
    inputs: Vec<Named>,
    outputs: Vec<Named>,
}

impl RunFiles {
    pub fn new() -> Self {
        Self::default()
    }

    /// A file the run reads, given by `flag` (e.g. `--obs`, or `INPUT` for a positional).
    pub fn input(mut self, flag: &str, path: impl AsRef<Path>) -> Self {
        self.inputs.push(Named::new(flag, path.as_ref()));
        self
    }

    /// Every file of a flag that takes many.
    pub fn inputs<P: AsRef<Path>>(
        mut self,
        flag: &str,
        paths: impl IntoIterator<Item = P>,
    ) -> Self {
        for p in paths {
            self.inputs.push(Named::new(flag, p.as_ref()));
        }
        self
    }

    /// An input flag that may be absent.
    pub fn input_opt<P: AsRef<Path>>(self, flag: &str, path: Option<P>) -> Self {
        match path {
            Some(p) => self.input(flag, p),
            None => self,
        }
    }

    /// A file the run writes, given by `flag`.
    pub fn output(mut self, flag: &str, path: impl AsRef<Path>) -> Self {
        self.outputs.push(Named::new(flag, path.as_ref()));
        self
    }

    /// An output flag that may be absent.
    pub fn output_opt<P: AsRef<Path>>(self, flag: &str, path: Option<P>) -> Self {
        match path {
            Some(p) => self.output(flag, p),
            None => self,
        }
    }

    /// Refuses an output that is an input, two outputs that are one file, or an output
    /// whose folder does not exist (said now, not after the work).
    pub fn check(&self) -> Result<(), SameFileError> {
        for (i, out) in self.outputs.iter().enumerate() {
            if let Some(dir) = out.path.parent().filter(|d| !d.as_os_str().is_empty()) {
                if !dir.is_dir() {
                    return Err(SameFileError::MissingFolder {
                        flag: out.flag.clone(),
                        path: out.path.clone(),
                        dir: dir.to_path_buf(),
                    });
                }
            }
            if let Some(inp) = self.inputs.iter().find(|inp| out.same_as(inp)) {
                return Err(SameFileError::OverwritesInput {
                    output_flag: out.flag.clone(),
                    output: out.path.clone(),
                    input_flag: inp.flag.clone(),
                    input: inp.path.clone(),
                });
            }
            if let Some(other) = self.outputs[..i].iter().find(|o| out.same_as(o)) {
                return Err(SameFileError::TwoOutputs {
                    first_flag: other.flag.clone(),
                    first: other.path.clone(),
                    second_flag: out.flag.clone(),
                    second: out.path.clone(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spellings_and_links_of_one_file_are_caught() {
        let dir = tempfile::tempdir().unwrap();
        let obs = dir.path().join("obs.csv");
        std::fs::write(&obs, "x").unwrap();
        let dotted = dir.path().join(".").join("obs.csv");
        let e = RunFiles::new()
            .input("--obs", &obs)
            .output("--out", &dotted)
            .check()
            .unwrap_err()
            .to_string();
        assert!(e.contains("--out") && e.contains("--obs"), "{e}");
        #[cfg(unix)]
        {
            let hard = dir.path().join("hard.csv");
            std::fs::hard_link(&obs, &hard).unwrap();
            let sym = dir.path().join("sym.csv");
            std::os::unix::fs::symlink(&obs, &sym).unwrap();
            for other in [&hard, &sym] {
                assert!(RunFiles::new()
                    .input("--obs", &obs)
                    .output("--out", other)
                    .check()
                    .is_err());
            }
        }
        let fresh = dir.path().join("calib.json");
        assert!(RunFiles::new()
            .input("--obs", &obs)
            .output("--out", &fresh)
            .check()
            .is_ok());
    }

    #[test]
    fn two_outputs_of_one_name_are_caught_before_either_exists() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("calib.json");
        let b = dir.path().join("sub/../calib.json");
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let e = RunFiles::new()
            .output("--out", &a)
            .output("--attitude-out", &b)
            .check()
            .unwrap_err()
            .to_string();
        assert!(e.contains("--out") && e.contains("--attitude-out"), "{e}");
    }
}
