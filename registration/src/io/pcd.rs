//! PCD (Point Cloud Library) as a [`PointSource`]: `ascii`, `binary` and `binary_compressed`.
//!
//! Recognised fields: `x y z` (required), `normal_x normal_y normal_z`, `rgb` / `rgba` (a packed
//! 0xRRGGBB in the bits of a 4-byte float or uint, as PCL writes it), `intensity` (16-bit rules as
//! for PLY). Other fields are skipped, whatever their COUNT. `VIEWPOINT` is not applied (PCL does
//! not apply it on load either).
//!
//! NaN coordinates are refused with `NonFinite`, including the NaN "holes" PCL writes for organised
//! clouds: such files must be made dense (`removeNaNFromPointCloud`) first.
//!
//! `binary_compressed` stores each field's column LZF-compressed as one block, so it cannot be
//! streamed: the block is decompressed in memory, and files over
//! [`MAX_COMPRESSED_BODY`] uncompressed bytes are refused as `Unsupported`.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Point3;

use super::source::{Counted, IntensityStorage, PointSource, SourceInfo, check_finite, intensity16, prepare};
use super::text::{Lines, number};
use super::{Attributes, Format, IoError};
use crate::cloud::PointCloud;

const FMT: Format = Format::Pcd;
const SLAB_BYTES: usize = 8 << 20;
/// Largest uncompressed `binary_compressed` body accepted (1 GiB).
pub const MAX_COMPRESSED_BODY: u64 = 1 << 30;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    F,
    I,
    U,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: Kind,
    count: usize,
    /// Byte offset of this field in a binary record.
    at: usize,
}

