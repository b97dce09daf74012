//! LAS and LAZ as a [`PointSource`].
//!
//! Uncompressed LAS is read in big slabs straight from the file and decoded by
//! [`las_records`](super::las_records); the point count is checked against the file size before
//! any point is read. LAZ goes through the `laz` crate's decompressor into the same raw layout and
//! the same decoder. The `laz` decoder trusts its input in places (chunk-table sizes become
//! allocations, a short chunk table is indexed without a check), so we check the chunk table's size
//! first and run the decoder under `catch_unwind`, turning a decoder panic into `Corrupt`.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::las_header::{LasHeader, read_header};
use super::las_records::{Layout, decode, raw_min_max};
use super::source::{Counted, PointSource, SourceInfo, check_finite, prepare};
use super::{Attributes, Format, IoError};
use crate::cloud::{Bounds, PointCloud};

/// Largest slab read at once, whatever the record length.
const SLAB_BYTES: usize = 8 << 20;

type LazDecoder = laz::LasZipDecompressor<'static, BufReader<Counted<LazTail>>>;

enum Body {
    Plain { file: File },
    Laz { decoder: Box<LazDecoder>, pos: Arc<AtomicU64> },
}

struct LasSource {
    info: SourceInfo,
    header: LasHeader,
    layout: Layout,
    body: Body,
    next: u64,
    buf: Vec<u8>,
    failed: bool,
}

static DECODER_PANICS: AtomicU64 = AtomicU64::new(0);

/// How many panics inside third-party decoders (`laz`, `e57`) were caught and reported as
/// [`IoError::Corrupt`] since the process started. A diagnostic for the fuzzing harness.
pub fn decoder_panics_caught() -> u64 {
    DECODER_PANICS.load(Ordering::Relaxed)
}

pub(crate) fn note_decoder_panic() {
    DECODER_PANICS.fetch_add(1, Ordering::Relaxed);
}

pub(crate) fn open(mut file: File, len: u64) -> Result<Box<dyn PointSource>, IoError> {
    let header = read_header(&mut file, len)?;
    let fmt = header.file_format();
    let f = header.format_id;
    let attributes = Attributes {
        intensity: true,
        rgb: matches!(f, 2 | 3 | 5 | 7 | 8 | 10),
        normals: false,
        gps_time: !matches!(f, 0 | 2),
    };
    let info = SourceInfo {
        format: fmt,
        format_version: Some(format!("{}.{}", header.version.0, header.version.1)),
        declared_points: Some(header.declared),
        attributes,
        crs: header.crs.clone(),
        point_format: Some(f),
        scale: Some(header.scale),
        offset: Some(header.offset),
        bytes_total: len,
    };
    let layout = Layout::new(f, header.record_len);
    let body = if header.compressed {
        open_laz(file, len, &header)?
    } else {
        let rl = u64::from(header.record_len);
        let found = len.saturating_sub(header.offset_to_points) / rl;
        if found < header.declared {
            return Err(IoError::CountMismatch { declared: header.declared, found });
        }
        file.seek(SeekFrom::Start(header.offset_to_points))?;
        Body::Plain { file }
    };
    Ok(Box::new(LasSource { info, header, layout, body, next: 0, buf: Vec::new(), failed: false }))
}

