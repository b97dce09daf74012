//! LAS header and (E)VLR parsing, written defensively.
//!
//! We parse the fixed header and walk the VLRs ourselves rather than calling `las::Header::new`,
//! because that trusts the file: an EVLR's 64-bit length becomes an allocation, and
//! `offset + count × record length` can overflow. Here every length is checked against the file
//! size before anything is read, and only the records we use (LASzip, WKT, GeoKeyDirectory) are kept.

use std::io::{Read, Seek, SeekFrom};

use super::{CrsInfo, Format, IoError};

/// The parts of a LAS header the readers use.
#[derive(Debug, Clone)]
pub(crate) struct LasHeader {
    pub version: (u8, u8),
    pub offset_to_points: u64,
    /// Point data record format 0–10.
    pub format_id: u8,
    pub compressed: bool,
    pub record_len: u16,
    pub declared: u64,
    pub scale: [f64; 3],
    pub offset: [f64; 3],
    pub crs: Option<CrsInfo>,
    /// Payload of the LASzip VLR.
    pub laszip_vlr: Option<Vec<u8>>,
}

impl LasHeader {
    pub(crate) fn file_format(&self) -> Format {
        if self.compressed { Format::Laz } else { Format::Las }
    }
}

/// Smallest record length of each point format (0–10).
pub(crate) const MIN_RECORD_LEN: [u16; 11] = [20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67];

/// Largest (E)VLR payload we load into memory; larger ones are skipped (never CRS in practice).
const MAX_KEPT_PAYLOAD: u64 = 16 << 20;

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}
fn le_f64(b: &[u8], at: usize) -> f64 {
    f64::from_bits(le_u64(b, at))
}

/// Reads and checks the header and the (E)VLRs we need. `r` may be anywhere; it is left anywhere.
pub(crate) fn read_header<R: Read + Seek>(r: &mut R, file_len: u64) -> Result<LasHeader, IoError> {
    let mut fmt = Format::Las;
    let mut h = [0u8; 375];
    let have = (file_len.min(375)) as usize;
    r.seek(SeekFrom::Start(0))?;
    r.read_exact(&mut h[..have]).map_err(|e| IoError::from_read(fmt, "the header", e))?;
    if have < 227 {
        return Err(IoError::truncated(fmt, format!("the file is {file_len} bytes, shorter than a 227-byte LAS header")));
    }
    if &h[..4] != b"LASF" {
        return Err(IoError::corrupt(fmt, "the file does not start with the LAS signature \"LASF\""));
    }
    let pf_byte = h[104];
    let compressed = pf_byte & 0xC0 != 0;
    if compressed {
        fmt = Format::Laz;
    }
    let version = (h[24], h[25]);
    if version.0 != 1 || version.1 > 4 {
        return Err(IoError::Unsupported(format!("LAS version {}.{} (we read 1.0 to 1.4)", version.0, version.1)));
    }
    let header_size = le_u16(&h, 94);
    let min_header = match version.1 {
        0..=2 => 227,
        3 => 235,
        _ => 375,
    };
    if header_size < 227 {
        return Err(IoError::corrupt(fmt, format!("the header size field is {header_size}, below the 227 bytes every LAS header has")));
    }
    if u64::from(header_size) > file_len {
        return Err(IoError::truncated(fmt, format!("the header declares {header_size} bytes but the file has {file_len}")));
    }
    let offset_to_points = u64::from(le_u32(&h, 96));
    if offset_to_points < u64::from(header_size) {
        return Err(IoError::corrupt(
            fmt,
            format!("the offset to point data ({offset_to_points}) lies inside the {header_size}-byte header"),
        ));
    }
    let n_vlrs = le_u32(&h, 100);
    let format_id = pf_byte & 0x3F;
    if format_id > 10 {
        return Err(IoError::Unsupported(format!("LAS point data record format {format_id} (we read 0 to 10)")));
    }
    let record_len = le_u16(&h, 105);
    let min_len = MIN_RECORD_LEN[format_id as usize];
    if record_len < min_len {
        return Err(IoError::corrupt(
            fmt,
            format!("point format {format_id} needs at least {min_len} bytes per record, the header says {record_len}"),
        ));
    }
    let legacy = u64::from(le_u32(&h, 107));
    let read_f = |at: usize| [le_f64(&h, at), le_f64(&h, at + 8), le_f64(&h, at + 16)];
    let scale = read_f(131);
    let offset = read_f(155);
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        if !(scale[i].is_finite() && scale[i] != 0.0) {
            return Err(IoError::corrupt(fmt, format!("the {axis} scale factor is {}, it must be a non-zero number", scale[i])));
        }
        if !offset[i].is_finite() {
            return Err(IoError::corrupt(fmt, format!("the {axis} offset is {}, it must be a finite number", offset[i])));
        }
        // Every i32 must map to a finite coordinate, so decoded points can never be NaN/inf.
        if !(scale[i].abs() * 2_147_483_648.0 + offset[i].abs()).is_finite() {
            return Err(IoError::corrupt(fmt, format!("the {axis} scale factor {} is too large", scale[i])));
        }
    }
    let mut declared = legacy;
    let mut evlrs = None;
    if version.1 >= 4 && header_size >= min_header {
        let n64 = le_u64(&h, 247);
        if legacy == 0 {
            declared = n64;
        } else if legacy != n64 {
            return Err(IoError::corrupt(
                fmt,
                format!("the header's two point counts disagree: the legacy field says {legacy}, the LAS 1.4 field {n64}"),
            ));
        }
        let count = le_u32(&h, 243);
        let start = le_u64(&h, 235);
        if count > 0 && start > 0 {
            evlrs = Some((start, count));
        }
    }

    let mut header = LasHeader {
        version,
        offset_to_points,
        format_id,
        compressed,
        record_len,
        declared,
        scale,
        offset,
        crs: None,
        laszip_vlr: None,
    };
    let mut wkt = None;
    let mut geokeys = None;

    // VLRs: 54-byte headers back to back from the end of the header to the point data.
    let mut pos = u64::from(header_size);
    for i in 0..n_vlrs {
        if pos + 54 > offset_to_points {
            return Err(IoError::corrupt(
                fmt,
                format!("the header declares {n_vlrs} VLRs but VLR {i} would start past the point data at byte {offset_to_points}"),
            ));
        }
        if pos + 54 > file_len {
            return Err(IoError::truncated(fmt, format!("the file ends inside VLR {i}")));
        }
        let mut vh = [0u8; 54];
        r.seek(SeekFrom::Start(pos))?;
        r.read_exact(&mut vh).map_err(|e| IoError::from_read(fmt, "a VLR header", e))?;
        let len = u64::from(le_u16(&vh, 20));
        let data_at = pos + 54;
        if data_at + len > offset_to_points {
            return Err(IoError::corrupt(fmt, format!("VLR {i} ({len} bytes) runs past the start of point data")));
        }
        if data_at + len > file_len {
            return Err(IoError::truncated(fmt, format!("the file ends inside VLR {i}")));
        }
        keep_record(r, &vh[2..18], le_u16(&vh, 18), data_at, len, &mut header.laszip_vlr, &mut wkt, &mut geokeys, fmt)?;
        pos = data_at + len;
    }

    // EVLRs (1.4): 60-byte headers with 64-bit lengths, after the points.
    if let Some((start, count)) = evlrs {
        let mut pos = start;
        for i in 0..count {
            if pos.checked_add(60).is_none_or(|e| e > file_len) {
                // A missing EVLR is only a problem if we needed it; the point checks come first
                // and give the more useful message for truncated files.
                let _ = i;
                break;
            }
            let mut vh = [0u8; 60];
            r.seek(SeekFrom::Start(pos))?;
            r.read_exact(&mut vh).map_err(|e| IoError::from_read(fmt, "an EVLR header", e))?;
            let len = le_u64(&vh, 20);
            let data_at = pos + 60;
            if data_at.checked_add(len).is_none_or(|e| e > file_len) {
                break;
            }
            keep_record(r, &vh[2..18], le_u16(&vh, 18), data_at, len, &mut header.laszip_vlr, &mut wkt, &mut geokeys, fmt)?;
            pos = data_at + len;
        }
    }
    header.crs = wkt.map(CrsInfo::Wkt).or_else(|| geokeys.as_deref().and_then(epsg_from_geokeys).map(CrsInfo::Epsg));
    Ok(header)
}

