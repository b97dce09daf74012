//! Plain XYZ text as a [`PointSource`].
//!
//! # The rule
//! - A line is split on any run of spaces, tabs, commas and semicolons (so decimal commas are not
//!   supported). Empty lines and lines starting with `#` or `//` are skipped.
//! - Before the first data line, one non-numeric header line (e.g. `X Y Z R G B`) and one line
//!   holding a single integer (the point count of Leica PTS files) may appear; they are skipped.
//! - Every data line has at least 3 numbers: x, y, z. The number of columns `n` of the first data
//!   line decides what the others mean, judged on the first 1000 data lines (or 1 MiB):
//!   - a header line naming columns 4.. (`intensity`/`i`, `r g b`/`red green blue`, `nx ny nz`)
//!     decides by name;
//!   - otherwise by position: `n = 4`: column 4 is intensity when every sampled value is an
//!     integer in 0..=65535, or every one is in 0..=1 (then scaled by 65535); `n = 6`: columns
//!     4–6 are RGB when every sampled value is an integer in 0..=255 (scaled by 257), or normals
//!     when every sampled row is a unit vector (±1e-3); `n = 7` (PTS): column 4 intensity as for
//!     `n = 4`, columns 5–7 RGB as for `n = 6`;
//!   - anything else is ignored (xyz only). A later value outside the decided range is clamped.
//! - A data line with a non-number, or fewer columns than the decided roles use, is `Corrupt`;
//!   NaN/inf coordinates are `NonFinite`.

use std::collections::VecDeque;
use std::fs::File;
use std::io::BufReader;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Point3;

use super::source::{Counted, PointSource, SourceInfo, check_finite, prepare};
use super::text::{Lines, number};
use super::{Attributes, Format, IoError};
use crate::cloud::PointCloud;

const FMT: Format = Format::Xyz;
const SAMPLE_LINES: usize = 1000;
const SAMPLE_BYTES: usize = 1 << 20;

fn split(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c.is_ascii_whitespace() || c == ',' || c == ';').filter(|t| !t.is_empty())
}

fn is_comment(l: &str) -> bool {
    l.is_empty() || l.starts_with('#') || l.starts_with("//")
}

/// Sniffing: printable text whose first data line (after comments and one optional header line)
/// holds at least three numbers.
pub(crate) fn looks_like_xyz(head: &[u8]) -> bool {
    if head.contains(&0) {
        return false;
    }
    let text = match std::str::from_utf8(head) {
        Ok(t) => t,
        Err(e) if e.error_len().is_none() => std::str::from_utf8(&head[..e.valid_up_to()]).unwrap_or(""),
        Err(_) => return false,
    };
    let mut header_seen = false;
    let complete = text.rfind('\n').map_or(text, |i| &text[..i]);
    for l in complete.lines().map(str::trim) {
        if is_comment(l) {
            continue;
        }
        let toks: Vec<&str> = split(l).collect();
        let numeric = toks.iter().take_while(|t| number(t).is_some()).count();
        if numeric >= 3 {
            return true;
        }
        if toks.len() == 1 && toks[0].parse::<u64>().is_ok() {
            continue;
        }
        if header_seen || numeric > 0 {
            return false;
        }
        header_seen = true;
    }
    false
}

#[derive(Debug, Clone, Default)]
struct Roles {
    intensity: Option<(usize, bool)>, // column, values are 0–1 floats
    rgb: Option<usize>,               // first of three columns, 8-bit
    normals: Option<usize>,           // first of three columns
    need: usize,                      // columns each data line must have
}

struct XyzSource {
    info: SourceInfo,
    lines: Lines<BufReader<Counted<File>>>,
    pending: VecDeque<(u64, Vec<f64>)>,
    roles: Roles,
    pos: Arc<AtomicU64>,
    next: u64,
}

/// Parses a data line's numbers; `Err` names the line.
fn parse_line(l: &str, line_no: u64) -> Result<Vec<f64>, IoError> {
    split(l)
        .map(|t| number(t).ok_or_else(|| IoError::corrupt(FMT, format!("line {line_no}: {t:?} is not a number"))))
        .collect()
}

pub(crate) fn open(file: File, len: u64) -> Result<Box<dyn PointSource>, IoError> {
    let (counted, pos) = Counted::new(file);
    let mut lines = Lines::new(BufReader::with_capacity(1 << 18, counted), FMT, 1);
    let mut header: Option<Vec<String>> = None;
    let mut pending = VecDeque::new();
    let mut bytes = 0usize;
    let mut seen_data = false;
    while pending.len() < SAMPLE_LINES && bytes < SAMPLE_BYTES {
        let line_no = lines.line_no + 1;
        let Some(l) = lines.next_line()? else { break };
        bytes += l.len() + 1;
        let l = l.trim();
        if is_comment(l) {
            continue;
        }
        if !seen_data {
            let toks: Vec<&str> = split(l).collect();
            let numeric = toks.iter().take_while(|t| number(t).is_some()).count();
            if numeric < 3 {
                if toks.len() == 1 && toks[0].parse::<u64>().is_ok() {
                    continue; // PTS point count
                }
                if header.is_none() && numeric == 0 {
                    header = Some(toks.iter().map(|t| t.to_ascii_lowercase()).collect());
                    continue;
                }
                return Err(IoError::corrupt(FMT, format!("line {line_no} has fewer than 3 numbers: {l:?}")));
            }
            seen_data = true;
        }
        let v = parse_line(l, line_no)?;
        if v.len() < 3 {
            return Err(IoError::corrupt(FMT, format!("line {line_no} has fewer than 3 numbers")));
        }
        pending.push_back((line_no, v));
    }
    let roles = decide(header.as_deref(), &pending);
    let attributes = Attributes { intensity: roles.intensity.is_some(), rgb: roles.rgb.is_some(), normals: roles.normals.is_some(), gps_time: false };
    let info = SourceInfo::unquantised(FMT, None, None, attributes, None, len);
    Ok(Box::new(XyzSource { info, lines, pending, roles, pos, next: 0 }))
}

