//! Every size an Arrow IPC file declares, bounded by the file's length before the arrow-ipc
//! reader allocates it (docs/spec.md §8.2, §10). The reader sizes its buffers from the
//! footer (its length in the trailer; each record batch's metadata and body lengths) and
//! from each batch's message (row count, buffer lengths): one flipped byte there asks for
//! gigabytes or petabytes, and an allocation failure aborts the process — `catch_unwind`
//! cannot catch it. So this module reads the trailer, the footer and every block's message
//! itself (each read is bounded by the file's length) and refuses a file whose declared
//! sizes do not fit inside it.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use crate::error::FileError;

use super::{invalid, ARROW_MAGIC};

/// The IPC stream's continuation marker before each message's metadata length.
const CONTINUATION: [u8; 4] = [0xff; 4];

/// Reads `len` bytes at `at`, which the caller has checked lie inside the file.
fn read_at(file: &mut File, at: u64, len: u64) -> std::io::Result<Vec<u8>> {
    let mut buf = vec![0u8; len as usize];
    file.seek(SeekFrom::Start(at))?;
    file.read_exact(&mut buf)?;
    Ok(buf)
}

/// Refuses an Arrow IPC file whose footer or record-batch messages declare sizes beyond
/// the file's length; leaves `file` at an unspecified position.
pub(super) fn check_ipc_sizes(path: &Path, file: &mut File) -> Result<(), FileError> {
    let io = |e| FileError::io(path, e);
    let len = file.metadata().map_err(io)?.len();
    // Leading magic (padded to 8), trailer: footer length (4) and magic (6).
    if len < 18 {
        return Err(invalid(
            path,
            format!(
                "not a valid Arrow IPC file: {len} bytes is too short for its header and footer"
            ),
        ));
    }
    let trailer = read_at(file, len - 10, 10).map_err(io)?;
    if &trailer[4..] != ARROW_MAGIC {
        return Err(invalid(
            path,
            "not a valid Arrow IPC file: it does not end with the ARROW1 footer",
        ));
    }
    let footer_len = i32::from_le_bytes(trailer[..4].try_into().expect("4 bytes"));
    let room = len - 18;
    if footer_len < 0 || footer_len as u64 > room {
        return Err(invalid(
            path,
            format!(
                "not a valid Arrow IPC file: the footer declares {footer_len} bytes, the file has room for {room}"
            ),
        ));
    }
    let footer_start = len - 10 - footer_len as u64;
    let footer_bytes = read_at(file, footer_start, footer_len as u64).map_err(io)?;
    let footer = arrow_ipc::root_as_footer(&footer_bytes)
        .map_err(|e| invalid(path, format!("not a valid Arrow IPC file: its footer: {e}")))?;
    let blocks = footer
        .recordBatches()
        .into_iter()
        .flatten()
        .chain(footer.dictionaries().into_iter().flatten());
    for (i, b) in blocks.enumerate() {
        check_block(
            path,
            file,
            i,
            (b.offset(), b.metaDataLength(), b.bodyLength()),
            footer_start,
        )?;
    }
    Ok(())
}

