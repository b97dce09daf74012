//! E57 as a [`PointSource`], through the `e57` crate.
//!
//! Every point cloud in the file is read, in file order, with its pose applied (so all land in the
//! file's common frame) and spherical coordinates converted to Cartesian. Points whose Cartesian
//! coordinate is invalid or only a direction (no range) are dropped: `points` counts valid points,
//! `declared_points` the records. Intensity and colour are normalised by the file's limits to 0–1
//! and scaled to 16 bits; a cloud without an attribute another cloud has gets zeros.
//!
//! The `e57` reader borrows its file for each point cloud, which does not fit a self-contained
//! source, so a worker thread owns the reader and sends chunks over a channel of depth 2 (memory
//! stays at a few chunks). A panic in the worker becomes `Corrupt`.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use nalgebra::Point3;

use super::source::{Counted, PointSource, SourceInfo, append, check_finite, prepare};
use super::{Attributes, CrsInfo, Format, IoError};
use crate::cloud::PointCloud;

const FMT: Format = Format::E57;
const CHUNK: usize = 1 << 16;

type Reader = e57::E57Reader<BufReader<Counted<File>>>;

struct E57Source {
    info: SourceInfo,
    rx: Receiver<Result<PointCloud, IoError>>,
    cur: PointCloud,
    at: usize,
    pos: Arc<AtomicU64>,
    next: u64,
    done: bool,
}

fn e57_error(e: e57::Error) -> IoError {
    let text = e.to_string();
    if text.to_ascii_lowercase().contains("truncated") {
        IoError::truncated(FMT, text)
    } else {
        IoError::corrupt(FMT, text)
    }
}

pub(crate) fn open(_path: &Path, mut file: File, len: u64) -> Result<Box<dyn PointSource>, IoError> {
    // The fixed 48-byte header, checked before the crate sizes anything from it.
    let mut h = [0u8; 48];
    file.read_exact(&mut h).map_err(|e| IoError::from_read(FMT, "the 48-byte header", e))?;
    let u64_at = |at: usize| u64::from_le_bytes([h[at], h[at + 1], h[at + 2], h[at + 3], h[at + 4], h[at + 5], h[at + 6], h[at + 7]]);
    let (phys_len, xml_off, xml_len) = (u64_at(16), u64_at(24), u64_at(32));
    if phys_len > len {
        return Err(IoError::truncated(FMT, format!("the header declares {phys_len} bytes but the file has {len}")));
    }
    if xml_off.checked_add(xml_len).is_none_or(|e| e > len) {
        return Err(IoError::truncated(FMT, "the XML section lies past the end of the file"));
    }
    let version = format!("{}.{}", u32::from_le_bytes([h[8], h[9], h[10], h[11]]), u32::from_le_bytes([h[12], h[13], h[14], h[15]]));
    file.seek(SeekFrom::Start(0))?;
    let (counted, pos) = Counted::new(file);
    let made = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| Reader::new(BufReader::with_capacity(1 << 18, counted))));
    let reader = match made {
        Ok(r) => r.map_err(e57_error)?,
        Err(_) => {
            super::las_read::note_decoder_panic();
            return Err(IoError::corrupt(FMT, "the E57 reader failed on the XML section"));
        }
    };
    let clouds = reader.pointclouds();
    let declared = clouds.iter().map(|c| c.records).fold(0u64, u64::saturating_add);
    let attributes = Attributes {
        intensity: clouds.iter().any(|c| c.has_intensity()),
        rgb: clouds.iter().any(|c| c.has_color()),
        normals: false,
        gps_time: false,
    };
    let crs = reader.coordinate_metadata().map(str::trim).filter(|s| looks_like_wkt(s)).map(|s| CrsInfo::Wkt(s.to_string()));
    let info = SourceInfo::unquantised(FMT, Some(version), Some(declared), attributes, crs, len);
    let (tx, rx) = sync_channel(2);
    let _worker = std::thread::Builder::new().name("e57-reader".into()).spawn(move || {
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| produce(reader, attributes, &tx)));
        if result.is_err() {
            super::las_read::note_decoder_panic();
            let _ = tx.send(Err(IoError::corrupt(FMT, "the E57 reader failed on the point data")));
        }
    })?;
    Ok(Box::new(E57Source { info, rx, cur: PointCloud::default(), at: 0, pos, next: 0, done: false }))
}

