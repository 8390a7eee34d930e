//! The scratch file through which a target hands its bytes to a reader that takes only a
//! path: one directory per thread (on tmpfs when `/dev/shm` exists, so a write is a memory
//! copy), the same file names on every input, removed when the thread ends.

use std::cell::RefCell;
use std::path::{Path, PathBuf};

thread_local! {
    static DIR: RefCell<Option<tempfile::TempDir>> = const { RefCell::new(None) };
}

fn dir() -> PathBuf {
    DIR.with(|d| {
        d.borrow_mut()
            .get_or_insert_with(|| {
                let shm = Path::new("/dev/shm");
                let b = tempfile::Builder::new()
                    .prefix("navcal-fuzz-")
                    .tempdir_in(shm);
                b.or_else(|_| tempfile::Builder::new().prefix("navcal-fuzz-").tempdir())
                    .expect("a scratch directory")
            })
            .path()
            .to_path_buf()
    })
}

/// The scratch directory of this thread, emptied of what an earlier input left.
pub fn empty_dir() -> PathBuf {
    let d = dir();
    if let Ok(entries) = std::fs::read_dir(&d) {
        for e in entries.flatten() {
            let p = e.path();
            let _ = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
        }
    }
    d
}

/// Writes `data` to the file `name` in this thread's scratch directory (emptied first).
pub fn file(name: &str, data: &[u8]) -> PathBuf {
    let p = empty_dir().join(name);
    std::fs::write(&p, data).expect("writing the scratch file");
    p
}