impl Field {
    #[inline]
    fn decode(&self, b: &[u8]) -> f64 {
        macro_rules! g {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                <$t>::from_le_bytes(a) as f64
            }};
        }
        match (self.kind, self.size) {
            (Kind::F, 4) => g!(f32, 4),
            (Kind::F, _) => g!(f64, 8),
            (Kind::I, 1) => f64::from(b[0] as i8),
            (Kind::I, 2) => g!(i16, 2),
            (Kind::I, 4) => g!(i32, 4),
            (Kind::I, _) => g!(i64, 8),
            (Kind::U, 1) => f64::from(b[0]),
            (Kind::U, 2) => g!(u16, 2),
            (Kind::U, 4) => g!(u32, 4),
            (Kind::U, _) => g!(u64, 8),
        }
    }

    /// The packed colour: the field's 4 bytes as a little-endian u32.
    fn packed(&self, b: &[u8]) -> u32 {
        u32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Data {
    Ascii,
    Binary,
    Compressed,
}

#[derive(Debug, Default, Clone)]
struct Map {
    xyz: [usize; 3],
    normal: Option<[usize; 3]>,
    rgb: Option<usize>,
    intensity: Option<usize>,
}

enum Body {
    Ascii(Lines<BufReader<Counted<File>>>),
    Binary(BufReader<Counted<File>>),
    /// Decompressed column-major body.
    Columns(Vec<u8>),
}

struct PcdSource {
    info: SourceInfo,
    fields: Vec<Field>,
    map: Map,
    record: usize,
    points: u64,
    body: Body,
    pos: Arc<AtomicU64>,
    next: u64,
    finished: bool,
    buf: Vec<u8>,
}

fn bad(detail: impl Into<String>) -> IoError {
    IoError::corrupt(FMT, detail)
}

pub(crate) fn open(mut file: File, len: u64) -> Result<Box<dyn PointSource>, IoError> {
    file.seek(SeekFrom::Start(0))?;
    let mut r = BufReader::with_capacity(1 << 16, file);
    let mut names: Vec<String> = Vec::new();
    let mut sizes: Vec<usize> = Vec::new();
    let mut kinds: Vec<Kind> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    let (mut width, mut height, mut points): (Option<u64>, u64, Option<u64>) = (None, 1, None);
    let mut version = String::from("0.7");
    let mut data = None;
    let mut header_bytes = 0u64;
    let mut line = String::new();
    let mut line_no = 0u64;
    while data.is_none() {
        line.clear();
        let n = (&mut r).take(1 << 16).read_line(&mut line).map_err(|_| bad("the header is not text"))?;
        if n == 0 {
            return Err(IoError::truncated(FMT, "the file ends before the header's DATA line"));
        }
        header_bytes += n as u64;
        line_no += 1;
        if header_bytes > 1 << 20 {
            return Err(bad("no DATA line in the first 1 MiB"));
        }
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let mut t = l.split_ascii_whitespace();
        let kw = t.next().unwrap_or("");
        let rest: Vec<&str> = t.collect();
        let nums = |what: &str| -> Result<Vec<u64>, IoError> {
            rest.iter()
                .map(|s| s.parse::<u64>().map_err(|_| bad(format!("header line {line_no}: {what} value {s:?} is not a whole number"))))
                .collect()
        };
        match kw {
            "VERSION" => version = rest.first().map_or(version, |s| s.to_string()),
            "FIELDS" | "COLUMNS" => names = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = nums("SIZE")?.into_iter().map(|v| v as usize).collect(),
            "TYPE" => {
                kinds = rest
                    .iter()
                    .map(|s| match *s {
                        "F" => Ok(Kind::F),
                        "I" => Ok(Kind::I),
                        "U" => Ok(Kind::U),
                        o => Err(bad(format!("header line {line_no}: TYPE {o:?} is not F, I or U"))),
                    })
                    .collect::<Result<_, _>>()?
            }
            "COUNT" => counts = nums("COUNT")?.into_iter().map(|v| v as usize).collect(),
            "WIDTH" => width = nums("WIDTH")?.first().copied(),
            "HEIGHT" => height = nums("HEIGHT")?.first().copied().unwrap_or(1),
            "POINTS" => points = nums("POINTS")?.first().copied(),
            "VIEWPOINT" => {}
            "DATA" => {
                data = Some(match rest.first().copied() {
                    Some("ascii") => Data::Ascii,
                    Some("binary") => Data::Binary,
                    Some("binary_compressed") => Data::Compressed,
                    o => return Err(IoError::Unsupported(format!("PCD DATA {:?}", o.unwrap_or("")))),
                })
            }
            o => return Err(bad(format!("header line {line_no}: unknown keyword {o:?}"))),
        }
    }
    let data = data.unwrap_or(Data::Ascii);
    if names.is_empty() {
        return Err(bad("the header has no FIELDS line"));
    }
    if counts.is_empty() {
        counts = vec![1; names.len()];
    }
    if sizes.len() != names.len() || kinds.len() != names.len() || counts.len() != names.len() {
        return Err(bad(format!(
            "FIELDS names {} fields but SIZE has {}, TYPE {}, COUNT {}",
            names.len(),
            sizes.len(),
            kinds.len(),
            counts.len()
        )));
    }
    let mut fields = Vec::with_capacity(names.len());
    let mut at = 0usize;
    for i in 0..names.len() {
        let ok = match kinds[i] {
            Kind::F => matches!(sizes[i], 4 | 8),
            _ => matches!(sizes[i], 1 | 2 | 4 | 8),
        };
        if !ok || counts[i] == 0 || counts[i] > 1 << 16 {
            return Err(bad(format!("field {:?} has an invalid SIZE {} / COUNT {}", names[i], sizes[i], counts[i])));
        }
        fields.push(Field { name: names[i].clone(), size: sizes[i], kind: kinds[i], count: counts[i], at });
        at += sizes[i] * counts[i];
    }
    let record = at;
    let wh = width.map(|w| w.saturating_mul(height));
    let points = match (points, wh) {
        (Some(p), Some(wh)) if p != wh => {
            return Err(bad(format!("POINTS is {p} but WIDTH × HEIGHT is {wh}")));
        }
        (Some(p), _) => p,
        (None, Some(wh)) => wh,
        (None, None) => return Err(bad("the header has neither POINTS nor WIDTH")),
    };
    let find = |n: &str| fields.iter().position(|f| f.name == n && f.count == 1);
    let xyz = match (find("x"), find("y"), find("z")) {
        (Some(x), Some(y), Some(z)) => [x, y, z],
        _ => return Err(bad("the FIELDS lack x, y and z")),
    };
    let normal = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(x), Some(y), Some(z)) => Some([x, y, z]),
        _ => None,
    };
    let rgb = find("rgb").or_else(|| find("rgba")).filter(|&i| fields[i].size == 4);
    let map = Map { xyz, normal, rgb, intensity: find("intensity") };
    let attributes = Attributes { intensity: map.intensity.is_some(), rgb: map.rgb.is_some(), normals: normal.is_some(), gps_time: false };
    let data_name = match data {
        Data::Ascii => "ascii",
        Data::Binary => "binary",
        Data::Compressed => "binary_compressed",
    };
    let info = SourceInfo::unquantised(FMT, Some(format!("{version} {data_name}")), Some(points), attributes, None, len);
    let start = header_bytes;
    let (body, pos) = match data {
        Data::Ascii => {
            let mut f = r.into_inner();
            f.seek(SeekFrom::Start(start))?;
            let (counted, pos) = Counted::new(f);
            pos.store(start, Ordering::Relaxed);
            (Body::Ascii(Lines::new(BufReader::with_capacity(1 << 18, counted), FMT, line_no + 1)), pos)
        }
        Data::Binary => {
            let avail = len.saturating_sub(start) / record as u64;
            if avail < points {
                return Err(IoError::CountMismatch { declared: points, found: avail });
            }
            let mut f = r.into_inner();
            f.seek(SeekFrom::Start(start))?;
            let (counted, pos) = Counted::new(f);
            pos.store(start, Ordering::Relaxed);
            (Body::Binary(BufReader::with_capacity(1 << 18, counted)), pos)
        }
        Data::Compressed => {
            let mut f = r.into_inner();
            f.seek(SeekFrom::Start(start))?;
            let mut sizes = [0u8; 8];
            f.read_exact(&mut sizes).map_err(|e| IoError::from_read(FMT, "the compressed block sizes", e))?;
            let csize = u64::from(u32::from_le_bytes([sizes[0], sizes[1], sizes[2], sizes[3]]));
            let usize_ = u64::from(u32::from_le_bytes([sizes[4], sizes[5], sizes[6], sizes[7]]));
            let want = points.saturating_mul(record as u64);
            if usize_ != want {
                return Err(bad(format!("the compressed block holds {usize_} bytes, {points} points of {record} bytes need {want}")));
            }
            if want > MAX_COMPRESSED_BODY {
                return Err(IoError::Unsupported(format!(
                    "binary_compressed PCD of {want} bytes uncompressed (the most is {MAX_COMPRESSED_BODY}); save it as binary PCD"
                )));
            }
            if csize > len.saturating_sub(start + 8) {
                return Err(IoError::truncated(FMT, format!("the compressed block is {csize} bytes but the file ends before")));
            }
            if want > csize.saturating_mul(90) + 64 {
                return Err(bad(format!("{csize} compressed bytes cannot expand to {want} (LZF expands at most ~88×)")));
            }
            let mut comp = vec![0u8; csize as usize];
            f.read_exact(&mut comp).map_err(|e| IoError::from_read(FMT, "the compressed block", e))?;
            let cols = if want == 0 { Vec::new() } else { super::lzf::decompress(&comp, want as usize).map_err(bad)? };
            let pos = Arc::new(AtomicU64::new(start + 8 + csize));
            (Body::Columns(cols), pos)
        }
    };
    Ok(Box::new(PcdSource { info, fields, map, record, points, body, pos, next: 0, finished: false, buf: Vec::new() }))
}

