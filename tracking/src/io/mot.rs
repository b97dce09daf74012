//! MOTChallenge text files: `frame, id, x, y, w, h, conf, [class | x3d], [visibility | y3d], [z3d]`,
//! comma separated (whitespace also accepted, as py-motmetrics does), one box per line, `(x, y)` the
//! top-left corner in the file's own (1-based) pixel convention — we never shift coordinates.
//!
//! Documented handling of bad input:
//! - a field that is not a finite number, a frame that is not a non-negative integer, an id that is
//!   not an integer, or too few columns: **error** with file, line and column;
//! - negative width or height: **error** (zero is accepted: it just never overlaps anything);
//! - frames out of order: **accepted** and sorted (stably, so equal frames keep file order);
//! - for ground truth and results, the same id twice in one frame: **error** (the metrics would be
//!   undefined);
//! - blank lines are skipped.

use std::fmt::Write as _;

use super::FrameDetections;
use crate::detection::{BBox, Detection};
use crate::error::{Result, TrackingError};

/// What a file holds; decides which columns are required.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotKind {
    /// `det.txt`: at least 7 columns (the score is required); the id is ignored (usually -1).
    Detections,
    /// `gt.txt`: at least 6 columns; a missing confidence counts as 1.
    GroundTruth,
    /// Tracker results: at least 6 columns; a missing score counts as 1.
    Results,
}

/// One line of a MOTChallenge file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotRow {
    /// Frame number as written (1-based in MOTChallenge).
    pub frame: u64,
    /// Object / track id (-1 in detection files).
    pub id: i64,
    /// The box.
    pub bbox: BBox,
    /// Column 7: detector score, or the "consider" flag of ground truth (0 = ignore).
    pub conf: f64,
    /// Column 8 when present: the class in MOT16+ ground truth (x3d, usually -1, in MOT15).
    pub class: Option<f64>,
}

fn number(field: &str, name: &str, line: usize, col: usize, what: &str) -> Result<f64> {
    let v: f64 = field.trim().parse().map_err(|_| {
        TrackingError::parse(
            name,
            line,
            format!("column {col} ({what}): {field:?} is not a number"),
        )
    })?;
    if !v.is_finite() {
        return Err(TrackingError::parse(
            name,
            line,
            format!("column {col} ({what}): {field:?} is not finite"),
        ));
    }
    Ok(v)
}

/// Parses a whole MOTChallenge file. Rows come back sorted by frame (stable).
pub fn parse(text: &str, name: &str, kind: MotKind) -> Result<Vec<MotRow>> {
    let min_cols = if kind == MotKind::Detections { 7 } else { 6 };
    let mut rows = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let s = raw.trim();
        if s.is_empty() {
            continue;
        }
        let fields: Vec<&str> = if s.contains(',') {
            s.split(',').map(str::trim).collect()
        } else {
            s.split_whitespace().collect()
        };
        if fields.len() < min_cols {
            return Err(TrackingError::parse(
                name,
                line,
                format!(
                    "{} columns, need at least {min_cols} (frame,id,x,y,w,h{})",
                    fields.len(),
                    if min_cols == 7 { ",score" } else { "" }
                ),
            ));
        }
        let frame = number(fields[0], name, line, 1, "frame")?;
        if frame < 0.0 || frame.fract() != 0.0 {
            return Err(TrackingError::parse(
                name,
                line,
                format!(
                    "column 1 (frame): {} is not a non-negative integer",
                    fields[0]
                ),
            ));
        }
        let id = number(fields[1], name, line, 2, "id")?;
        if id.fract() != 0.0 {
            return Err(TrackingError::parse(
                name,
                line,
                format!("column 2 (id): {} is not an integer", fields[1]),
            ));
        }
        let x = number(fields[2], name, line, 3, "x")?;
        let y = number(fields[3], name, line, 4, "y")?;
        let w = number(fields[4], name, line, 5, "width")?;
        let h = number(fields[5], name, line, 6, "height")?;
        if w < 0.0 || h < 0.0 {
            return Err(TrackingError::parse(
                name,
                line,
                format!("negative box size {w} x {h}"),
            ));
        }
        let conf = match fields.get(6) {
            Some(f) => number(
                f,
                name,
                line,
                7,
                if kind == MotKind::GroundTruth {
                    "confidence"
                } else {
                    "score"
                },
            )?,
            None => 1.0,
        };
        let class = match fields.get(7) {
            Some(f) => Some(number(f, name, line, 8, "class")?),
            None => None,
        };
        rows.push(MotRow {
            frame: frame as u64,
            id: id as i64,
            bbox: BBox::from_tlwh(x, y, w, h),
            conf,
            class,
        });
    }
    rows.sort_by_key(|r| r.frame);
    if kind != MotKind::Detections {
        check_unique_ids(&rows, name)?;
    }
    Ok(rows)
}

