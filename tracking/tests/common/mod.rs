//! Helpers shared by the integration tests: locating the real data and loading MOT15 sequences.
#![allow(dead_code)]

use std::path::PathBuf;

use sitetwin_tracking::io::FrameDetections;
use sitetwin_tracking::io::mot::{self, MotKind, MotRow};

/// The workspace root (parent of this crate).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `$SITETWIN_SHARED_DATA`, else `<workspace>/../shared/data`; `None` (with a printed notice) when absent.
pub fn shared_data() -> Option<PathBuf> {
    let d = std::env::var("SITETWIN_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| workspace_root().join("../shared/data"));
    if d.join("mot15").is_dir() {
        Some(d)
    } else {
        eprintln!(
            "SKIP: no MOT15 data at {} (set SITETWIN_SHARED_DATA)",
            d.display()
        );
        None
    }
}

/// One MOT15 sequence.
pub struct Seq {
    pub name: String,
    pub dir: PathBuf,
    pub fps: f64,
    pub frames: Vec<FrameDetections>,
    pub gt: Vec<MotRow>,
}

/// All MOT15 sequences with det.txt, sorted by name.
pub fn mot15(root: &std::path::Path) -> Vec<Seq> {
    let base = root.join("mot15");
    let mut names: Vec<String> = std::fs::read_dir(&base)
        .expect("read mot15 dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("det.txt").exists())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|name| {
            let dir = base.join(&name);
            let read = |f: &str| std::fs::read_to_string(dir.join(f)).expect("read sequence file");
            let info = mot::parse_seqinfo(&read("seqinfo.ini"), "seqinfo.ini").expect("seqinfo");
            let det =
                mot::parse(&read("det.txt"), "det.txt", MotKind::Detections).expect("det.txt");
            let gt = mot::parse(&read("gt.txt"), "gt.txt", MotKind::GroundTruth).expect("gt.txt");
            Seq {
                name,
                dir,
                fps: info.frame_rate,
                frames: mot::group_detections(&det),
                gt,
            }
        })
        .collect()
}
