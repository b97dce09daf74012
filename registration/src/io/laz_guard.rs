//! Checks on LAZ data before the `laz` crate sees it, for the places where `laz` trusts the file.
//!
//! - The chunk table's entry count becomes a `Vec::with_capacity` inside `laz`.
//! - In layered chunks (LAS 1.4 point formats 6–10), each layer's byte size becomes a
//!   zero-filled `Vec` before the bytes are read: a 6 KB file claiming 4 GB layers made `laz`
//!   write 6 GB of zeros. We walk the chunk headers (they are self-describing) and refuse layers
//!   that do not fit in the file.
//! - A file cut before its chunk table makes `laz`'s own fallback fail before decoding anything;
//!   [`LazTail`] presents an empty table instead, so the points before the cut are counted.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

use super::las_header::LasHeader;
use super::{Format, IoError};

/// The chunk table's entry count becomes an allocation inside `laz`; refuse counts the file cannot
/// hold (every chunk takes at least one byte and one point) before `laz` sees them. Returns whether
/// a table is present (false for a file cut before its table, i.e. a truncated upload).
pub(crate) fn check_chunk_table(file: &mut File, len: u64, header: &LasHeader) -> Result<bool, IoError> {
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
    pub(crate) file: File,
    pub(crate) len: u64,
    pub(crate) start: u64,
    pub(crate) patch: bool,
    pub(crate) pos: u64,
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


/// Walks the layered chunks from the start of the point data: each is the first point raw, a u32
/// point count, one u32 size per layer, then the layers. Refuses layers that overrun the file
/// (`Truncated`) and counts that exceed the declared points (`Corrupt`). Point-wise chunks (formats
/// 0–5) are not layered and need no check. Returns true when the file is layered and every declared
/// point lies in a chunk whose layers are all present: a decoder running out of bytes then means
/// corrupt data, not a cut file.
pub(crate) fn check_layered_chunks(
    file: &mut File,
    len: u64,
    header: &LasHeader,
    raw_vlr: &[u8],
    vlr: &laz::LazVlr,
) -> Result<bool, IoError> {
    let fmt = Format::Laz;
    let compressor = raw_vlr.get(..2).map(|b| u16::from_le_bytes([b[0], b[1]]));
    if compressor != Some(3) {
        return Ok(false);
    }
    let words: u64 = vlr
        .items()
        .iter()
        .map(|it| match it.item_type() {
            laz::LazItemType::Point14 => 9,
            laz::LazItemType::RGB14 | laz::LazItemType::WavePacket14 => 1,
            laz::LazItemType::RGBNIR14 => 2,
            laz::LazItemType::Byte14(n) => u64::from(n),
            _ => 0,
        })
        .sum();
    let rl = u64::from(header.record_len);
    let head = rl + 4 + 4 * words;
    let mut pos = header.offset_to_points + 8;
    let mut left = header.declared;
    let mut sizes = vec![0u8; (4 * words) as usize];
    let mut chunk = 0u64;
    while left > 0 && pos + head <= len {
        let mut c = [0u8; 4];
        file.seek(SeekFrom::Start(pos + rl))?;
        file.read_exact(&mut c)?;
        file.read_exact(&mut sizes)?;
        let count = u64::from(u32::from_le_bytes(c));
        let total: u64 = sizes.chunks_exact(4).map(|w| u64::from(u32::from_le_bytes([w[0], w[1], w[2], w[3]]))).sum();
        let room = len - (pos + head);
        if total > room {
            return Err(IoError::truncated(
                fmt,
                format!("LAZ chunk {chunk} at byte {pos} declares {total} bytes of layers but only {room} remain"),
            ));
        }
        // The count includes the chunk's first (raw) point.
        if count > left {
            return Err(IoError::corrupt(fmt, format!("LAZ chunk {chunk} claims {count} points, more than the {left} left")));
        }
        left -= count;
        pos += head + total;
        chunk += 1;
    }
    Ok(left == 0)
}
