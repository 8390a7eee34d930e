//! The spill file: validated observations written once to an unnamed scratch file in a
//! fixed binary record, so the solver's later passes read them back bit-identical without
//! parsing again.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use navcal_models::frames::Attitude;
use navcal_models::Observation;

use crate::error::{FileError, FileErrorKind};

/// Bytes of one observation in a scratch file: image, attitude quaternion (normalised),
/// s, l, star direction, file line — eleven little-endian 8-byte words.
pub const SPILL_RECORD_BYTES: usize = 88;

/// Validated observations spilled once to an unnamed scratch file, so the solver's later
/// passes cost a sequential read and a copy instead of a parse. The values are
/// the exact `f64`s the parser produced, so a solve gives the bit-identical answer.
#[derive(Debug)]
pub struct ObservationSpill {
    file: File,
    /// Where errors point: the scratch file has no name of its own.
    dir: PathBuf,
    writer: Option<BufWriter<File>>,
    rows: u64,
}

impl ObservationSpill {
    /// An empty scratch file in `dir` (the system temporary directory when `None`).
    pub fn create(dir: Option<&Path>) -> Result<Self, FileError> {
        let dir = dir
            .map(Path::to_path_buf)
            .unwrap_or_else(std::env::temp_dir);
        let file = tempfile::tempfile_in(&dir)
            .map_err(|e| FileError::new(&dir, FileErrorKind::Write(e)))?;
        let writer = file
            .try_clone()
            .map_err(|e| FileError::new(&dir, FileErrorKind::Write(e)))?;
        Ok(Self {
            file,
            dir,
            writer: Some(BufWriter::with_capacity(1 << 20, writer)),
            rows: 0,
        })
    }

    /// Appends one observation.
    pub fn push(&mut self, o: &Observation) -> Result<(), FileError> {
        let mut rec = [0u8; SPILL_RECORD_BYTES];
        let words: [u64; 11] = [
            o.image,
            o.attitude.q[0].to_bits(),
            o.attitude.q[1].to_bits(),
            o.attitude.q[2].to_bits(),
            o.attitude.q[3].to_bits(),
            o.s.to_bits(),
            o.l.to_bits(),
            o.star.x.to_bits(),
            o.star.y.to_bits(),
            o.star.z.to_bits(),
            o.line,
        ];
        for (dst, w) in rec.chunks_exact_mut(8).zip(words) {
            dst.copy_from_slice(&w.to_le_bytes());
        }
        let w = self.writer.as_mut().ok_or_else(|| {
            FileError::new(
                &self.dir,
                FileErrorKind::Invalid("scratch file already closed".into()),
            )
        })?;
        w.write_all(&rec)
            .map_err(|e| FileError::new(&self.dir, FileErrorKind::Write(e)))?;
        self.rows += 1;
        Ok(())
    }

    /// Flushes what was pushed; the file is then ready to be read.
    pub fn finish(&mut self) -> Result<(), FileError> {
        if let Some(w) = self.writer.take() {
            w.into_inner()
                .map_err(|e| FileError::new(&self.dir, FileErrorKind::Write(e.into_error())))?;
        }
        Ok(())
    }

    /// Observations in the file.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// One pass in chunks of `chunk_rows`, through one fixed buffer.
    pub fn try_for_each_chunk<E>(
        &self,
        chunk_rows: usize,
        wrap: &dyn Fn(FileError) -> E,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), E>,
    ) -> Result<(), E> {
        use std::os::unix::fs::FileExt;
        let chunk_rows = chunk_rows.max(1);
        let mut bytes = vec![0u8; chunk_rows * SPILL_RECORD_BYTES];
        let mut chunk: Vec<Observation> = Vec::with_capacity(chunk_rows);
        let mut done = 0u64;
        while done < self.rows {
            let n = (self.rows - done).min(chunk_rows as u64) as usize;
            let buf = &mut bytes[..n * SPILL_RECORD_BYTES];
            self.file
                .read_exact_at(buf, done * SPILL_RECORD_BYTES as u64)
                .map_err(|e| wrap(FileError::io(&self.dir, e)))?;
            chunk.clear();
            chunk.extend(buf.chunks_exact(SPILL_RECORD_BYTES).map(decode_record));
            visit(&chunk)?;
            done += n as u64;
        }
        Ok(())
    }
}

#[inline]
fn decode_record(rec: &[u8]) -> Observation {
    let w = |k: usize| u64::from_le_bytes(rec[8 * k..8 * k + 8].try_into().expect("8 bytes"));
    let f = |k: usize| f64::from_bits(w(k));
    Observation {
        image: w(0),
        // Stored already normalised: rebuilding through `Attitude::new` would divide by a
        // norm that rounds to 1 ± 1 ulp and could change the bits.
        attitude: Attitude {
            q: [f(1), f(2), f(3), f(4)],
        },
        s: f(5),
        l: f(6),
        star: Vector3::new(f(7), f(8), f(9)),
        line: w(10),
    }
}
