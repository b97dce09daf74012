//! Replaying the demo cameras' detection streams in real time, in a loop, into the live pipeline:
//! each frame is re-stamped with the wall clock (seconds since the Unix epoch, as live cameras send)
//! and posted to its camera's ingest endpoint when its time comes. Frame numbers keep counting
//! across loops, so the trackers see one long stream, not a restart.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use serde_json::Value;

use super::api::send_bytes;
use super::seed::DemoSite;
use crate::api::AppState;
use crate::cli::CliError;

struct Frame {
    t: f64,
    camera_id: String,
    frame: u64,
    line: Value,
}

/// Replays until the server stops; errors are logged and the replay goes on.
pub async fn replay_forever(state: AppState, site: DemoSite) -> Result<(), CliError> {
    let text = tokio::fs::read_to_string(site.scenario.join("detections.jsonl")).await.map_err(|e| CliError::Failed(format!("detections.jsonl: {e}")))?;
    let mut frames = Vec::new();
    for raw in text.lines().filter(|l| !l.trim().is_empty()) {
        let line: Value = serde_json::from_str(raw).map_err(|e| CliError::Failed(format!("detections.jsonl: {e}")))?;
        let name = line["camera"].as_str().unwrap_or_default();
        let Some((_, id)) = site.cameras.iter().find(|(n, _)| n == name) else { continue };
        let (Some(t), Some(frame)) = (line["t"].as_f64(), line["frame"].as_u64()) else { continue };
        frames.push(Frame { t, camera_id: id.clone(), frame, line });
    }
    if frames.is_empty() {
        return Err(CliError::Failed("the demo scenario has no detections for its cameras".into()));
    }
    frames.sort_by(|a, b| a.t.total_cmp(&b.t));
    let t0 = frames[0].t;
    let last = frames[frames.len() - 1].t;
    let frames_per_loop = frames.iter().map(|f| f.frame).max().unwrap_or(0) + 1;
    // One frame period after the last frame the next loop starts.
    let period = (last - t0) + (last - t0) / frames_per_loop.max(1) as f64;
    let epoch0 = crate::timestamps::now_micros() as f64 / 1e6 + 1.0;
    let start = Instant::now() + Duration::from_secs(1);
    eprintln!("demo: replaying {} frames of {} cameras in real time, every {period:.1} s", frames.len(), site.cameras.len());
    for round in 0u64.. {
        let mut k = 0;
        while k < frames.len() {
            // All frames of one instant, one batch per camera.
            let t = frames[k].t;
            let offset = (t - t0) + round as f64 * period;
            tokio::time::sleep_until((start + Duration::from_secs_f64(offset)).into()).await;
            let mut batches: BTreeMap<&str, Vec<String>> = BTreeMap::new();
            while k < frames.len() && frames[k].t - t < 1e-3 {
                let f = &frames[k];
                let mut line = f.line.clone();
                line["t"] = Value::from(epoch0 + (f.t - t0) + round as f64 * period);
                line["frame"] = Value::from(f.frame + round * frames_per_loop);
                batches.entry(f.camera_id.as_str()).or_default().push(line.to_string());
                k += 1;
            }
            for (camera_id, lines) in batches {
                let uri = format!("/api/v1/cameras/{camera_id}/detections");
                match send_bytes(&state, &uri, "application/x-ndjson", lines.join("\n").into_bytes()).await {
                    Ok((200, _)) => {}
                    Ok((status, body)) => tracing::warn!(status, %body, "demo replay: a batch was refused"),
                    Err(e) => tracing::warn!(error = %e, "demo replay: a batch failed"),
                }
            }
        }
    }
    Ok(())
}