/// One block of the footer: its extent inside the file, then its message's declared sizes.
fn check_block(
    path: &Path,
    file: &mut File,
    index: usize,
    (offset, meta, body): (i64, i32, i64),
    end: u64,
) -> Result<(), FileError> {
    let bad = |what: String| {
        invalid(
            path,
            format!("not a valid Arrow IPC file: block {index} of the footer {what}"),
        )
    };
    let extent = (offset >= 8 && meta >= 8 && body >= 0)
        .then(|| {
            (offset as u64)
                .checked_add(meta as u64)?
                .checked_add(body as u64)
        })
        .flatten();
    match extent {
        Some(stop) if stop <= end => {}
        _ => {
            return Err(bad(format!(
                "declares {meta} + {body} bytes at offset {offset}, beyond the {end} bytes before the footer"
            )))
        }
    }
    let bytes = read_at(file, offset as u64, meta as u64).map_err(|e| FileError::io(path, e))?;
    let start = if bytes[..4] == CONTINUATION { 8 } else { 4 };
    let message = arrow_ipc::root_as_message(&bytes[start..])
        .map_err(|e| bad(format!("has no valid message: {e}")))?;
    if message.bodyLength() < 0 || message.bodyLength() > body {
        return Err(bad(format!(
            "has a message declaring a {}-byte body in a {body}-byte block",
            message.bodyLength()
        )));
    }
    let batch = message
        .header_as_record_batch()
        .or_else(|| message.header_as_dictionary_batch().and_then(|d| d.data()));
    if let Some(rb) = batch {
        // One bit a row is the least any column with data stores.
        let most_rows = (body as u64).saturating_mul(8);
        let rows = std::iter::once(rb.length())
            .chain(rb.nodes().into_iter().flatten().map(|n| n.length()));
        if let Some(n) = rows.into_iter().find(|&n| n < 0 || n as u64 > most_rows) {
            return Err(bad(format!(
                "declares {n} rows in a {body}-byte body (at most {most_rows})"
            )));
        }
        for buf in rb.buffers().into_iter().flatten() {
            let fits = buf.offset() >= 0
                && buf.length() >= 0
                && buf
                    .offset()
                    .checked_add(buf.length())
                    .is_some_and(|e| e <= body);
            if !fits {
                return Err(bad(format!(
                    "declares a buffer of {} bytes at {} in a {body}-byte body",
                    buf.length(),
                    buf.offset()
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observations::arrow::{convert_csv_to, ArrowObservationFile, BatchFormat};
    use crate::observations::skipped::BadRows;
    use navcal_models::frames::Detector;

    const DETECTOR: Detector = Detector {
        width: 1024,
        height: 1024,
        pixel_pitch_mm: 0.01,
    };

    /// A valid Arrow IPC observation file of `rows` rows, its bytes.
    fn arrow_file(dir: &Path, rows: usize) -> Vec<u8> {
        let csv = dir.join("obs.csv");
        let mut text = String::from("image,q0,q1,q2,q3,s,l,ra_deg,dec_deg\n");
        for i in 0..rows {
            text += &format!("{},1,0,0,0,{}.5,20,{},10\n", i / 10, i % 900, i % 360);
        }
        std::fs::write(&csv, text).unwrap();
        let out = dir.join("obs.arrow");
        convert_csv_to(&csv, &out, DETECTOR, BadRows::Fail, BatchFormat::ArrowIpc).unwrap();
        std::fs::read(out).unwrap()
    }

    /// Where the first record batch's block (offset, metadata length, body length) sits in
    /// the file: found by its value inside the footer.
    fn first_block_at(bytes: &[u8]) -> (usize, i64) {
        let n = bytes.len();
        let footer_len = i32::from_le_bytes(bytes[n - 10..n - 6].try_into().unwrap()) as usize;
        let start = n - 10 - footer_len;
        let footer = arrow_ipc::root_as_footer(&bytes[start..n - 10]).unwrap();
        let b = footer.recordBatches().unwrap().get(0);
        let mut pattern = b.offset().to_le_bytes().to_vec();
        pattern.extend(b.metaDataLength().to_le_bytes());
        pattern.extend([0u8; 4]);
        pattern.extend(b.bodyLength().to_le_bytes());
        let at = bytes[start..]
            .windows(pattern.len())
            .position(|w| w == pattern.as_slice())
            .expect("the block is in the footer");
        (start + at, b.bodyLength())
    }

    fn open(dir: &Path, bytes: &[u8]) -> Result<ArrowObservationFile, FileError> {
        let p = dir.join("hostile.arrow");
        std::fs::write(&p, bytes).unwrap();
        ArrowObservationFile::open(&p, DETECTOR)
    }

    #[test]
    fn sizes_beyond_the_file_are_refused_before_reading() {
        let dir = tempfile::tempdir().unwrap();
        let good = arrow_file(dir.path(), 50);
        assert!(open(dir.path(), &good).is_ok());

        let (at, body) = first_block_at(&good);
        for huge in [body + (4 << 30), 1 << 50, -1] {
            let mut bad = good.clone();
            bad[at + 16..at + 24].copy_from_slice(&huge.to_le_bytes());
            let e = open(dir.path(), &bad).unwrap_err().to_string();
            assert!(e.contains("block 0 of the footer"), "{e}");
        }
        let mut bad = good.clone();
        let n = bad.len();
        bad[n - 10..n - 6].copy_from_slice(&i32::MAX.to_le_bytes());
        let e = open(dir.path(), &bad).unwrap_err().to_string();
        assert!(e.contains("the footer declares 2147483647 bytes"), "{e}");
        assert!(open(dir.path(), &good[..17]).is_err());
    }
}
