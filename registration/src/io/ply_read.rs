//! PLY as a [`PointSource`]: ascii and both binary encodings, elements in any order.
//!
//! Elements before `vertex` (faces first, custom elements) are skipped, list properties by reading
//! their counts; elements after it are read through too, so a scan validates the whole body. A
//! vertex element without list properties is read in slabs and its size checked against the file
//! before any vertex is read, so a truncated binary file is a `CountMismatch` at once.
//!
//! Recognised vertex properties (names case-insensitive): `x y z` (any numeric type, required);
//! `nx ny nz` or `normal_x normal_y normal_z`; `red green blue` or `r g b` (or `diffuse_*`);
//! `intensity` or `scalar_intensity`; `gps_time`. Value rules: 8-bit colours/intensities scale by
//! 257 to 16 bits; float colours are 0–1 and scale by 65535; float intensities in 0–1 scale by
//! 65535, larger ones are rounded; everything is clamped into 0..=65535.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Point3;

use super::ply_header::{Element, Encoding, PlyHeader, Property, Scalar, read_header};
use super::source::{Counted, IntensityStorage, PointSource, SourceInfo, check_finite, intensity16, prepare};
use super::text::{Lines, Tokens, number};
use super::{Attributes, Format, IoError};
use crate::cloud::PointCloud;

const SLAB_BYTES: usize = 8 << 20;
const FMT: Format = Format::Ply;

type Reader = BufReader<Counted<File>>;

enum Body {
    Binary { r: Reader, big: bool },
    Ascii { t: Tokens<Reader> },
}

/// Index into the vertex properties of each field we read.
#[derive(Debug, Default, Clone)]
struct VertexMap {
    xyz: [usize; 3],
    normal: Option<[usize; 3]>,
    rgb: Option<[usize; 3]>,
    intensity: Option<usize>,
    gps: Option<usize>,
}

struct PlySource {
    info: SourceInfo,
    header: PlyHeader,
    vertex: usize,
    map: VertexMap,
    /// (byte offset, type) of each scalar property when the vertex has no lists.
    fixed: Option<(usize, Vec<(usize, Scalar)>)>,
    body: Body,
    pos: Arc<AtomicU64>,
    next: u64,
    finished: bool,
    row: Vec<f64>,
    buf: Vec<u8>,
}

fn find(props: &[Property], names: &[&str]) -> Option<usize> {
    props.iter().position(|p| matches!(p, Property::Scalar { .. }) && names.iter().any(|n| p.name().eq_ignore_ascii_case(n)))
}

fn find3(props: &[Property], names: [&[&str]; 3]) -> Option<[usize; 3]> {
    Some([find(props, names[0])?, find(props, names[1])?, find(props, names[2])?])
}

pub(crate) fn open(mut file: File, len: u64) -> Result<Box<dyn PointSource>, IoError> {
    let header = read_header(&mut file)?;
    let vertex = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| IoError::corrupt(FMT, "the header declares no `vertex` element"))?;
    let props = &header.elements[vertex].props;
    let xyz = find3(props, [&["x"], &["y"], &["z"]])
        .ok_or_else(|| IoError::corrupt(FMT, "the vertex element lacks scalar x, y and z properties"))?;
    let map = VertexMap {
        xyz,
        normal: find3(props, [&["nx", "normal_x"], &["ny", "normal_y"], &["nz", "normal_z"]]),
        rgb: find3(props, [&["red", "r", "diffuse_red"], &["green", "g", "diffuse_green"], &["blue", "b", "diffuse_blue"]]),
        intensity: find(props, &["intensity", "scalar_intensity"]),
        gps: find(props, &["gps_time"]),
    };
    let attributes = Attributes {
        intensity: map.intensity.is_some(),
        rgb: map.rgb.is_some(),
        normals: map.normal.is_some(),
        gps_time: map.gps.is_some(),
    };
    let declared = header.elements[vertex].count;
    let info = SourceInfo::unquantised(FMT, Some(header.encoding.name().to_string()), Some(declared), attributes, None, len);
    let fixed = header.elements[vertex].fixed_stride().map(|stride| {
        let mut at = 0;
        let mut cols = Vec::new();
        for p in props {
            if let Property::Scalar { ty, .. } = p {
                cols.push((at, *ty));
                at += ty.size();
            }
        }
        (stride, cols)
    });
    file.seek(SeekFrom::Start(header.data_start))?;
    let (counted, pos) = Counted::new(file);
    pos.store(header.data_start, Ordering::Relaxed);
    let r = BufReader::with_capacity(1 << 18, counted);
    let body = match header.encoding {
        Encoding::Ascii => Body::Ascii { t: Tokens::new(Lines::new(r, FMT, header.first_body_line)) },
        e => Body::Binary { r, big: e == Encoding::BigEndian },
    };
    let mut src = PlySource { info, header, vertex, map, fixed, body, pos, next: 0, finished: false, row: Vec::new(), buf: Vec::new() };
    for i in 0..vertex {
        src.skip_element(i)?;
    }
    if let (Body::Binary { r, .. }, Some((stride, _))) = (&mut src.body, &src.fixed) {
        let here = r.stream_position()?;
        let avail = len.saturating_sub(here) / (*stride as u64).max(1);
        if *stride > 0 && avail < declared {
            return Err(IoError::CountMismatch { declared, found: avail });
        }
    }
    Ok(Box::new(src))
}