impl PcdSource {
    /// Pushes one point given a getter of field values (`value(i)`) and the packed colour.
    fn push(map: &Map, fields: &[Field], value: &dyn Fn(usize) -> f64, packed: Option<u32>, out: &mut PointCloud) {
        out.points.push(Point3::new(value(map.xyz[0]), value(map.xyz[1]), value(map.xyz[2])));
        if let (Some(v), Some(ix)) = (out.normals.as_mut(), map.normal) {
            v.push([value(ix[0]) as f32, value(ix[1]) as f32, value(ix[2]) as f32]);
        }
        if let (Some(v), Some(c)) = (out.colors.as_mut(), packed) {
            v.push([((c >> 16) & 0xff) as u16 * 257, ((c >> 8) & 0xff) as u16 * 257, (c & 0xff) as u16 * 257]);
        }
        if let (Some(v), Some(i)) = (out.intensity.as_mut(), map.intensity) {
            let f = &fields[i];
            let x = value(i);
            let storage = match (f.kind, f.size) {
                (Kind::U | Kind::I, 1) => IntensityStorage::Byte,
                (Kind::F, _) => IntensityStorage::Float,
                _ => IntensityStorage::Wide,
            };
            v.push(intensity16(x, storage));
        }
    }
}

impl PointSource for PcdSource {
    fn summary_hint(&self) -> &SourceInfo {
        &self.info
    }

