//! The DESIGN.md detections stream, one JSON object per line and camera frame:
//! `{"camera":"cam0","frame":12,"t":1.48,"detections":[{"bbox":[x1,y1,x2,y2],"score":0.91,
//! "class":"person","keypoints":[[u,v,conf],…],"embedding":[…]}]}`.
//!
//! One camera is tracked at a time: with several cameras in the file the caller must pick one
//! (an error lists the cameras otherwise). Lines are sorted by frame (stable); the same frame twice
//! for the chosen camera is an error. Boxes must be finite with `x2 ≥ x1`, `y2 ≥ y1`; scores finite;
//! keypoints exactly 17 when present; embeddings finite.
//!
//! A line may carry the camera's motion since its previous frame, `"motion":[[a,b,tx],[c,d,ty]]`
//! (a 2×3 affine in pixels, [`crate::gmc::Affine2`]); the server's video ingest writes it
//! ([`to_line`]) after measuring it from the decoded frames. It must be exactly 2 rows of 3 finite
//! numbers.

use serde::{Deserialize, Serialize};

use super::FrameDetections;
use crate::detection::{BBox, COCO17_KEYPOINTS, Detection, Keypoint};
use crate::error::{Result, TrackingError};
use crate::gmc::Affine2;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Line {
    camera: String,
    frame: u64,
    #[serde(default)]
    t: Option<f64>,
    detections: Vec<JsonDetection>,
    /// Read loosely and checked by [`motion`]: serde's own errors for a fixed-size array
    /// ("trailing characters") would not say what shape was wanted.
    #[serde(default)]
    motion: Option<Vec<Vec<f64>>>,
}

/// The line's `motion`: exactly `[[a, b, tx], [c, d, ty]]`, all finite.
fn motion(raw: Option<Vec<Vec<f64>>>, name: &str, line: usize) -> Result<Option<Affine2>> {
    let Some(rows) = raw else { return Ok(None) };
    let shape = |m: String| {
        TrackingError::parse(
            name,
            line,
            format!("motion must be [[a,b,tx],[c,d,ty]]: {m}"),
        )
    };
    let rows: [Vec<f64>; 2] = rows
        .try_into()
        .map_err(|r: Vec<Vec<f64>>| shape(format!("{} rows", r.len())))?;
    let mut m = [[0.0; 3]; 2];
    for (k, (row, out)) in rows.into_iter().zip(&mut m).enumerate() {
        *out = row
            .try_into()
            .map_err(|r: Vec<f64>| shape(format!("row {k} has {} numbers", r.len())))?;
    }
    if !m.iter().flatten().all(|v| v.is_finite()) {
        return Err(shape(format!("{m:?} is not finite")));
    }
    Ok(Some(Affine2(m)))
}

/// A line as written: the same fields, borrowed, absent options left out.
#[derive(Serialize)]
struct OutLine<'a> {
    camera: &'a str,
    frame: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    t: Option<f64>,
    detections: Vec<OutDetection<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    motion: Option<[[f64; 3]; 2]>,
}

#[derive(Serialize)]
struct OutDetection<'a> {
    bbox: [f64; 4],
    score: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    class: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    keypoints: Option<&'a [Keypoint]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    embedding: Option<&'a [f32]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonDetection {
    bbox: [f64; 4],
    score: f64,
    #[serde(default)]
    class: Option<String>,
    #[serde(default)]
    keypoints: Option<Vec<Keypoint>>,
    #[serde(default)]
    embedding: Option<Vec<f32>>,
}