/// Reads one instance of `el` from a binary body, pushing its scalar values to `row` (lists are
/// skipped).
fn read_binary_instance(r: &mut Reader, el: &Element, big: bool, row: &mut Vec<f64>) -> Result<(), std::io::Error> {
    let mut b = [0u8; 8];
    for p in &el.props {
        match p {
            Property::Scalar { ty, .. } => {
                r.read_exact(&mut b[..ty.size()])?;
                row.push(ty.decode(&b, big));
            }
            Property::List { count, item, .. } => {
                r.read_exact(&mut b[..count.size()])?;
                let n = count.decode(&b, big);
                if n < 0.0 {
                    return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, format!("a list has a negative length {n}")));
                }
                let skip = n as u64 * item.size() as u64;
                let copied = std::io::copy(&mut r.by_ref().take(skip), &mut std::io::sink())?;
                if copied < skip {
                    return Err(std::io::ErrorKind::UnexpectedEof.into());
                }
            }
        }
    }
    Ok(())
}

/// Reads one instance of `el` from an ascii body. `Ok(false)` at the end of the file.
fn read_ascii_instance(t: &mut Tokens<Reader>, el: &Element, row: &mut Vec<f64>) -> Result<bool, IoError> {
    for (k, p) in el.props.iter().enumerate() {
        let line = t.line_no();
        let Some(tok) = t.next_token()? else {
            if k == 0 {
                return Ok(false);
            }
            return Err(IoError::truncated(FMT, format!("the file ends inside an instance of element '{}'", el.name)));
        };
        let Some(v) = number(tok) else {
            let tok = tok.to_string();
            let line = line.max(t.line_no());
            return Err(IoError::corrupt(FMT, format!("line {line}: {tok:?} is not a number (property '{}' of '{}')", p.name(), el.name)));
        };
        match p {
            Property::Scalar { .. } => row.push(v),
            Property::List { .. } => {
                if !(v >= 0.0 && v.fract() == 0.0) {
                    return Err(IoError::corrupt(FMT, format!("line {}: list length {v} is not a whole number", t.line_no())));
                }
                for _ in 0..v as u64 {
                    let Some(tok) = t.next_token()? else {
                        return Err(IoError::truncated(FMT, format!("the file ends inside a list of element '{}'", el.name)));
                    };
                    if number(tok).is_none() {
                        let tok = tok.to_string();
                        return Err(IoError::corrupt(FMT, format!("line {}: {tok:?} is not a number", t.line_no())));
                    }
                }
            }
        }
    }
    Ok(true)
}

