//! Atomic output files (docs/spec.md §10): every file navcal writes is built where no reader
//! can see it and gets its final name only when it is complete, so a failed command never
//! leaves a partial output behind, and a reader never sees a half-written one.
//!
//! On Linux the file being written is an *unnamed* file in the folder of its final path
//! (`open(dir, O_TMPFILE)`): it has no name at all until [`AtomicFile::commit`] links it in,
//! so a process killed at any moment — even by SIGKILL, which no clean-up code survives —
//! leaves nothing behind; the kernel frees the unnamed file. Committing links it to the final
//! name directly when that name is free, or else to a temporary name that is renamed onto the
//! final one at once (the only window in which a kill leaves a `.NAME.XXXXXX.tmp`, two system
//! calls long). Where unnamed files are not available (another OS, a file system without
//! `O_TMPFILE`) it falls back to a named temporary `.NAME.XXXXXX.tmp` deleted on every error
//! path a running process sees.
//!
//! Output files get the permissions the umask gives (0666 & !umask, 0644 under 022), as every
//! Unix tool's. A missing folder is reported as such, never by a temporary file's name.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

/// The file being written: unnamed (Linux `O_TMPFILE`) or a named temporary.
#[derive(Debug)]
enum Pending {
    #[cfg(target_os = "linux")]
    Unnamed(File),
    Named(NamedTempFile),
}

/// An output file being written, invisible until [`AtomicFile::commit`] gives it `path`;
/// dropped uncommitted, it disappears.
#[derive(Debug)]
pub struct AtomicFile {
    pending: Pending,
    dir: PathBuf,
    path: PathBuf,
}

/// The folder `path` is written in, checked to exist, with the error a user can act on.
fn output_dir(path: &Path) -> io::Result<PathBuf> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(io::Error::new(
                io::ErrorKind::NotADirectory,
                format!(
                    "cannot write {}: {} is not a directory",
                    path.display(),
                    dir.display()
                ),
            ))
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Err(io::Error::new(
                io::ErrorKind::NotFound,
                format!(
                    "cannot write {}: directory {} does not exist",
                    path.display(),
                    dir.display()
                ),
            ))
        }
        Err(e) => {
            return Err(io::Error::new(
                e.kind(),
                format!(
                    "cannot write {}: directory {}: {e}",
                    path.display(),
                    dir.display()
                ),
            ))
        }
    }
    if std::fs::metadata(path).is_ok_and(|m| m.is_dir()) {
        return Err(io::Error::new(
            io::ErrorKind::IsADirectory,
            // The caller names the path; the reason is the directory.
            "it is a directory, not a file".to_string(),
        ));
    }
    Ok(dir)
}

/// The temporary name next to `path` is `.NAME.XXXXXX.tmp`: this is `.NAME.`.
fn temp_prefix(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    format!(".{name}.")
}

/// A named temporary next to `path`, with the umask's permissions.
fn named_temp(prefix: &str) -> tempfile::Builder<'_, 'static> {
    let mut b = tempfile::Builder::new();
    b.prefix(prefix).suffix(".tmp").rand_bytes(6);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // open(2) takes the umask off: 0644 under 022 (tempfile's default is 0600).
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    b
}

#[cfg(target_os = "linux")]
mod unnamed {
    //! `O_TMPFILE` and `linkat` through `/proc/self/fd` (no privilege needed, unlike
    //! `AT_EMPTY_PATH`).
    use std::ffi::CString;
    use std::fs::{File, OpenOptions};
    use std::io;
    use std::os::unix::ffi::OsStrExt;
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    use std::path::Path;

    /// An unnamed file in `dir`, or `None` when the file system (or kernel) has none.
    pub fn create(dir: &Path) -> io::Result<Option<File>> {
        if !Path::new("/proc/self/fd").is_dir() {
            return Ok(None);
        }
        let opened = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_TMPFILE)
            .mode(0o666)
            .open(dir);
        match opened {
            Ok(f) => Ok(Some(f)),
            Err(e) => match e.raw_os_error() {
                Some(libc::EOPNOTSUPP)
                | Some(libc::EISDIR)
                | Some(libc::EINVAL)
                | Some(libc::ENOENT) => Ok(None),
                _ => Err(e),
            },
        }
    }

    /// Gives the unnamed `file` the name `to`; fails with `AlreadyExists` when `to` exists.
    pub fn link(file: &File, to: &Path) -> io::Result<()> {
        let from = CString::new(format!("/proc/self/fd/{}", file.as_raw_fd()))
            .expect("no NUL in a number");
        let to = CString::new(to.as_os_str().as_bytes())
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "NUL in a file name"))?;
        // SAFETY: both are valid NUL-terminated strings that outlive the call.
        let r = unsafe {
            libc::linkat(
                libc::AT_FDCWD,
                from.as_ptr(),
                libc::AT_FDCWD,
                to.as_ptr(),
                libc::AT_SYMLINK_FOLLOW,
            )
        };
        if r == 0 {
            Ok(())
        } else {
            Err(io::Error::last_os_error())
        }
    }
}