fn open_laz(mut file: File, len: u64, header: &LasHeader) -> Result<Body, IoError> {
    let fmt = Format::Laz;
    let raw_vlr = header
        .laszip_vlr
        .as_ref()
        .ok_or_else(|| IoError::corrupt(fmt, "the point format is marked compressed but there is no LASzip VLR"))?;
    let vlr = laz::LazVlr::from_buffer(raw_vlr).map_err(|e| IoError::corrupt(fmt, format!("the LASzip VLR is invalid: {e}")))?;
    if vlr.items_size() != u64::from(header.record_len) {
        return Err(IoError::corrupt(
            fmt,
            format!("the LASzip VLR describes {}-byte points but the header says {}", vlr.items_size(), header.record_len),
        ));
    }
    let table_ok = check_chunk_table(&mut file, len, header)?;
    if !table_ok && vlr.uses_variable_size_chunks() {
        return Err(IoError::truncated(fmt, "the LAZ chunk table is missing, and this file's variable-size chunks need it"));
    }
    let start = header.offset_to_points;
    file.seek(SeekFrom::Start(start))?;
    let tail = LazTail { file, len, start, patch: !table_ok, pos: start };
    let (counted, pos) = Counted::new(tail);
    pos.store(start, Ordering::Relaxed);
    let reader = BufReader::with_capacity(1 << 16, counted);
    let made = catch_unwind(AssertUnwindSafe(|| laz::LasZipDecompressor::new(reader, vlr)));
    match made {
        Ok(Ok(d)) => Ok(Body::Laz { decoder: Box::new(d), pos }),
        Ok(Err(e)) => Err(laz_error(e, "the LAZ chunk table")),
        Err(_) => {
            note_decoder_panic();
            Err(IoError::corrupt(fmt, "the LAZ decoder failed on the chunk table"))
        }
    }
}

fn laz_error(e: laz::LasZipError, what: &str) -> IoError {
    match e {
        laz::LasZipError::IoError(io) => IoError::from_read(Format::Laz, what, io),
        other => IoError::corrupt(Format::Laz, format!("{what}: {other}")),
    }
}

/// The chunk table's entry count becomes an allocation inside `laz`; refuse counts the file cannot
/// hold (every chunk takes at least one byte and one point) before `laz` sees them. Returns whether
/// a table is present (false for a file cut before its table, i.e. a truncated upload).
fn check_chunk_table(file: &mut File, len: u64, header: &LasHeader) -> Result<bool, IoError> {
    let start = header.offset_to_points;
    if start + 8 > len {
        return Err(IoError::truncated(Format::Laz, "the file ends before the compressed point data"));
    }
    let mut b8 = [0u8; 8];
    file.seek(SeekFrom::Start(start))?;
    file.read_exact(&mut b8)?;
    let mut table = i64::from_le_bytes(b8);
    if table <= start as i64 {
        // laz then looks for the offset in the last 8 bytes of the file
        file.seek(SeekFrom::Start(len - 8))?;
        file.read_exact(&mut b8)?;
        table = i64::from_le_bytes(b8);
        if table <= start as i64 {
            return Ok(false);
        }
    }
    let table = table as u64;
    if table.checked_add(8).is_none_or(|e| e > len) {
        return Ok(false);
    }
    let mut b = [0u8; 8];
    file.seek(SeekFrom::Start(table))?;
    file.read_exact(&mut b)?;
    let chunks = u64::from(u32::from_le_bytes([b[4], b[5], b[6], b[7]]));
    let limit = (len - start).min(header.declared.saturating_add(1));
    if chunks > limit {
        return Err(IoError::corrupt(
            Format::Laz,
            format!("the LAZ chunk table claims {chunks} chunks, more than the file can hold ({limit})"),
        ));
    }
    Ok(true)
}

/// The file as `laz` sees it. When the chunk table is missing (a cut file), `laz`'s own fallback
/// fails before decoding anything, so we present an empty chunk table instead: the file grows by 8
/// virtual bytes (table version 0, zero chunks) and the table pointer at the start of the point
/// data points there. Fixed-size chunks decode sequentially without a table, so the points before
/// the cut are decoded and counted.
pub(crate) struct LazTail {
    file: File,
    len: u64,
    start: u64,
    patch: bool,
    pos: u64,
}

impl Read for LazTail {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if !self.patch {
            return self.file.read(buf);
        }
        let (p, start, len) = (self.pos, self.start, self.len);
        if p >= len + 8 {
            return Ok(0);
        }
        let n = if p >= len {
            let k = ((len + 8 - p) as usize).min(buf.len());
            buf[..k].fill(0);
            k
        } else if p >= start && p < start + 8 {
            let virt = len.to_le_bytes();
            let k = ((start + 8 - p) as usize).min(buf.len());
            let from = (p - start) as usize;
            buf[..k].copy_from_slice(&virt[from..from + k]);
            k
        } else {
            let lim = if p < start { start - p } else { len - p };
            let want = (lim as usize).min(buf.len());
            self.file.seek(SeekFrom::Start(p))?;
            self.file.read(&mut buf[..want])?
        };
        self.pos += n as u64;
        Ok(n)
    }
}

