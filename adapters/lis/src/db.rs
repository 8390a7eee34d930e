//! The database file (docs/spec.md §14.5): one little-endian binary file, laid out so it
//! can be used straight from a memory map, with nothing decoded up front but the header.
//!
//! ```text
//! header   magic "NAVCLIS\0", format version (u32), header size (u32), build parameters
//!          (FOV range, magnitude limit, epoch, region, cell size, bins, scales), section
//!          sizes, the catalog's identity (star count, name)
//! stars    star_count × {x, y, z: f64; mag: f32; pad: u32; id: u64}   (40 bytes)
//!          sorted by cell: declination bands, right-ascension bins within a band
//! bands    (band_count + 1) × u32: first cell of each band
//! cells    (cell_count + 1) × u32: first star of each cell
//! slots    slot_count × {stars: 4 × u32; ratios: 5 × u16; pad: u16}      (28 bytes)
//!          the pattern hash table, open addressing; stars[0] = u32::MAX is empty
//! checksum u64: FNV-1a over the preceding 64-bit little-endian words
//! ```
//!
//! Every section starts on an 8-byte boundary. Opening checks the magic, the version, that
//! the sizes the header states fit the file, and the checksum (one pass over the file, a
//! few ms for tens of MB): a wrong, truncated or corrupt file is an error naming it.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use crate::LisError;

pub const MAGIC: [u8; 8] = *b"NAVCLIS\0";
/// Bumped whenever the layout or the meaning of a field changes.
pub const FORMAT_VERSION: u32 = 1;

const FIXED_HEADER: usize = 144;
pub(crate) const STAR_BYTES: usize = 40;
pub(crate) const SLOT_BYTES: usize = 28;
pub(crate) const EMPTY: u32 = u32::MAX;
/// The cell sizes `build_database` chooses from (half the smallest field of view, clamped).
pub(crate) const MIN_CELL_DEG: f64 = 0.1;
pub(crate) const MAX_CELL_DEG: f64 = 2.0;

/// A cap of the sky (a database built for part of it records which, so it lives with the
/// file format).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    pub ra_deg: f64,
    pub dec_deg: f64,
    pub radius_deg: f64,
}

impl Region {
    pub fn center(&self) -> Vector3<f64> {
        let (ra, dec) = (self.ra_deg.to_radians(), self.dec_deg.to_radians());
        Vector3::new(dec.cos() * ra.cos(), dec.cos() * ra.sin(), dec.sin())
    }
}

/// What a database was built from and how.
#[derive(Clone, Debug, PartialEq)]
pub struct DbHeader {
    pub version: u32,
    pub fov_min_deg: f64,
    pub fov_max_deg: f64,
    pub mag_limit: f64,
    pub epoch_jyear: f64,
    /// The part of the sky covered; `None`: all of it.
    pub region: Option<Region>,
    /// Size of the star table's cells, degrees.
    pub cell_deg: f64,
    pub pattern_bins: u32,
    /// Pattern scales (fields of view) the patterns were made at.
    pub scales: u32,
    pub star_count: u64,
    pub band_count: u32,
    pub cell_count: u64,
    pub slot_count: u64,
    pub pattern_count: u64,
    /// The catalog's identity: its name and star count.
    pub catalog_name: String,
    pub catalog_star_count: u64,
}

/// One slot of the pattern table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Slot {
    /// Star-table indices in the pattern's canonical order.
    pub stars: [u32; 4],
    pub ratios: [u16; 5],
}

impl Slot {
    pub const EMPTY: Slot = Slot {
        stars: [EMPTY; 4],
        ratios: [0; 5],
    };
}

/// The star table's cells: declination bands, each cut in right ascension.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct CellLayout {
    pub band_count: u32,
    /// Right-ascension bins of each band.
    pub bins: Vec<u32>,
}

impl CellLayout {
    pub fn new(cell_deg: f64) -> Self {
        let band_count = ((180.0 / cell_deg).ceil() as u32).max(1);
        let h = 180.0 / f64::from(band_count);
        let bins = (0..band_count)
            .map(|b| {
                let lo = -90.0 + h * f64::from(b);
                let worst = lo.abs().max((lo + h).abs()).min(90.0);
                ((360.0 * worst.to_radians().cos() / cell_deg).floor() as u32).max(1)
            })
            .collect();
        Self { band_count, bins }
    }

    fn band_height(&self) -> f64 {
        180.0 / f64::from(self.band_count)
    }