impl AtomicFile {
    /// Starts writing `path`; its folder must exist (else an error naming that folder).
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        let path = path.as_ref().to_path_buf();
        let dir = output_dir(&path)?;
        #[cfg(target_os = "linux")]
        if let Some(f) = unnamed::create(&dir).map_err(|e| named_err(&path, e))? {
            return Ok(Self {
                pending: Pending::Unnamed(f),
                dir,
                path,
            });
        }
        let tmp = named_temp(&temp_prefix(&path))
            .tempfile_in(&dir)
            .map_err(|e| named_err(&path, e))?;
        Ok(Self {
            pending: Pending::Named(tmp),
            dir,
            path,
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file being written.
    pub fn file(&self) -> &File {
        match &self.pending {
            #[cfg(target_os = "linux")]
            Pending::Unnamed(f) => f,
            Pending::Named(t) => t.as_file(),
        }
    }

    fn file_mut(&mut self) -> &mut File {
        match &mut self.pending {
            #[cfg(target_os = "linux")]
            Pending::Unnamed(f) => f,
            Pending::Named(t) => t.as_file_mut(),
        }
    }

    /// Flushes the data to disk and gives the file its final name.
    pub fn commit(self) -> io::Result<()> {
        self.file().sync_all()?;
        let Self { pending, dir, path } = self;
        match pending {
            #[cfg(target_os = "linux")]
            Pending::Unnamed(f) => commit_unnamed(&f, &dir, &path)?,
            Pending::Named(t) => {
                t.persist(&path).map_err(|e| named_err(&path, e.error))?;
            }
        }
        // The new name is durable once its folder is (best effort: some file systems
        // refuse to sync a directory).
        if let Ok(d) = File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// Links the unnamed file in: straight to `path` when it is free, else to a temporary name
/// renamed onto `path` (rename replaces atomically; link never does).
#[cfg(target_os = "linux")]
fn commit_unnamed(f: &File, dir: &Path, path: &Path) -> io::Result<()> {
    match unnamed::link(f, path) {
        Ok(()) => return Ok(()),
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(named_err(path, e)),
    }
    let prefix = temp_prefix(path);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    for attempt in 0..16u32 {
        let tag = format!("{:06x}", (nanos ^ std::process::id() ^ attempt) & 0xff_ffff);
        let name = dir.join(format!("{prefix}{tag}.tmp"));
        match unnamed::link(f, &name) {
            Ok(()) => {
                return std::fs::rename(&name, path).map_err(|e| {
                    let _ = std::fs::remove_file(&name);
                    named_err(path, e)
                })
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(named_err(path, e)),
        }
    }
    Err(named_err(
        path,
        io::Error::new(io::ErrorKind::AlreadyExists, "no free temporary name"),
    ))
}

/// An I/O error while writing `path`, naming `path` (not a temporary name).
fn named_err(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("cannot write {}: {e}", path.display()))
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file_mut().write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.file_mut().write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file_mut().flush()
    }
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: impl AsRef<Path>, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes.as_ref())?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_is_left_unless_committed() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.json");
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"partial").unwrap();
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        write_atomic(&p, b"whole").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        // Replacing an existing file leaves exactly the one file.
        write_atomic(&p, b"again").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"again");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn an_uncommitted_file_has_no_name_on_linux() {
        let dir = tempfile::tempdir().unwrap();
        let f = AtomicFile::create(dir.path().join("x.csv")).unwrap();
        assert!(
            matches!(f.pending, Pending::Unnamed(_)),
            "O_TMPFILE on {:?}",
            dir.path()
        );
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn a_missing_folder_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nodir/sub/x.json");
        let e = AtomicFile::create(&p).unwrap_err().to_string();
        let want = format!(
            "directory {} does not exist",
            dir.path().join("nodir/sub").display()
        );
        assert!(e.contains(&want), "{e}");
        assert!(!e.contains(".x.json."), "no temporary name: {e}");
    }
}