fn check_unique_ids(rows: &[MotRow], name: &str) -> Result<()> {
    let mut start = 0;
    while start < rows.len() {
        let f = rows[start].frame;
        let end = start + rows[start..].iter().take_while(|r| r.frame == f).count();
        let mut ids: Vec<i64> = rows[start..end].iter().map(|r| r.id).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(TrackingError::Input(format!(
                "{name}: id {} appears twice in frame {f}",
                w[0]
            )));
        }
        start = end;
    }
    Ok(())
}

/// Groups detection rows (sorted by frame) into frames.
pub fn group_detections(rows: &[MotRow]) -> Vec<FrameDetections> {
    let mut out: Vec<FrameDetections> = Vec::new();
    for r in rows {
        if out.last().map(|f| f.frame) != Some(r.frame) {
            out.push(FrameDetections {
                frame: r.frame,
                t: None,
                detections: Vec::new(),
                motion: None,
            });
        }
        if let Some(f) = out.last_mut() {
            f.detections.push(Detection::new(r.bbox, r.conf));
        }
    }
    out
}

/// The fields of a MOTChallenge `seqinfo.ini` the tracker needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeqInfo {
    /// `frameRate`.
    pub frame_rate: f64,
    /// `seqLength` (number of frames).
    pub seq_length: u64,
}

/// Parses `seqinfo.ini` (`key=value` lines; `frameRate` and `seqLength` required).
pub fn parse_seqinfo(text: &str, name: &str) -> Result<SeqInfo> {
    let get = |key: &str| -> Result<f64> {
        let (line, v) = text
            .lines()
            .enumerate()
            .find_map(|(k, l)| {
                l.split_once('=')
                    .filter(|(a, _)| a.trim() == key)
                    .map(|(_, v)| (k + 1, v.trim()))
            })
            .ok_or_else(|| TrackingError::Input(format!("{name}: no {key}=")))?;
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x > 0.0)
            .ok_or_else(|| {
                TrackingError::parse(name, line, format!("{key}={v} is not a positive number"))
            })
    };
    Ok(SeqInfo {
        frame_rate: get("frameRate")?,
        seq_length: get("seqLength")? as u64,
    })
}

/// Writes result rows as `frame,id,x,y,w,h,score,-1,-1,-1` (MOTChallenge result format).
pub fn format_results(rows: &[MotRow]) -> String {
    let mut s = String::with_capacity(rows.len() * 48);
    for r in rows {
        let [x, y, w, h] = r.bbox.to_tlwh();
        let _ = writeln!(
            s,
            "{},{},{:.3},{:.3},{:.3},{:.3},{:.4},-1,-1,-1",
            r.frame, r.id, x, y, w, h, r.conf
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str, kind: MotKind) -> String {
        parse(text, "f.txt", kind).unwrap_err().to_string()
    }

    #[test]
    fn malformed_records_name_line_and_column() {
        assert_eq!(
            err("1,-1,1,2,3,4,0.9\n1,-1,1,x,3,4,0.9\n", MotKind::Detections),
            "f.txt:2: column 4 (y): \"x\" is not a number"
        );
        assert!(err("1,-1,1,2,-3,4,0.9", MotKind::Detections).contains("negative box size"));
        assert!(err("1,-1,1,2,3,4", MotKind::Detections).contains("need at least 7"));
        assert!(
            err("1.5,-1,1,2,3,4,0.9", MotKind::Detections).contains("not a non-negative integer")
        );
        assert!(err("1,-1,1,2,nan,4,0.9", MotKind::Detections).contains("not finite"));
        assert!(
            err("1,3,1,2,3,4,1\n1,3,5,6,3,4,1", MotKind::GroundTruth)
                .contains("id 3 appears twice in frame 1")
        );
    }

    #[test]
    fn unsorted_frames_are_sorted_stably_and_grouped() {
        let rows = parse(
            "3,-1,0,0,1,1,0.9\n\n1,-1,5,0,1,1,0.8\n3 -1 7 0 1 1 0.7\n",
            "f",
            MotKind::Detections,
        )
        .unwrap();
        let frames: Vec<u64> = rows.iter().map(|r| r.frame).collect();
        assert_eq!(frames, vec![1, 3, 3]);
        assert_eq!(rows[1].bbox.x1, 0.0);
        assert_eq!(rows[2].bbox.x1, 7.0);
        let g = group_detections(&rows);
        assert_eq!(g.len(), 2);
        assert_eq!(g[1].detections.len(), 2);
    }

    #[test]
    fn results_round_trip() {
        let rows = parse("1,7,10.5,20,30,40,0.95,-1,-1,-1\n", "r", MotKind::Results).unwrap();
        let again = parse(&format_results(&rows), "r2", MotKind::Results).unwrap();
        assert_eq!(rows, again);
    }
}
