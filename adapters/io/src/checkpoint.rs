//! `--checkpoint DIR` (docs/spec.md §9): the run's state — the stages done, the stage under way and
//! its solver's last accepted iterate — saved atomically (write to a temporary file, fsync,
//! rename) after every pass, so a run killed at any moment resumes from its last saved
//! iterate and ends with the identical result. The state is stamped with a fingerprint of
//! the input files and the configuration; a checkpoint of another run is refused.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

use navcal_estimator::{EstimationError, SchemeState};
use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint {path}: {message}")]
    Io { path: String, message: String },
    #[error("checkpoint {path} belongs to a different run (input files or options differ: fingerprint {found}, this run {expected}); remove it or use another directory")]
    Mismatch {
        path: String,
        found: String,
        expected: String,
    },
    #[error("checkpoint {path} is damaged: {message}")]
    Damaged { path: String, message: String },
}

/// A fingerprint of what determines a run's result: file contents and option strings.
///
/// SipHash with fixed keys (`DefaultHasher::new()`): stable for a given navcal build, which
/// is all a resume needs (a checkpoint from another build is refused, not misread).
pub struct Fingerprint(std::collections::hash_map::DefaultHasher);

impl Default for Fingerprint {
    fn default() -> Self {
        Self::new()
    }
}

impl Fingerprint {
    pub fn new() -> Self {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        env!("CARGO_PKG_VERSION").hash(&mut h);
        Self(h)
    }

    /// Mix in a file's whole content.
    pub fn file(&mut self, path: &Path) -> Result<(), CheckpointError> {
        let bytes = std::fs::read(path).map_err(|e| CheckpointError::Io {
            path: path.display().to_string(),
            message: format!("cannot read for the fingerprint: {e}"),
        })?;
        bytes.len().hash(&mut self.0);
        bytes.hash(&mut self.0);
        Ok(())
    }

    pub fn text(&mut self, s: &str) {
        s.hash(&mut self.0);
    }

    pub fn finish(&self) -> String {
        format!("{:016x}", self.0.finish())
    }
}

#[derive(Serialize, Deserialize)]
struct Saved {
    format: String,
    fingerprint: String,
    saves: u64,
    state: SchemeState,
}

/// The checkpoint directory of one run.
pub struct CheckpointDir {
    file: PathBuf,
    fingerprint: String,
    saves: u64,
    /// Test hook: abort the process (as a kill would) after this many saves.
    abort_after: Option<u64>,
}

impl CheckpointDir {
    /// Open `dir` (created if needed) and return the saved state when there is one.
    pub fn open(
        dir: &Path,
        fingerprint: String,
    ) -> Result<(Self, Option<SchemeState>), CheckpointError> {
        if dir.exists() && !dir.is_dir() {
            return Err(CheckpointError::Io {
                path: dir.display().to_string(),
                message: "is a file, not a directory: a checkpoint is a directory that holds \
the run's state.json (created when missing)"
                    .into(),
            });
        }
        std::fs::create_dir_all(dir).map_err(|e| CheckpointError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        let file = dir.join("state.json");
        let abort_after = std::env::var("NAVCAL_CHECKPOINT_ABORT_AFTER")
            .ok()
            .and_then(|v| v.parse().ok());
        let mut me = Self {
            file: file.clone(),
            fingerprint,
            saves: 0,
            abort_after,
        };
        if !file.exists() {
            return Ok((me, None));
        }
        let text = std::fs::read_to_string(&file).map_err(|e| CheckpointError::Io {
            path: file.display().to_string(),
            message: e.to_string(),
        })?;
        let saved: Saved = serde_json::from_str(&text).map_err(|e| CheckpointError::Damaged {
            path: file.display().to_string(),
            message: e.to_string(),
        })?;
        if saved.fingerprint != me.fingerprint {
            return Err(CheckpointError::Mismatch {
                path: file.display().to_string(),
                found: saved.fingerprint,
                expected: me.fingerprint,
            });
        }
        me.saves = saved.saves;
        Ok((me, Some(saved.state)))
    }

    /// Save atomically: a reader (or a resumed run) sees the old state or the new, never a
    /// torn file.
    pub fn save(&mut self, state: &SchemeState) -> Result<(), EstimationError> {
        self.saves += 1;
        let saved = Saved {
            format: "navcal-checkpoint".into(),
            fingerprint: self.fingerprint.clone(),
            saves: self.saves,
            state: state.clone(),
        };
        let io = |e: std::io::Error| {
            EstimationError::Source(Box::new(CheckpointError::Io {
                path: self.file.display().to_string(),
                message: e.to_string(),
            }))
        };
        let text =
            serde_json::to_string(&saved).map_err(|e| EstimationError::Source(Box::new(e)))?;
        crate::atomic::write_atomic(&self.file, text).map_err(io)?;
        if self.abort_after == Some(self.saves) {
            // Simulate a kill right after a save (tests only).
            std::process::abort();
        }
        Ok(())
    }
}