impl PlySource {
    fn skip_element(&mut self, i: usize) -> Result<(), IoError> {
        let el = self.header.elements[i].clone();
        match &mut self.body {
            Body::Binary { r, big } => {
                if let Some(stride) = el.fixed_stride() {
                    let skip = el.count.saturating_mul(stride as u64);
                    let copied = std::io::copy(&mut r.by_ref().take(skip), &mut std::io::sink())?;
                    if copied < skip {
                        return Err(IoError::truncated(
                            FMT,
                            format!("the file ends inside element '{}' ({} of {} read)", el.name, copied / stride as u64, el.count),
                        ));
                    }
                    return Ok(());
                }
                for k in 0..el.count {
                    self.row.clear();
                    read_binary_instance(r, &el, *big, &mut self.row).map_err(|e| match e.kind() {
                        std::io::ErrorKind::UnexpectedEof => IoError::truncated(
                            FMT,
                            format!("the file ends inside element '{}' ({k} of {} read)", el.name, el.count),
                        ),
                        std::io::ErrorKind::InvalidData => IoError::corrupt(FMT, format!("element '{}' instance {k}: {e}", el.name)),
                        _ => IoError::Io(e),
                    })?;
                }
            }
            Body::Ascii { t } => {
                for k in 0..el.count {
                    self.row.clear();
                    if !read_ascii_instance(t, &el, &mut self.row)? {
                        return Err(IoError::truncated(
                            FMT,
                            format!("the file ends inside element '{}' ({k} of {} read)", el.name, el.count),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Moves the values of one vertex (in `row`, or decoded from a fixed record) into `out`.
    fn push_vertex(map: &VertexMap, types: &[Scalar], row: &[f64], out: &mut PointCloud) {
        out.points.push(Point3::new(row[map.xyz[0]], row[map.xyz[1]], row[map.xyz[2]]));
        if let (Some(v), Some(ix)) = (out.normals.as_mut(), map.normal) {
            v.push([row[ix[0]] as f32, row[ix[1]] as f32, row[ix[2]] as f32]);
        }
        if let (Some(v), Some(ix)) = (out.colors.as_mut(), map.rgb) {
            v.push([color16(row[ix[0]], types[ix[0]]), color16(row[ix[1]], types[ix[1]]), color16(row[ix[2]], types[ix[2]])]);
        }
        if let (Some(v), Some(i)) = (out.intensity.as_mut(), map.intensity) {
            v.push(intensity16(row[i], intensity_storage(types[i])));
        }
        if let (Some(v), Some(i)) = (out.gps_time.as_mut(), map.gps) {
            v.push(row[i]);
        }
    }

    fn finish(&mut self) -> Result<(), IoError> {
        if !self.finished {
            for i in self.vertex + 1..self.header.elements.len() {
                self.skip_element(i)?;
            }
            self.finished = true;
        }
        Ok(())
    }
}

fn scalar_types(el: &Element) -> Vec<Scalar> {
    el.props
        .iter()
        .map(|p| match p {
            Property::Scalar { ty, .. } => *ty,
            Property::List { item, .. } => *item,
        })
        .collect()
}

/// Colour value to 16 bits (see the module docs).
pub(crate) fn color16(v: f64, ty: Scalar) -> u16 {
    match ty {
        Scalar::U8 | Scalar::I8 => (v.clamp(0.0, 255.0) as u16) * 257,
        Scalar::F32 | Scalar::F64 => (v.clamp(0.0, 1.0) * 65535.0).round() as u16,
        _ => v.clamp(0.0, 65535.0) as u16,
    }
}

/// How a PLY scalar type stores intensity.
fn intensity_storage(ty: Scalar) -> IntensityStorage {
    match ty {
        Scalar::U8 | Scalar::I8 => IntensityStorage::Byte,
        Scalar::F32 | Scalar::F64 => IntensityStorage::Float,
        _ => IntensityStorage::Wide,
    }
}

impl PointSource for PlySource {
    fn summary_hint(&self) -> &SourceInfo {
        &self.info
    }

    fn read_chunk(&mut self, out: &mut PointCloud, max: usize) -> Result<usize, IoError> {
        prepare(out, &self.info.attributes);
        let el = &self.header.elements[self.vertex];
        let declared = el.count;
        let left = declared - self.next;
        if left == 0 || max == 0 {
            self.finish()?;
            return Ok(0);
        }
        let types = scalar_types(el);
        // Map from property index to scalar-value index in `row` (lists push nothing).
        let mut n = 0usize;
        match (&mut self.body, &self.fixed) {
            (Body::Binary { r, big }, Some((stride, cols))) if *stride > 0 => {
                let want = (left.min(max as u64) as usize).min((SLAB_BYTES / stride).max(1));
                self.buf.resize(want * stride, 0);
                r.read_exact(&mut self.buf).map_err(|e| IoError::from_read(FMT, "the vertex data", e))?;
                let mut row = vec![0.0; cols.len()];
                for rec in self.buf.chunks_exact(*stride) {
                    for (k, (at, ty)) in cols.iter().enumerate() {
                        row[k] = ty.decode(&rec[*at..], *big);
                    }
                    Self::push_vertex(&self.map, &types, &row, out);
                }
                n = want;
            }
            (Body::Binary { r, big }, _) => {
                let want = left.min(max as u64) as usize;
                let el = el.clone();
                let idx = scalar_index(&el);
                while n < want {
                    self.row.clear();
                    read_binary_instance(r, &el, *big, &mut self.row).map_err(|e| match e.kind() {
                        std::io::ErrorKind::UnexpectedEof => IoError::CountMismatch { declared, found: self.next + n as u64 },
                        std::io::ErrorKind::InvalidData => IoError::corrupt(FMT, format!("vertex {}: {e}", self.next + n as u64)),
                        _ => IoError::Io(e),
                    })?;
                    let full = spread(&self.row, &idx);
                    Self::push_vertex(&self.map, &types, &full, out);
                    n += 1;
                }
            }
            (Body::Ascii { t }, _) => {
                let want = left.min(max as u64) as usize;
                let el = el.clone();
                let idx = scalar_index(&el);
                while n < want {
                    self.row.clear();
                    if !read_ascii_instance(t, &el, &mut self.row)? {
                        return Err(IoError::CountMismatch { declared, found: self.next + n as u64 });
                    }
                    let full = spread(&self.row, &idx);
                    Self::push_vertex(&self.map, &types, &full, out);
                    n += 1;
                }
            }
        }
        check_finite(out, self.next)?;
        self.next += n as u64;
        Ok(n)
    }

    fn bytes_done(&self) -> u64 {
        self.pos.load(Ordering::Relaxed)
    }
}

/// For each property, the index of its value in a row of scalar values (lists have none).
fn scalar_index(el: &Element) -> Vec<Option<usize>> {
    let mut k = 0;
    el.props
        .iter()
        .map(|p| match p {
            Property::Scalar { .. } => {
                k += 1;
                Some(k - 1)
            }
            Property::List { .. } => None,
        })
        .collect()
}

/// A row indexed by property (lists as 0.0), from a row of scalar values.
fn spread(row: &[f64], idx: &[Option<usize>]) -> Vec<f64> {
    idx.iter().map(|i| i.map_or(0.0, |i| row[i])).collect()
}