fn decide(header: Option<&[String]>, sample: &VecDeque<(u64, Vec<f64>)>) -> Roles {
    let mut r = Roles { need: 3, ..Default::default() };
    let Some((_, first)) = sample.front() else { return r };
    let n = first.len();
    let col = |c: usize| sample.iter().filter_map(move |(_, v)| v.get(c).copied());
    let ints_upto = |c: usize, hi: f64| col(c).all(|v| v.fract() == 0.0 && (0.0..=hi).contains(&v));
    let unit = |c: usize| col(c).all(|v| (0.0..=1.0).contains(&v));
    if let Some(names) = header.filter(|h| h.len() == n) {
        let pos = |alts: &[&str]| names.iter().position(|h| alts.contains(&h.as_str()));
        if let Some(i) = pos(&["intensity", "i", "scalar_intensity", "int"]).filter(|&i| i >= 3) {
            r.intensity = Some((i, !ints_upto(i, 65535.0) && unit(i)));
        }
        if let (Some(a), Some(b), Some(c)) = (pos(&["r", "red"]), pos(&["g", "green"]), pos(&["b", "blue"]))
            && a >= 3
            && b == a + 1
            && c == a + 2
            && ints_upto(a, 255.0)
            && ints_upto(b, 255.0)
            && ints_upto(c, 255.0)
        {
            r.rgb = Some(a);
        }
        if let (Some(a), Some(b), Some(c)) = (pos(&["nx", "normal_x"]), pos(&["ny", "normal_y"]), pos(&["nz", "normal_z"]))
            && a >= 3
            && b == a + 1
            && c == a + 2
        {
            r.normals = Some(a);
        }
    } else {
        let intensity_at = |c: usize| {
            if ints_upto(c, 65535.0) {
                Some((c, false))
            } else if unit(c) {
                Some((c, true))
            } else {
                None
            }
        };
        let rgb_at = |c: usize| (ints_upto(c, 255.0) && ints_upto(c + 1, 255.0) && ints_upto(c + 2, 255.0)).then_some(c);
        match n {
            4 => r.intensity = intensity_at(3),
            6 => {
                r.rgb = rgb_at(3);
                let is_unit = sample.iter().all(|(_, v)| {
                    v.len() >= 6 && ((v[3] * v[3] + v[4] * v[4] + v[5] * v[5]).sqrt() - 1.0).abs() <= 1e-3
                });
                if r.rgb.is_none() && is_unit {
                    r.normals = Some(3);
                }
            }
            7 => {
                r.intensity = intensity_at(3);
                r.rgb = rgb_at(4);
            }
            _ => {}
        }
    }
    let ends = [r.intensity.map(|(c, _)| c + 1), r.rgb.map(|c| c + 3), r.normals.map(|c| c + 3)];
    r.need = ends.iter().flatten().copied().max().unwrap_or(3).max(3);
    r
}

impl XyzSource {
    fn push(&self, v: &[f64], out: &mut PointCloud) {
        out.points.push(Point3::new(v[0], v[1], v[2]));
        if let (Some(o), Some((c, unit))) = (out.intensity.as_mut(), self.roles.intensity) {
            let x = v[c];
            o.push(if unit { (x.clamp(0.0, 1.0) * 65535.0).round() as u16 } else { x.round().clamp(0.0, 65535.0) as u16 });
        }
        if let (Some(o), Some(c)) = (out.colors.as_mut(), self.roles.rgb) {
            o.push([0, 1, 2].map(|k| (v[c + k].round().clamp(0.0, 255.0) as u16) * 257));
        }
        if let (Some(o), Some(c)) = (out.normals.as_mut(), self.roles.normals) {
            o.push([v[c] as f32, v[c + 1] as f32, v[c + 2] as f32]);
        }
    }
}

impl PointSource for XyzSource {
    fn summary_hint(&self) -> &SourceInfo {
        &self.info
    }

    fn read_chunk(&mut self, out: &mut PointCloud, max: usize) -> Result<usize, IoError> {
        prepare(out, &self.info.attributes);
        let mut n = 0;
        while n < max {
            let (line_no, v) = if let Some(p) = self.pending.pop_front() {
                p
            } else {
                let line_no = self.lines.line_no + 1;
                let Some(l) = self.lines.next_line()? else { break };
                let l = l.trim();
                if is_comment(l) {
                    continue;
                }
                (line_no, parse_line(l, line_no)?)
            };
            if v.len() < self.roles.need {
                return Err(IoError::corrupt(FMT, format!("line {line_no} has {} numbers, {} expected", v.len(), self.roles.need)));
            }
            self.push(&v, out);
            n += 1;
        }
        check_finite(out, self.next)?;
        self.next += n as u64;
        Ok(n)
    }

    fn bytes_done(&self) -> u64 {
        self.pos.load(Ordering::Relaxed)
    }
}