    fn read_chunk(&mut self, out: &mut PointCloud, max: usize) -> Result<usize, IoError> {
        prepare(out, &self.info.attributes);
        let left = self.points - self.next;
        if left == 0 || max == 0 {
            if !self.finished {
                self.finished = true;
                if let Body::Ascii(lines) = &mut self.body {
                    let mut extra = 0u64;
                    while let Some(l) = lines.next_line()? {
                        if !l.trim().is_empty() {
                            extra += 1;
                        }
                    }
                    if extra > 0 {
                        return Err(IoError::CountMismatch { declared: self.points, found: self.points + extra });
                    }
                }
            }
            return Ok(0);
        }
        let rec = self.record;
        let (map, fields) = (&self.map, &self.fields);
        let n = match &mut self.body {
            Body::Binary(r) => {
                let want = (left.min(max as u64) as usize).min((SLAB_BYTES / rec).max(1));
                self.buf.resize(want * rec, 0);
                r.read_exact(&mut self.buf).map_err(|e| IoError::from_read(FMT, "the point records", e))?;
                for b in self.buf.chunks_exact(rec) {
                    let packed = map.rgb.map(|i| fields[i].packed(&b[fields[i].at..]));
                    Self::push(map, fields, &|i| fields[i].decode(&b[fields[i].at..]), packed, out);
                }
                want
            }
            Body::Columns(cols) => {
                let want = left.min(max as u64) as usize;
                let total = self.points as usize;
                // column of field f starts at Σ_{g<f} size_g·count_g·points
                let base = |f: usize| fields[f].at * total;
                for k in 0..want {
                    let i = self.next as usize + k;
                    let at = |f: usize| base(f) + i * fields[f].size * fields[f].count;
                    let packed = map.rgb.map(|f| fields[f].packed(&cols[at(f)..]));
                    Self::push(map, fields, &|f| fields[f].decode(&cols[at(f)..]), packed, out);
                }
                want
            }
            Body::Ascii(lines) => {
                let want = left.min(max as u64) as usize;
                let ntok: usize = fields.iter().map(|f| f.count).sum();
                let mut vals = vec![0.0f64; fields.len()];
                let mut packed_v: Option<u32> = None;
                let mut k = 0;
                while k < want {
                    let line_no = lines.line_no + 1;
                    let Some(l) = lines.next_line()? else {
                        return Err(IoError::CountMismatch { declared: self.points, found: self.next + k as u64 });
                    };
                    let toks: Vec<&str> = l.split_ascii_whitespace().collect();
                    if toks.is_empty() {
                        continue;
                    }
                    if toks.len() != ntok {
                        return Err(bad(format!("line {line_no} has {} values, the FIELDS need {ntok}", toks.len())));
                    }
                    let mut t = 0;
                    for (fi, f) in fields.iter().enumerate() {
                        let tok = toks[t];
                        if Some(fi) == map.rgb {
                            // PCL writes packed colour as an integer in ascii; a float token
                            // carries the bits of the float.
                            packed_v = Some(match (f.kind, tok.parse::<u32>()) {
                                (_, Ok(v)) => Some(v),
                                (Kind::F, Err(_)) => number(tok).map(|v| (v as f32).to_bits()),
                                _ => None,
                            }
                            .ok_or_else(|| bad(format!("line {line_no}: colour {tok:?} is not a number")))?);
                        } else if f.count == 1 {
                            vals[fi] = number(tok).ok_or_else(|| bad(format!("line {line_no}: {tok:?} is not a number")))?;
                        }
                        t += f.count;
                    }
                    Self::push(map, fields, &|i| vals[i], packed_v, out);
                    k += 1;
                }
                want
            }
        };
        check_finite(out, self.next)?;
        self.next += n as u64;
        Ok(n)
    }

    fn bytes_done(&self) -> u64 {
        self.pos.load(Ordering::Relaxed)
    }
}