#[allow(clippy::too_many_arguments)]
fn keep_record<R: Read + Seek>(
    r: &mut R,
    user_id: &[u8],
    record_id: u16,
    data_at: u64,
    len: u64,
    laszip: &mut Option<Vec<u8>>,
    wkt: &mut Option<String>,
    geokeys: &mut Option<Vec<u8>>,
    fmt: Format,
) -> Result<(), IoError> {
    let uid = user_id.split(|&b| b == 0).next().unwrap_or(&[]);
    let wanted = matches!((uid, record_id), (b"laszip encoded", 22204) | (b"LASF_Projection", 2112) | (b"LASF_Projection", 34735));
    if !wanted || len > MAX_KEPT_PAYLOAD {
        return Ok(());
    }
    let mut data = vec![0u8; len as usize];
    r.seek(SeekFrom::Start(data_at))?;
    r.read_exact(&mut data).map_err(|e| IoError::from_read(fmt, "a VLR", e))?;
    match record_id {
        22204 => *laszip = Some(data),
        2112 => {
            let text = String::from_utf8_lossy(&data).trim_end_matches('\0').trim().to_string();
            if !text.is_empty() {
                *wkt = Some(text);
            }
        }
        _ => *geokeys = Some(data),
    }
    Ok(())
}

/// EPSG code from a GeoKeyDirectoryTag: ProjectedCSTypeGeoKey (3072) if set, else
/// GeographicTypeGeoKey (2048). Values 0 and 32767 ("user-defined") are not codes.
pub(crate) fn epsg_from_geokeys(data: &[u8]) -> Option<u32> {
    let words: Vec<u16> = data.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
    let n = usize::from(*words.get(3)?);
    let mut projected = None;
    let mut geographic = None;
    for k in 0..n {
        let e = words.get(4 + 4 * k..8 + 4 * k)?;
        let (key, location, value) = (e[0], e[1], e[3]);
        if location != 0 || value == 0 || value == 32767 {
            continue;
        }
        match key {
            3072 => projected = Some(u32::from(value)),
            2048 => geographic = Some(u32::from(value)),
            _ => {}
        }
    }
    projected.or(geographic)
}