    pub fn band_of(&self, dec_deg: f64) -> u32 {
        (((dec_deg + 90.0) / self.band_height()).floor().max(0.0) as u32).min(self.band_count - 1)
    }

    pub fn bin_of(&self, band: u32, ra_deg: f64) -> u32 {
        let n = self.bins[band as usize];
        ((ra_deg / 360.0 * f64::from(n)).floor().max(0.0) as u32).min(n - 1)
    }

    /// `(band, bin)` of every cell a cone of `radius` (rad) around `c` can touch.
    pub fn cells_of_cone(&self, c: &Vector3<f64>, radius: f64, mut f: impl FnMut(u32, u32)) {
        let (ra, dec) = ra_dec_deg(c);
        let r = radius.to_degrees();
        let lo = self.band_of((dec - r).max(-90.0));
        let hi = self.band_of((dec + r).min(90.0));
        let polar = dec.abs() + r >= 89.999;
        let dra = if polar {
            180.0
        } else {
            (radius.sin() / dec.to_radians().cos())
                .clamp(-1.0, 1.0)
                .asin()
                .to_degrees()
        };
        for band in lo..=hi {
            let n = self.bins[band as usize];
            if polar || dra >= 180.0 || 2.0 * dra * f64::from(n) / 360.0 + 2.0 >= f64::from(n) {
                for bin in 0..n {
                    f(band, bin);
                }
                continue;
            }
            let w = 360.0 / f64::from(n);
            let a = ((ra - dra) / w).floor() as i64;
            let b = ((ra + dra) / w).floor() as i64;
            for k in a..=b {
                f(band, k.rem_euclid(i64::from(n)) as u32);
            }
        }
    }
}

pub(crate) fn ra_dec_deg(v: &Vector3<f64>) -> (f64, f64) {
    let ra = v.y.atan2(v.x).to_degrees().rem_euclid(360.0);
    let dec = v.z.clamp(-1.0, 1.0).asin().to_degrees();
    (ra, dec)
}

/// The contents of a database before it is encoded.
pub(crate) struct Contents {
    pub header: DbHeader,
    /// `(direction, mag, id)`, sorted by cell.
    pub stars: Vec<(Vector3<f64>, f32, u64)>,
    pub band_starts: Vec<u32>,
    pub cell_starts: Vec<u32>,
    pub slots: Vec<Slot>,
}

fn pad8(v: &mut Vec<u8>) {
    while !v.len().is_multiple_of(8) {
        v.push(0);
    }
}