impl Seek for LazTail {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        if !self.patch {
            return self.file.seek(to);
        }
        let end = (self.len + 8) as i64;
        let p = match to {
            SeekFrom::Start(p) => p as i64,
            SeekFrom::End(d) => end + d,
            SeekFrom::Current(d) => self.pos as i64 + d,
        };
        if p < 0 {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "seek before the start"));
        }
        self.pos = p as u64;
        Ok(self.pos)
    }
}

impl LasSource {
    /// Reads the next `n` raw records into `self.buf`.
    fn fill(&mut self, max: usize) -> Result<usize, IoError> {
        if self.failed {
            return Err(IoError::corrupt(self.info.format, "reading was already stopped by an earlier error"));
        }
        let rl = self.layout.record_len;
        let left = self.header.declared - self.next;
        let n = (left.min(max as u64) as usize).min((SLAB_BYTES / rl).max(1));
        if n == 0 {
            return Ok(0);
        }
        self.buf.resize(n * rl, 0);
        let r = match &mut self.body {
            Body::Plain { file } => file.read_exact(&mut self.buf).map_err(|e| {
                // The size was checked at open: a short read now means the file shrank under us.
                IoError::from_read(Format::Las, "the point records", e)
            }),
            Body::Laz { decoder, .. } => {
                let mut done = 0usize;
                let buf = &mut self.buf;
                let res = catch_unwind(AssertUnwindSafe(|| {
                    for rec in buf.chunks_exact_mut(rl) {
                        decoder.decompress_one(rec)?;
                        done += 1;
                    }
                    Ok::<(), std::io::Error>(())
                }));
                match res {
                    Ok(Ok(())) => Ok(()),
                    Ok(Err(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                        Err(IoError::CountMismatch { declared: self.header.declared, found: self.next + done as u64 })
                    }
                    Ok(Err(e)) => Err(IoError::corrupt(
                        Format::Laz,
                        format!("the compressed data of point {} cannot be decoded: {e}", self.next + done as u64),
                    )),
                    Err(_) => {
                        note_decoder_panic();
                        Err(IoError::corrupt(
                            Format::Laz,
                            format!("the LAZ decoder failed on the compressed data near point {}", self.next + done as u64),
                        ))
                    }
                }
            }
        };
        if let Err(e) = r {
            self.failed = true;
            return Err(e);
        }
        Ok(n)
    }
}

impl PointSource for LasSource {
    fn summary_hint(&self) -> &SourceInfo {
        &self.info
    }

    fn read_chunk(&mut self, out: &mut PointCloud, max: usize) -> Result<usize, IoError> {
        prepare(out, &self.info.attributes);
        let n = self.fill(max)?;
        decode(&self.buf, &self.layout, &self.header.scale, &self.header.offset, out);
        check_finite(out, self.next)?;
        self.next += n as u64;
        Ok(n)
    }

    fn bytes_done(&self) -> u64 {
        match &self.body {
            Body::Plain { .. } => self.header.offset_to_points + self.next * self.layout.record_len as u64,
            Body::Laz { pos, .. } => pos.load(Ordering::Relaxed),
        }
    }

    fn scan_chunk(&mut self, _scratch: &mut PointCloud, max: usize, bounds: &mut Bounds) -> Result<usize, IoError> {
        let n = self.fill(max)?;
        if n > 0 {
            let mut lo = [i32::MAX; 3];
            let mut hi = [i32::MIN; 3];
            raw_min_max(&self.buf, self.layout.record_len, &mut lo, &mut hi);
            let (s, o) = (&self.header.scale, &self.header.offset);
            for i in 0..3 {
                // x = raw·scale + offset is monotonic in raw; a negative scale swaps the ends.
                let a = f64::from(lo[i]) * s[i] + o[i];
                let b = f64::from(hi[i]) * s[i] + o[i];
                bounds.min[i] = bounds.min[i].min(a.min(b));
                bounds.max[i] = bounds.max[i].max(a.max(b));
            }
        }
        self.next += n as u64;
        Ok(n)
    }
}