fn convert(d: JsonDetection, name: &str, line: usize, k: usize) -> Result<Detection> {
    let [x1, y1, x2, y2] = d.bbox;
    let bad = |m: String| TrackingError::parse(name, line, format!("detection {k}: {m}"));
    if !d.bbox.iter().all(|v| v.is_finite()) {
        return Err(bad(format!("bbox {:?} is not finite", d.bbox)));
    }
    if x2 < x1 || y2 < y1 {
        return Err(bad(format!(
            "bbox {:?} has negative size (want [x1,y1,x2,y2])",
            d.bbox
        )));
    }
    if !d.score.is_finite() {
        return Err(bad("score is not finite".into()));
    }
    let keypoints = match d.keypoints {
        None => None,
        Some(v) => {
            let arr: [Keypoint; COCO17_KEYPOINTS] = v.try_into().map_err(|v: Vec<Keypoint>| {
                bad(format!("{} keypoints, COCO-17 needs 17", v.len()))
            })?;
            if !arr.iter().flatten().all(|x| x.is_finite()) {
                return Err(bad("keypoints are not finite".into()));
            }
            Some(Box::new(arr))
        }
    };
    if d.embedding
        .as_ref()
        .is_some_and(|e| !e.iter().all(|x| x.is_finite()))
    {
        return Err(bad("embedding is not finite".into()));
    }
    Ok(Detection {
        bbox: BBox { x1, y1, x2, y2 },
        score: d.score,
        class: d.class,
        keypoints,
        embedding: d.embedding,
    })
}

/// Parses every line of the JSONL text: `(camera, frame)` pairs in file order (all cameras).
pub fn parse_all(text: &str, name: &str) -> Result<Vec<(String, FrameDetections)>> {
    let mut frames: Vec<(String, FrameDetections)> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let l: Line = serde_json::from_str(raw)
            .map_err(|e| TrackingError::parse(name, line, e.to_string()))?;
        if l.t.is_some_and(|t| !t.is_finite()) {
            return Err(TrackingError::parse(name, line, "t is not finite"));
        }
        let motion = motion(l.motion, name, line)?;
        let dets = l
            .detections
            .into_iter()
            .enumerate()
            .map(|(k, d)| convert(d, name, line, k))
            .collect::<Result<Vec<_>>>()?;
        frames.push((
            l.camera,
            FrameDetections {
                frame: l.frame,
                t: l.t,
                detections: dets,
                motion,
            },
        ));
    }
    Ok(frames)
}

/// One JSONL line (no newline) for `frame` of `camera`, as [`parse_all`] reads it back. Fails only
/// for values JSON cannot hold (a non-finite box, score, time or motion), which validated frames
/// do not have.
pub fn to_line(camera: &str, frame: &FrameDetections) -> Result<String> {
    let line = OutLine {
        camera,
        frame: frame.frame,
        t: frame.t,
        detections: frame
            .detections
            .iter()
            .map(|d| OutDetection {
                bbox: [d.bbox.x1, d.bbox.y1, d.bbox.x2, d.bbox.y2],
                score: d.score,
                class: d.class.as_deref(),
                keypoints: d.keypoints.as_deref().map(|k| k.as_slice()),
                embedding: d.embedding.as_deref(),
            })
            .collect(),
        motion: frame.motion.map(|m| m.0),
    };
    let finite = |v: f64| v.is_finite();
    let all_finite = line.t.is_none_or(finite)
        && line
            .motion
            .is_none_or(|m| m.iter().flatten().copied().all(finite))
        && line
            .detections
            .iter()
            .all(|d| d.bbox.iter().copied().all(finite) && finite(d.score));
    if !all_finite {
        return Err(TrackingError::Input(format!(
            "camera {camera:?} frame {}: a non-finite value cannot be written as JSON",
            frame.frame
        )));
    }
    serde_json::to_string(&line)
        .map_err(|e| TrackingError::Input(format!("camera {camera:?} frame {}: {e}", frame.frame)))
}

