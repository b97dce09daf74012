//! `annotations_positions/NNNNNNNN.json`: one file per annotated frame, a list of people, each with
//! a global `personID`, a ground-grid `positionID` and one box per view (all −1 where the person is
//! not visible; a single −1 is a box cut by the image border and is kept).

use std::path::Path;

use serde::Deserialize;

use super::{GRID_COLS, GRID_ORIGIN, GRID_ROWS, GRID_SPACING, VIEWS, read_text};
use crate::error::{Result, TrackingError};

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct RawPerson {
    #[serde(rename = "personID")]
    person_id: i64,
    #[serde(rename = "positionID")]
    position_id: i64,
    views: Vec<RawView>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct RawView {
    view_num: i64,
    xmin: f64,
    ymin: f64,
    xmax: f64,
    ymax: f64,
}

/// One annotated person.
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    /// Global person id.
    pub person_id: i64,
    /// Ground position, site frame (z = 0), metres.
    pub position: [f64; 3],
    /// The box `[xmin, ymin, xmax, ymax]` in each view (index = view number), `None` where not
    /// visible. Not clipped: annotations may extend past the image.
    pub boxes: [Option<[f64; 4]>; VIEWS],
}

/// One annotated frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotatedFrame {
    /// The video frame number (the file name).
    pub number: u64,
    /// Its people.
    pub people: Vec<Person>,
}

/// The ground position of a grid cell: 480 × 1440 cells of 2.5 cm, X first, origin (−3, −9) m.
pub fn ground_position(position_id: i64) -> Option<[f64; 3]> {
    if !(0..GRID_COLS * GRID_ROWS).contains(&position_id) {
        return None;
    }
    Some([
        GRID_ORIGIN[0] + GRID_SPACING * (position_id % GRID_COLS) as f64,
        GRID_ORIGIN[1] + GRID_SPACING * (position_id / GRID_COLS) as f64,
        0.0,
    ])
}

/// Every `<digits>.json` in `dir/annotations_positions`, sorted by frame number; other files are
/// ignored. Errors when there are none, on a malformed file, and on a frame number given twice.
pub(crate) fn read_all(dir: &Path) -> Result<Vec<AnnotatedFrame>> {
    let folder = dir.join("annotations_positions");
    let entries = std::fs::read_dir(&folder).map_err(|e| TrackingError::Io { context: folder.display().to_string(), source: e })?;
    let mut files: Vec<(u64, std::path::PathBuf)> = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| TrackingError::Io { context: folder.display().to_string(), source: e })?.path();
        let Some(stem) = path.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_suffix(".json")) else { continue };
        if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let number: u64 = stem.parse().map_err(|_| TrackingError::Input(format!("{}: frame number too large", path.display())))?;
        files.push((number, path));
    }
    files.sort();
    if files.is_empty() {
        return Err(TrackingError::Input(format!("{}: no annotation files (NNNNNNNN.json)", folder.display())));
    }
    if let Some(w) = files.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(TrackingError::Input(format!("frame {} is annotated twice ({} and {})", w[0].0, w[0].1.display(), w[1].1.display())));
    }
    files.iter().map(|(number, path)| read_frame(*number, path)).collect()
}

fn read_frame(number: u64, path: &Path) -> Result<AnnotatedFrame> {
    let (text, name) = read_text(path)?;
    let raw: Vec<RawPerson> = serde_json::from_str(&text).map_err(|e| TrackingError::parse(&name, e.line(), e.to_string()))?;
    let mut people = Vec::with_capacity(raw.len());
    let mut ids = std::collections::HashSet::new();
    for (k, p) in raw.into_iter().enumerate() {
        let bad = |m: String| TrackingError::Input(format!("{name}: person {k} (personID {}): {m}", p.person_id));
        if !ids.insert(p.person_id) {
            return Err(bad("listed twice".into()));
        }
        let position = ground_position(p.position_id).ok_or_else(|| bad(format!("positionID {} is off the 480 × 1440 grid", p.position_id)))?;
        let mut boxes = [None; VIEWS];
        for v in &p.views {
            let view = usize::try_from(v.view_num).ok().filter(|&i| i < VIEWS).ok_or_else(|| bad(format!("viewNum {} is not 0–{}", v.view_num, VIEWS - 1)))?;
            let b = [v.xmin, v.ymin, v.xmax, v.ymax];
            if !b.iter().all(|c| c.is_finite() && c.abs() < 1e6) {
                return Err(bad(format!("view {view}: box {b:?} is not finite")));
            }
            if boxes[view].is_some() {
                return Err(bad(format!("view {view} given twice")));
            }
            // All −1 (or no area) is WILDTRACK's "not visible".
            if b[2] > b[0] && b[3] > b[1] {
                boxes[view] = Some(b);
            }
        }
        people.push(Person { person_id: p.person_id, position, boxes });
    }
    Ok(AnnotatedFrame { number, people })
}
