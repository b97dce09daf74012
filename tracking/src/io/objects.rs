//! The DESIGN.md fused-objects stream (also the format of scenario ground truth), one JSON object
//! per fusion step:
//! `{"t":1.48,"objects":[{"id":"7","class":"person","position":[x,y,z],"covariance":[[..],[..],[..]],
//! "velocity":[vx,vy,vz],"method":"raymarch","predicted":false,"degraded":false,
//! "sources":[{"camera":"cam0","track":3}]}]}`.
//!
//! `sitetwin fuse` writes it and `sitetwin eval-3d` reads it, so the reader is strict where a wrong
//! value would silently skew a metric (non-finite numbers, an id listed twice in one step, steps out
//! of time order) and lenient where the producer may differ (`covariance`, `velocity`, `sources` and
//! the flags may be absent; unknown `method` strings are kept as they are — ground truth says
//! `"truth"`).

use serde::{Deserialize, Serialize};

use crate::error::{Result, TrackingError};

/// How a position was obtained (the `method` field). Kept as text: other producers may add methods.
pub mod method {
    /// The foot ray marched into the map.
    pub const RAYMARCH: &str = "raymarch";
    /// Least-squares intersection of several cameras' rays.
    pub const TRIANGULATED: &str = "triangulated";
    /// The ground-plane homography baseline.
    pub const HOMOGRAPHY: &str = "homography";
    /// No camera saw the object at this step: predicted from its motion.
    pub const PREDICTED: &str = "predicted";
    /// Scenario ground truth.
    pub const TRUTH: &str = "truth";
}

/// One camera track that contributed to an object at this step.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSource {
    /// Camera name (its `id` in `cameras.json`).
    pub camera: String,
    /// The per-camera tracker's track id.
    pub track: u64,
}

/// One object at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FusedObject {
    /// Global object id, stable for the object's life.
    pub id: String,
    /// COCO class name, or `equipment`.
    pub class: String,
    /// Ground contact point, site frame, metres.
    pub position: [f64; 3],
    /// Position covariance, m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<[[f64; 3]; 3]>,
    /// Velocity, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 3]>,
    /// See [`method`].
    pub method: String,
    /// No camera observed it at this step.
    #[serde(default)]
    pub predicted: bool,
    /// The position fell back to weaker cues (e.g. the foot was occluded).
    #[serde(default)]
    pub degraded: bool,
    /// The camera tracks bound to it that observed it at this step.
    #[serde(default)]
    pub sources: Vec<ObjectSource>,
}

impl FusedObject {
    /// An object with a position and nothing else known: no covariance or velocity, not predicted
    /// or degraded, no sources.
    pub fn at(id: impl Into<String>, class: impl Into<String>, position: [f64; 3], method: &str) -> Self {
        FusedObject { id: id.into(), class: class.into(), position, covariance: None, velocity: None, method: method.to_string(), predicted: false, degraded: false, sources: Vec::new() }
    }
}

/// One fusion step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectsLine {
    /// Site-clock time, seconds.
    pub t: f64,
    /// Every object considered present at `t`.
    pub objects: Vec<FusedObject>,
}

impl ObjectsLine {
    /// One JSON line (no trailing newline).
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, strings and vectors cannot fail; keep the stream well-formed anyway.
        serde_json::to_string(self).unwrap_or_else(|_| format!("{{\"t\":{},\"objects\":[]}}", self.t))
    }
}

/// Parses a whole fused-objects (or truth) file. Lines must be in non-decreasing `t`; `name` is used
/// in messages.
pub fn parse(text: &str, name: &str) -> Result<Vec<ObjectsLine>> {
    let mut out: Vec<ObjectsLine> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let l: ObjectsLine = serde_json::from_str(raw).map_err(|e| TrackingError::parse(name, line, e.to_string()))?;
        check(&l).map_err(|m| TrackingError::parse(name, line, m))?;
        if let Some(prev) = out.last()
            && l.t < prev.t
        {
            return Err(TrackingError::parse(name, line, format!("t = {} is earlier than the previous line's {}", l.t, prev.t)));
        }
        out.push(l);
    }
    Ok(out)
}

fn check(l: &ObjectsLine) -> std::result::Result<(), String> {
    if !l.t.is_finite() {
        return Err("t is not finite".into());
    }
    let mut ids = std::collections::HashSet::new();
    for o in &l.objects {
        if !ids.insert(o.id.as_str()) {
            return Err(format!("object id {:?} appears twice at t = {}", o.id, l.t));
        }
        if !o.position.iter().all(|v| v.is_finite()) {
            return Err(format!("object {:?}: position is not finite", o.id));
        }
        if o.covariance.is_some_and(|c| !c.iter().flatten().all(|v| v.is_finite())) {
            return Err(format!("object {:?}: covariance is not finite", o.id));
        }
        if o.velocity.is_some_and(|v| !v.iter().all(|v| v.is_finite())) {
            return Err(format!("object {:?}: velocity is not finite", o.id));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINE: &str = r#"{"t":1.48,"objects":[{"id":"7","class":"person","position":[1,2,3],"covariance":[[1,0,0],[0,1,0],[0,0,1]],"velocity":[0,1,0],"method":"raymarch","predicted":false,"degraded":false,"sources":[{"camera":"cam0","track":3}]}]}"#;

    #[test]
    fn round_trips_and_accepts_truth_lines() {
        let v = parse(LINE, "o.jsonl").unwrap();
        assert_eq!(v[0].objects[0].sources[0].track, 3);
        assert_eq!(parse(&v[0].to_json(), "again").unwrap(), v);
        let truth = r#"{"t":0,"objects":[{"id":"w1","class":"person","position":[0,0,0],"covariance":[[0,0,0],[0,0,0],[0,0,0]],"velocity":[0,0,0],"method":"truth","predicted":false,"degraded":false,"sources":[]}]}"#;
        assert_eq!(parse(truth, "t.jsonl").unwrap()[0].objects[0].method, method::TRUTH);
    }

    #[test]
    fn refuses_what_would_skew_a_metric() {
        let twice = LINE.replace(r#"]}]}"#, r#"]},{"id":"7","class":"person","position":[0,0,0],"method":"raymarch"}]}"#);
        assert!(parse(&twice, "o").unwrap_err().to_string().contains("twice"));
        let back = format!("{LINE}\n{}", LINE.replace("1.48", "1.0"));
        assert!(parse(&back, "o").unwrap_err().to_string().contains("o:2"));
        assert!(parse(r#"{"t":1,"objects":[{"id":"a","class":"person","position":[1,2],"method":"x"}]}"#, "o").is_err());
        assert!(parse("{\"t\":1}", "o").is_err());
    }
}
