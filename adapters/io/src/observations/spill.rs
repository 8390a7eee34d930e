//! The spill file: validated observations written once to an unnamed scratch file in a
//! fixed binary record, so the solver's later passes read them back bit-identical without
//! parsing again; and, when the per-image attitude term needs it, the same records grouped
//! by image through a bounded-memory external sort (docs/spec.md §11.1).

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use navcal_models::frames::Attitude;
use navcal_models::Observation;

use crate::error::{FileError, FileErrorKind};

/// Bytes of one observation in a scratch file: image, attitude quaternion (normalised),
/// s, l, star direction, file line, centroid σ_s, σ_l (NaN bits when the row has none) —
/// thirteen little-endian 8-byte words.
pub const SPILL_RECORD_BYTES: usize = 120;

/// Records sorted in memory at a time when grouping by image: 23 MB of records, so the
/// sort's memory is fixed whatever the number of rows.
pub const SORT_RUN_ROWS: usize = 1 << 18;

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
        let [ss, sl] = o.centroid_sigma_px.unwrap_or([f64::NAN; 2]);
        let nan_or = |v: Option<f64>| v.unwrap_or(f64::NAN).to_bits();
        let words: [u64; 15] = [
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
            ss.to_bits(),
            sl.to_bits(),
            nan_or(o.t),
            nan_or(o.temp_c),
        ];
        for (dst, w) in rec.chunks_exact_mut(8).zip(words) {
            dst.copy_from_slice(&w.to_le_bytes());
        }
        self.push_record(&rec)
    }

    fn push_record(&mut self, rec: &[u8]) -> Result<(), FileError> {
        let w = self.writer.as_mut().ok_or_else(|| {
            FileError::new(
                &self.dir,
                FileErrorKind::Invalid("scratch file already closed".into()),
            )
        })?;
        w.write_all(rec)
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

impl ObservationSpill {
    /// A new scratch file (in the same directory) with the same records ordered by image,
    /// and within an image in file order: the stable sort by image, so a solve gives what
    /// the file sorted by `sort -s` by image gives. An external merge sort: sorted runs of
    /// [`SORT_RUN_ROWS`] records, then one k-way merge, so memory stays bounded.
    pub fn grouped_by_image(&self) -> Result<Self, FileError> {
        self.grouped_in_runs(SORT_RUN_ROWS)
    }

    fn grouped_in_runs(&self, run_rows: usize) -> Result<Self, FileError> {
        use std::os::unix::fs::FileExt;
        const R: usize = SPILL_RECORD_BYTES;
        let write_err = |e: std::io::Error| FileError::new(&self.dir, FileErrorKind::Write(e));
        let read_err = |e: std::io::Error| FileError::io(&self.dir, e);
        let run_rows = run_rows.max(1);
        let mut bytes = vec![0u8; run_rows.min(self.rows as usize).max(1) * R];
        let mut runs: Vec<BufReader<File>> = Vec::new();
        let mut done = 0u64;
        while done < self.rows {
            let n = (self.rows - done).min(run_rows as u64) as usize;
            let buf = &mut bytes[..n * R];
            self.file
                .read_exact_at(buf, done * R as u64)
                .map_err(read_err)?;
            let mut order: Vec<(u64, u64, usize)> = buf
                .chunks_exact(R)
                .enumerate()
                .map(|(i, rec)| (record_key(rec).0, record_key(rec).1, i))
                .collect();
            order.sort_unstable();
            let mut run = tempfile::tempfile_in(&self.dir).map_err(write_err)?;
            {
                let mut w = BufWriter::with_capacity(1 << 20, &mut run);
                for &(_, _, i) in &order {
                    w.write_all(&buf[i * R..(i + 1) * R]).map_err(write_err)?;
                }
                w.flush().map_err(write_err)?;
            }
            run.seek(SeekFrom::Start(0)).map_err(read_err)?;
            runs.push(BufReader::with_capacity(1 << 16, run));
            done += n as u64;
        }
        // Keys are unique (a line holds one row), so the merge order is total.
        let mut out = Self::create(Some(&self.dir))?;
        let mut heads: Vec<[u8; R]> = vec![[0u8; R]; runs.len()];
        let mut heap = BinaryHeap::with_capacity(runs.len());
        for (k, run) in runs.iter_mut().enumerate() {
            run.read_exact(&mut heads[k]).map_err(read_err)?;
            let (image, line) = record_key(&heads[k]);
            heap.push(Reverse((image, line, k)));
        }
        let mut left: Vec<u64> = (0..runs.len() as u64)
            .map(|k| (self.rows - k * run_rows as u64).min(run_rows as u64) - 1)
            .collect();
        while let Some(Reverse((_, _, k))) = heap.pop() {
            out.push_record(&heads[k])?;
            if left[k] > 0 {
                left[k] -= 1;
                runs[k].read_exact(&mut heads[k]).map_err(read_err)?;
                let (image, line) = record_key(&heads[k]);
                heap.push(Reverse((image, line, k)));
            }
        }
        out.finish()?;
        Ok(out)
    }
}

/// (image, file line) of a record: the grouping's sort key.
#[inline]
fn record_key(rec: &[u8]) -> (u64, u64) {
    let w = |k: usize| u64::from_le_bytes(rec[8 * k..8 * k + 8].try_into().expect("8 bytes"));
    (w(0), w(10))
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
        // Written as NaN for a row without σ; a row's own σ is never NaN (the reader keeps
        // only numbers, and NaN would not survive as a σ anyway).
        centroid_sigma_px: Some([f(11), f(12)]).filter(|s| !s[0].is_nan()),
        // NaN stands for an absent column, as for σ (the readers keep only numbers).
        t: Some(f(13)).filter(|v| !v.is_nan()),
        temp_c: Some(f(14)).filter(|v| !v.is_nan()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(image: u64, line: u64) -> Observation {
        Observation {
            image,
            attitude: Attitude {
                q: [1.0, 0.0, 0.0, 0.0],
            },
            s: line as f64 * 0.5,
            l: image as f64 + 0.25,
            star: Vector3::new(0.0, 0.0, 1.0),
            line,
            centroid_sigma_px: line.is_multiple_of(2).then_some([0.25, line as f64]),
            t: line.is_multiple_of(3).then_some(line as f64 * 10.0),
            temp_c: Some(-5.5 + line as f64),
        }
    }

    fn all(spill: &ObservationSpill) -> Vec<Observation> {
        let mut out = Vec::new();
        spill
            .try_for_each_chunk(4, &|e| e, &mut |c| {
                out.extend_from_slice(c);
                Ok(())
            })
            .unwrap();
        out
    }

    /// Grouping through several runs (run of 3 records, 17 records: 6 runs, the last short)
    /// gives exactly the stable sort by image, bit for bit.
    #[test]
    fn grouping_by_image_is_the_stable_sort_across_runs() {
        let dir = tempfile::tempdir().unwrap();
        let images = [5u64, 2, 5, 9, 2, 2, 0, 5, 9, 1, 1, 5, 2, 0, 9, 7, 5];
        let mut spill = ObservationSpill::create(Some(dir.path())).unwrap();
        let rows: Vec<Observation> = images
            .iter()
            .enumerate()
            .map(|(i, &im)| obs(im, i as u64 + 2))
            .collect();
        for o in &rows {
            spill.push(o).unwrap();
        }
        spill.finish().unwrap();
        let mut want = rows.clone();
        want.sort_by_key(|o| o.image);
        for run in [1, 3, 17, 100] {
            let grouped = spill.grouped_in_runs(run).unwrap();
            assert_eq!(grouped.rows(), 17);
            assert_eq!(all(&grouped), want, "run of {run}");
        }
    }
}
