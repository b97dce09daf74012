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
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use super::las_header::{LasHeader, read_header};
use super::laz_guard::{LazTail, check_chunk_table, check_layered_chunks};
use super::las_records::{Layout, decode, raw_min_max};
use super::source::{Counted, PointSource, SourceInfo, check_finite, prepare};
use super::{Attributes, Format, IoError};
use crate::cloud::{Bounds, PointCloud};

/// Largest slab read at once, whatever the record length.
const SLAB_BYTES: usize = 8 << 20;

type LazDecoder = laz::LasZipDecompressor<'static, BufReader<Counted<LazTail>>>;


enum Body {
    Plain { file: File },
    /// Decoded raw records arrive from a decoder thread; `slab`/`at` hold the current slab.
    Laz { rx: Receiver<Result<Vec<u8>, IoError>>, slab: Vec<u8>, at: usize, pos: Arc<AtomicU64> },
}

/// Stack of the LAZ decoder thread (virtual memory, committed only as touched).
///
/// `laz`'s GPS-time decoder for point formats 6–10 calls itself once per "switch sequence" code
/// it decodes, so a corrupt GPS layer recurses in proportion to its size: an 11 KB layer of 0xFF
/// bytes reaches ~1.2 GB of stack. A stack overflow aborts the process and cannot be caught.
/// Hence: [`scan_file`](super::scan_file) (the upload path) does not decode that layer at all
/// (`laz`'s selective decompression), and full reads run here on a 2 GiB stack, which covers
/// corrupt layers up to ~18 KB. **Known limit:** a crafted format 6–10 LAZ with a larger corrupt
/// GPS layer can still abort a process calling `read_file`/`convert_to_laz`/`open_source` on it;
/// run those on untrusted files in a child process.
const LAZ_STACK: usize = 2 << 30;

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

pub(crate) fn open(mut file: File, len: u64, scan_only: bool) -> Result<Box<dyn PointSource>, IoError> {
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
        open_laz(file, len, &header, scan_only)?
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

fn open_laz(mut file: File, len: u64, header: &LasHeader, scan_only: bool) -> Result<Body, IoError> {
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
    let complete = check_layered_chunks(&mut file, len, header, raw_vlr, &vlr)?;
    if !table_ok && vlr.uses_variable_size_chunks() {
        return Err(IoError::truncated(fmt, "the LAZ chunk table is missing, and this file's variable-size chunks need it"));
    }
    let start = header.offset_to_points;
    file.seek(SeekFrom::Start(start))?;
    let tail = LazTail { file, len, start, patch: !table_ok, pos: start };
    let (counted, pos) = Counted::new(tail);
    pos.store(start, Ordering::Relaxed);
    let reader = BufReader::with_capacity(1 << 16, counted);
    let selection = if scan_only {
        laz::DecompressionSelection::all().skip_gps_time()
    } else {
        laz::DecompressionSelection::all()
    };
    let made = catch_unwind(AssertUnwindSafe(|| laz::LasZipDecompressor::selective(reader, vlr, selection)));
    let decoder = match made {
        Ok(Ok(d)) => d,
        Ok(Err(e)) => return Err(laz_error(e, "the LAZ chunk table")),
        Err(_) => {
            note_decoder_panic();
            return Err(IoError::corrupt(fmt, "the LAZ decoder failed on the chunk table"));
        }
    };
    let (tx, rx) = sync_channel(2);
    let (declared, rl) = (header.declared, usize::from(header.record_len));
    std::thread::Builder::new()
        .name("laz-decoder".into())
        .stack_size(LAZ_STACK)
        .spawn(move || decode_all(decoder, declared, rl, complete, &tx))?;
    Ok(Body::Laz { rx, slab: Vec::new(), at: 0, pos })
}

/// The decoder thread: decodes every declared record in slabs, sending each; on failure sends the
/// error and stops. Stops early when the receiver is dropped.
fn decode_all(mut decoder: LazDecoder, declared: u64, rl: usize, complete: bool, tx: &SyncSender<Result<Vec<u8>, IoError>>) {
    let per_slab = (SLAB_BYTES / rl).max(1) as u64;
    let mut done = 0u64;
    while done < declared {
        let n = (declared - done).min(per_slab) as usize;
        let mut buf = vec![0u8; n * rl];
        let mut k = 0usize;
        let res = catch_unwind(AssertUnwindSafe(|| {
            for rec in buf.chunks_exact_mut(rl) {
                decoder.decompress_one(rec)?;
                k += 1;
            }
            Ok::<(), std::io::Error>(())
        }));
        let err = match res {
            Ok(Ok(())) => None,
            Ok(Err(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof && !complete => {
                Some(IoError::CountMismatch { declared, found: done + k as u64 })
            }
            Ok(Err(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => Some(IoError::corrupt(
                Format::Laz,
                format!("the compressed data of point {} ends early although the file is complete (corrupt layer)", done + k as u64),
            )),
            Ok(Err(e)) => Some(IoError::corrupt(
                Format::Laz,
                format!("the compressed data of point {} cannot be decoded: {e}", done + k as u64),
            )),
            Err(_) => {
                note_decoder_panic();
                Some(IoError::corrupt(Format::Laz, format!("the LAZ decoder failed on the compressed data near point {}", done + k as u64)))
            }
        };
        if let Some(e) = err {
            let _ = tx.send(Err(e));
            return;
        }
        if tx.send(Ok(buf)).is_err() {
            return;
        }
        done += n as u64;
    }
}

fn laz_error(e: laz::LasZipError, what: &str) -> IoError {
    match e {
        laz::LasZipError::IoError(io) => IoError::from_read(Format::Laz, what, io),
        other => IoError::corrupt(Format::Laz, format!("{what}: {other}")),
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
            Body::Laz { rx, slab, at, .. } => {
                let mut got = 0usize;
                let want = n * rl;
                let mut r = Ok(());
                while got < want {
                    if *at >= slab.len() {
                        match rx.recv() {
                            Ok(Ok(b)) => {
                                *slab = b;
                                *at = 0;
                                continue;
                            }
                            Ok(Err(e)) => {
                                r = Err(e);
                                break;
                            }
                            Err(_) => {
                                r = Err(IoError::corrupt(Format::Laz, "the LAZ decoder stopped early"));
                                break;
                            }
                        }
                    }
                    let k = (want - got).min(slab.len() - *at);
                    self.buf[got..got + k].copy_from_slice(&slab[*at..*at + k]);
                    got += k;
                    *at += k;
                }
                r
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