fn looks_like_wkt(s: &str) -> bool {
    let u = s.to_ascii_uppercase();
    ["PROJCS[", "GEOGCS[", "GEOCCS[", "COMPD_CS[", "PROJCRS[", "GEOGCRS[", "GEODCRS[", "COMPOUNDCRS["].iter().any(|p| u.starts_with(p))
}

/// Reads every cloud, sending chunks; stops early when the receiver is gone.
fn produce(mut reader: Reader, attrs: Attributes, tx: &SyncSender<Result<PointCloud, IoError>>) {
    let mut chunk = PointCloud::default();
    prepare(&mut chunk, &attrs);
    for pc in reader.pointclouds() {
        let mut it = match reader.pointcloud_simple(&pc) {
            Ok(it) => it,
            Err(e) => {
                let _ = tx.send(Err(e57_error(e)));
                return;
            }
        };
        it.apply_pose(true);
        it.spherical_to_cartesian(true);
        it.intensity_to_color(false);
        it.normalize_intensity(true);
        it.normalize_color(true);
        for p in it {
            let p = match p {
                Ok(p) => p,
                Err(e) => {
                    let _ = tx.send(Err(e57_error(e)));
                    return;
                }
            };
            let e57::CartesianCoordinate::Valid { x, y, z } = p.cartesian else { continue };
            chunk.points.push(Point3::new(x, y, z));
            let u16_of = |v: f32| (f64::from(v).clamp(0.0, 1.0) * 65535.0).round() as u16;
            if let Some(v) = chunk.intensity.as_mut() {
                v.push(p.intensity.map_or(0, u16_of));
            }
            if let Some(v) = chunk.colors.as_mut() {
                v.push(p.color.as_ref().map_or([0; 3], |c| [u16_of(c.red), u16_of(c.green), u16_of(c.blue)]));
            }
            if chunk.len() >= CHUNK {
                let full = std::mem::take(&mut chunk);
                prepare(&mut chunk, &attrs);
                if tx.send(Ok(full)).is_err() {
                    return;
                }
            }
        }
    }
    if !chunk.is_empty() {
        let _ = tx.send(Ok(chunk));
    }
}

impl PointSource for E57Source {
    fn summary_hint(&self) -> &SourceInfo {
        &self.info
    }

    fn read_chunk(&mut self, out: &mut PointCloud, max: usize) -> Result<usize, IoError> {
        prepare(out, &self.info.attributes);
        while out.len() < max && !self.done {
            if self.at >= self.cur.len() {
                match self.rx.recv() {
                    Ok(Ok(c)) => {
                        self.cur = c;
                        self.at = 0;
                    }
                    Ok(Err(e)) => {
                        self.done = true;
                        return Err(e);
                    }
                    Err(_) => {
                        self.done = true;
                        break;
                    }
                }
                continue;
            }
            let take = (max - out.len()).min(self.cur.len() - self.at);
            let part = slice(&self.cur, self.at, self.at + take);
            append(out, &part);
            self.at += take;
        }
        check_finite(out, self.next)?;
        self.next += out.len() as u64;
        Ok(out.len())
    }

    fn bytes_done(&self) -> u64 {
        self.pos.load(Ordering::Relaxed)
    }
}

fn slice(c: &PointCloud, a: usize, b: usize) -> PointCloud {
    PointCloud {
        points: c.points[a..b].to_vec(),
        colors: c.colors.as_ref().map(|v| v[a..b].to_vec()),
        intensity: c.intensity.as_ref().map(|v| v[a..b].to_vec()),
        normals: c.normals.as_ref().map(|v| v[a..b].to_vec()),
        gps_time: c.gps_time.as_ref().map(|v| v[a..b].to_vec()),
    }
}