/// FNV-1a over 64-bit little-endian words (`bytes.len()` a multiple of 8): a byte-wise FNV
/// would be 8 times slower on a file read whole at every open.
pub(crate) fn checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for w in bytes.chunks_exact(8) {
        h ^= u64::from_le_bytes(w.try_into().unwrap());
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Writes into the last 8 bytes of `bytes` the checksum of those before them, as a database
/// file ends: a file edited by hand (or by a fuzzer) then passes the checksum check and meets
/// the checks behind it. A file shorter than 8 bytes is left as it is.
pub fn seal(bytes: &mut [u8]) {
    let Some(end) = bytes.len().checked_sub(8) else {
        return;
    };
    let sum = checksum(&bytes[..end]);
    bytes[end..].copy_from_slice(&sum.to_le_bytes());
}

fn header_size(name: &str) -> usize {
    (FIXED_HEADER + name.len()).div_ceil(8) * 8
}

pub(crate) fn encode(c: &Contents) -> Vec<u8> {
    let h = &c.header;
    let mut v: Vec<u8> = Vec::with_capacity(
        header_size(&h.catalog_name)
            + c.stars.len() * STAR_BYTES
            + 4 * (c.band_starts.len() + c.cell_starts.len())
            + c.slots.len() * SLOT_BYTES
            + 32,
    );
    v.extend_from_slice(&MAGIC);
    v.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    v.extend_from_slice(&(header_size(&h.catalog_name) as u32).to_le_bytes());
    let (rra, rdec, rrad) = match h.region {
        Some(r) => (r.ra_deg, r.dec_deg, r.radius_deg),
        None => (0.0, 0.0, 180.0),
    };
    for x in [
        h.fov_min_deg,
        h.fov_max_deg,
        h.mag_limit,
        h.epoch_jyear,
        rra,
        rdec,
        rrad,
        h.cell_deg,
    ] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v.extend_from_slice(&h.pattern_bins.to_le_bytes());
    v.extend_from_slice(&h.scales.to_le_bytes());
    v.extend_from_slice(&(c.stars.len() as u64).to_le_bytes());
    v.extend_from_slice(&(c.band_starts.len() as u32 - 1).to_le_bytes());
    v.extend_from_slice(&0u32.to_le_bytes());
    v.extend_from_slice(&(c.cell_starts.len() as u64 - 1).to_le_bytes());
    v.extend_from_slice(&(c.slots.len() as u64).to_le_bytes());
    v.extend_from_slice(&h.pattern_count.to_le_bytes());
    v.extend_from_slice(&h.catalog_star_count.to_le_bytes());
    v.extend_from_slice(&(h.catalog_name.len() as u32).to_le_bytes());
    v.extend_from_slice(&0u32.to_le_bytes());
    debug_assert_eq!(v.len(), FIXED_HEADER);
    v.extend_from_slice(h.catalog_name.as_bytes());
    pad8(&mut v);
    for (d, mag, id) in &c.stars {
        for x in [d.x, d.y, d.z] {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v.extend_from_slice(&mag.to_le_bytes());
        v.extend_from_slice(&0u32.to_le_bytes());
        v.extend_from_slice(&id.to_le_bytes());
    }
    for x in &c.band_starts {
        v.extend_from_slice(&x.to_le_bytes());
    }
    pad8(&mut v);
    for x in &c.cell_starts {
        v.extend_from_slice(&x.to_le_bytes());
    }
    pad8(&mut v);
    for s in &c.slots {
        for x in s.stars {
            v.extend_from_slice(&x.to_le_bytes());
        }
        for x in s.ratios {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v.extend_from_slice(&0u16.to_le_bytes());
    }
    pad8(&mut v);
    let sum = checksum(&v);
    v.extend_from_slice(&sum.to_le_bytes());
    v
}

enum Backing {
    Mapped(memmap2::Mmap),
    Owned(Vec<u8>),
}

impl Backing {
    fn bytes(&self) -> &[u8] {
        match self {
            Self::Mapped(m) => m,
            Self::Owned(v) => v,
        }
    }
}

/// A pattern database, memory-mapped from its file or held in memory.
pub struct Database {
    backing: Backing,
    path: PathBuf,
    header: DbHeader,
    layout: CellLayout,
    stars_at: usize,
    bands_at: usize,
    cells_at: usize,
    slots_at: usize,
}

impl std::fmt::Debug for Database {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Database")
            .field("path", &self.path)
            .field("header", &self.header)
            .finish()
    }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}
fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

impl Database {
    /// Opens and checks the database file at `path`, memory-mapped.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LisError> {
        let path = path.as_ref();
        let io = |source| LisError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        // SAFETY: the map is read-only; the file is not expected to change while navcal
        // runs (a concurrent writer replaces it by rename, which leaves this map intact),
        // and every read goes through bounds-checked slices of the checked layout.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        Self::parse(Backing::Mapped(map), path.to_path_buf())
    }

    /// A database from its encoded bytes (`label` names it in errors).
    pub fn from_bytes(bytes: Vec<u8>, label: impl Into<PathBuf>) -> Result<Self, LisError> {
        Self::parse(Backing::Owned(bytes), label.into())
    }

    pub(crate) fn from_contents(c: &Contents, label: &str) -> Result<Self, LisError> {
        Self::from_bytes(encode(c), label)
    }

    /// Writes the database to `path` (through a temporary file renamed into place).
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), LisError> {
        let path = path.as_ref();
        let io = |source| LisError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let written =
            std::fs::write(&tmp, self.backing.bytes()).and_then(|()| std::fs::rename(&tmp, path));
        if written.is_err() {
            // Never leave the partial file behind (the CLI uses navcal-io's atomic writer).
            let _ = std::fs::remove_file(&tmp);
        }
        written.map_err(io)
    }

    /// The encoded bytes.
    pub fn bytes(&self) -> &[u8] {
        self.backing.bytes()
    }

    pub fn header(&self) -> &DbHeader {
        &self.header
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn parse(backing: Backing, path: PathBuf) -> Result<Self, LisError> {
        let label = path.clone();
        let bad = |message: String| LisError::Format {
            path: label.clone(),
            message,
        };
        let b = backing.bytes();
        let (header, hsize) = read_header(b).map_err(bad)?;
        let sections = locate_sections(b, hsize, &header).map_err(bad)?;
        check_build_params(&header).map_err(bad)?;
        let layout = CellLayout::new(header.cell_deg);
        if layout.band_count != header.band_count
            || layout.bins.iter().map(|&n| u64::from(n)).sum::<u64>() != header.cell_count
        {
            return Err(bad("the cell layout does not match the header".into()));
        }
        let db = Self {
            backing,
            path,
            header,
            layout,
            stars_at: sections.stars_at,
            bands_at: sections.bands_at,
            cells_at: sections.cells_at,
            slots_at: sections.slots_at,
        };
        db.check_indexes().map_err(bad)?;
        Ok(db)
    }

    /// The band table indexes the cell table, the cell table the star table, the slots the
    /// star table: checked once so that no look-up can go out.
    fn check_indexes(&self) -> Result<(), String> {
        let h = &self.header;
        let (star_count, cell_count) = (h.star_count, h.cell_count);
        let mut first = 0u64;
        for (band, &bins) in self.layout.bins.iter().enumerate() {
            if u64::from(self.band_start(band as u32)) != first {
                return Err("the band index does not match the cell layout".into());
            }
            first += u64::from(bins);
        }
        if u64::from(self.band_start(h.band_count)) != cell_count {
            return Err("the band index does not match the cell layout".into());
        }
        let mut prev = 0;
        for k in 0..=cell_count as usize {
            let s = self.cell_start(k);
            if s < prev || u64::from(s) > star_count {
                return Err("the cell index is out of order".into());
            }
            prev = s;
        }
        for k in 0..h.slot_count {
            let slot = self.slot(k);
            if slot.stars[0] != EMPTY && slot.stars.iter().any(|&i| u64::from(i) >= star_count) {
                return Err(format!(
                    "pattern slot {k} names a star beyond the {star_count} of the star table"
                ));
            }
        }
        Ok(())
    }

    fn bytes_slice(&self) -> &[u8] {
        self.backing.bytes()
    }

    pub(crate) fn star(&self, i: u32) -> Vector3<f64> {
        let b = self.bytes_slice();
        let at = self.stars_at + i as usize * STAR_BYTES;
        Vector3::new(f64_at(b, at), f64_at(b, at + 8), f64_at(b, at + 16))
    }

    /// The star-table entry `i`: direction (ICRS, at the build epoch), magnitude, catalog id.
    pub fn star_entry(&self, i: u32) -> (Vector3<f64>, f64, u64) {
        let b = self.bytes_slice();
        let at = self.stars_at + i as usize * STAR_BYTES;
        let mag = f32::from_le_bytes(b[at + 24..at + 28].try_into().unwrap());
        (self.star(i), f64::from(mag), u64_at(b, at + 32))
    }

    fn band_start(&self, band: u32) -> u32 {
        u32_at(self.bytes_slice(), self.bands_at + 4 * band as usize)
    }

    fn cell_start(&self, cell: usize) -> u32 {
        u32_at(self.bytes_slice(), self.cells_at + 4 * cell)
    }

    /// Calls `f(index, direction)` for every star-table star within `radius` rad of `c`.
    pub(crate) fn cone(&self, c: &Vector3<f64>, radius: f64, mut f: impl FnMut(u32, Vector3<f64>)) {
        let cos_r = radius.cos();
        self.layout.cells_of_cone(c, radius, |band, bin| {
            let cell = (self.band_start(band) + bin) as usize;
            for i in self.cell_start(cell)..self.cell_start(cell + 1) {
                let v = self.star(i);
                if v.dot(c) >= cos_r {
                    f(i, v);
                }
            }
        });
    }

    pub(crate) fn slot(&self, k: u64) -> Slot {
        let b = self.bytes_slice();
        let at = self.slots_at + k as usize * SLOT_BYTES;
        Slot {
            stars: std::array::from_fn(|j| u32_at(b, at + 4 * j)),
            ratios: std::array::from_fn(|j| {
                u16::from_le_bytes(b[at + 16 + 2 * j..at + 18 + 2 * j].try_into().unwrap())
            }),
        }
    }

    pub(crate) fn slot_count(&self) -> u64 {
        self.header.slot_count
    }
}

/// The header of the file `b` and its size in bytes, after the magic, the version and the
/// header's own size are checked.
fn read_header(b: &[u8]) -> Result<(DbHeader, usize), String> {
    if b.len() < 8 || b[..8] != MAGIC {
        return Err(
            "it does not start with the magic \"NAVCLIS\" (not a database built by `navcal lis-db build`)"
                .into(),
        );
    }
    if b.len() < FIXED_HEADER + 8 {
        return Err(format!(
            "truncated: {} bytes, shorter than the header",
            b.len()
        ));
    }
    let version = u32_at(b, 8);
    if version != FORMAT_VERSION {
        return Err(format!(
            "format version {version}, this navcal reads version {FORMAT_VERSION}: rebuild it with `navcal lis-db build`"
        ));
    }
    let hsize = u32_at(b, 12) as usize;
    let name_len = u32_at(b, 136) as usize;
    if hsize != header_size_len(name_len) || hsize > b.len() {
        return Err(format!("header size {hsize} does not fit the file"));
    }
    let header = DbHeader {
        version,
        fov_min_deg: f64_at(b, 16),
        fov_max_deg: f64_at(b, 24),
        mag_limit: f64_at(b, 32),
        epoch_jyear: f64_at(b, 40),
        region: {
            let r = f64_at(b, 64);
            (r < 180.0).then(|| Region {
                ra_deg: f64_at(b, 48),
                dec_deg: f64_at(b, 56),
                radius_deg: r,
            })
        },
        cell_deg: f64_at(b, 72),
        pattern_bins: u32_at(b, 80),
        scales: u32_at(b, 84),
        star_count: u64_at(b, 88),
        band_count: u32_at(b, 96),
        cell_count: u64_at(b, 104),
        slot_count: u64_at(b, 112),
        pattern_count: u64_at(b, 120),
        catalog_star_count: u64_at(b, 128),
        catalog_name: String::from_utf8_lossy(&b[FIXED_HEADER..FIXED_HEADER + name_len])
            .into_owned(),
    };
    Ok((header, hsize))
}

/// Where the sections of the file `b` start, when the header's counts fit its size exactly
/// and its checksum holds.
fn locate_sections(b: &[u8], hsize: usize, h: &DbHeader) -> Result<Sections, String> {
    let (star_count, band_count, cell_count, slot_count) =
        (h.star_count, h.band_count, h.cell_count, h.slot_count);
    let Some(sections) = Sections::of(hsize, star_count, band_count, cell_count, slot_count)
        .filter(|s| s.end.checked_add(8) == Some(b.len()))
    else {
        return Err(format!(
            "truncated or padded: the header's section sizes ({star_count} stars, \
             {band_count} bands, {cell_count} cells, {slot_count} slots) do not fit the \
             file's {} bytes",
            b.len()
        ));
    };
    let stored = u64_at(b, sections.end);
    if checksum(&b[..sections.end]) != stored {
        return Err(
            "checksum mismatch: the file is corrupt (rebuild it with `navcal lis-db build`)".into(),
        );
    }
    Ok(sections)
}

/// Refuses build parameters outside the ranges `build_database` makes: a cell size outside
/// them would make the cell layout as large as the header asks (billions of bands).
fn check_build_params(header: &DbHeader) -> Result<(), String> {
    let ok_params = header.fov_min_deg > 0.0
        && header.fov_min_deg <= header.fov_max_deg
        && header.fov_max_deg <= 60.0
        && (MIN_CELL_DEG..=MAX_CELL_DEG).contains(&header.cell_deg)
        && (2..=255).contains(&header.pattern_bins)
        && header.slot_count > 0;
    if ok_params {
        Ok(())
    } else {
        Err("invalid build parameters in the header".into())
    }
}

/// Where each section of a file starts, from the header's counts (`None`: the counts
/// overflow, so they cannot fit any file).
struct Sections {
    stars_at: usize,
    bands_at: usize,
    cells_at: usize,
    slots_at: usize,
    end: usize,
}

impl Sections {
    fn of(header: usize, stars: u64, bands: u32, cells: u64, slots: u64) -> Option<Self> {
        let size = |count: u64, bytes: usize| usize::try_from(count).ok()?.checked_mul(bytes);
        let a8 = |x: usize| x.checked_next_multiple_of(8);
        let stars_at = header;
        let bands_at = stars_at.checked_add(size(stars, STAR_BYTES)?)?;
        let cells_at = a8(bands_at.checked_add(size(u64::from(bands) + 1, 4)?)?)?;
        let slots_at = a8(cells_at.checked_add(size(cells.checked_add(1)?, 4)?)?)?;
        let end = a8(slots_at.checked_add(size(slots, SLOT_BYTES)?)?)?;
        Some(Self {
            stars_at,
            bands_at,
            cells_at,
            slots_at,
            end,
        })
    }
}

fn header_size_len(name_len: usize) -> usize {
    (FIXED_HEADER + name_len).div_ceil(8) * 8
}