/// Parses the JSONL text and returns the frames of `camera` (or of the only camera in the file).
pub fn parse(text: &str, name: &str, camera: Option<&str>) -> Result<Vec<FrameDetections>> {
    let frames = parse_all(text, name)?;
    let mut cameras: Vec<String> = Vec::new();
    for (c, _) in &frames {
        if !cameras.contains(c) {
            cameras.push(c.clone());
        }
    }
    let chosen = match camera {
        Some(c) => {
            if !cameras.iter().any(|x| x == c) {
                return Err(TrackingError::Input(format!(
                    "{name}: no detections for camera {c:?} (cameras: {})",
                    cameras.join(", ")
                )));
            }
            c.to_string()
        }
        None => match cameras.as_slice() {
            [] => String::new(),
            [one] => one.clone(),
            many => {
                return Err(TrackingError::Input(format!(
                    "{name} holds several cameras ({}); pick one with --camera",
                    many.join(", ")
                )));
            }
        },
    };
    let mut out: Vec<FrameDetections> = frames
        .into_iter()
        .filter(|(c, _)| *c == chosen)
        .map(|(_, f)| f)
        .collect();
    out.sort_by_key(|f| f.frame);
    if let Some(w) = out.windows(2).find(|w| w[0].frame == w[1].frame) {
        return Err(TrackingError::Input(format!(
            "{name}: frame {} appears twice for camera {chosen:?}",
            w[0].frame
        )));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picks_camera_and_validates() {
        let text = r#"{"camera":"a","frame":2,"t":0.2,"detections":[{"bbox":[0,0,10,20],"score":0.9,"class":"person"}]}
{"camera":"b","frame":1,"detections":[]}
{"camera":"a","frame":1,"t":0.1,"detections":[]}"#;
        assert!(
            parse(text, "d", None)
                .unwrap_err()
                .to_string()
                .contains("pick one with --camera")
        );
        let a = parse(text, "d", Some("a")).unwrap();
        assert_eq!(a.iter().map(|f| f.frame).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(a[1].detections[0].bbox.y2, 20.0);
        assert!(parse(text, "d", Some("z")).is_err());
        let bad = r#"{"camera":"a","frame":1,"detections":[{"bbox":[10,0,0,20],"score":0.9}]}"#;
        assert!(
            parse(bad, "d", None)
                .unwrap_err()
                .to_string()
                .contains("negative size")
        );
        let bad = r#"{"camera":"a","frame":1,"detections":[{"bbox":[0,0,1,1],"score":0.9,"keypoints":[[1,2,0.5]]}]}"#;
        assert!(
            parse(bad, "d", None)
                .unwrap_err()
                .to_string()
                .contains("COCO-17 needs 17")
        );
        assert!(
            parse("{\"camera\":1}", "d", None)
                .unwrap_err()
                .to_string()
                .starts_with("d:1:")
        );
    }

    #[test]
    fn motion_is_read_validated_and_written_back() {
        let text = r#"{"camera":"a","frame":3,"t":0.3,"detections":[{"bbox":[0,0,10,20],"score":0.9,"class":"person"}],"motion":[[1.0001,-0.002,3.5],[0.002,1.0001,-1.25]]}
{"camera":"a","frame":4,"detections":[]}"#;
        let frames = parse(text, "d", None).unwrap();
        assert_eq!(
            frames[0].motion,
            Some(Affine2([[1.0001, -0.002, 3.5], [0.002, 1.0001, -1.25]]))
        );
        assert_eq!(frames[1].motion, None);
        let again: Vec<FrameDetections> = frames
            .iter()
            .map(|f| to_line("a", f).unwrap())
            .flat_map(|l| parse(&l, "again", None).unwrap())
            .collect();
        assert_eq!(again, frames);
        assert!(
            !to_line("a", &frames[1]).unwrap().contains("motion"),
            "no motion, no field"
        );
        for (bad, why) in [
            (
                r#"{"camera":"a","frame":1,"detections":[],"motion":[[1,0,0]]}"#,
                "[[a,b,tx],[c,d,ty]]: 1 rows",
            ),
            (
                r#"{"camera":"a","frame":1,"detections":[],"motion":[[1,0,0,0],[0,1,0]]}"#,
                "row 0 has 4 numbers",
            ),
            (
                r#"{"camera":"a","frame":1,"detections":[],"motion":[[1,0,"x"],[0,1,0]]}"#,
                "invalid type",
            ),
            (
                r#"{"camera":"a","frame":1,"detections":[],"motion":[[1,0,1e999],[0,1,0]]}"#,
                "out of range",
            ),
        ] {
            let err = parse(bad, "d", None).unwrap_err().to_string();
            assert!(err.starts_with("d:1:") && err.contains(why), "{bad}: {err}");
        }
        let mut nan = frames[0].clone();
        nan.motion = Some(Affine2([[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]]));
        assert!(to_line("a", &nan).is_err());
    }
}
