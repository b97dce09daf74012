//! The benchmark's websocket clients: one per camera sending its frames on the wall clock to
//! `/api/v1/cameras/{cid}/ingest`, and the viewers reading `/api/v1/sites/{id}/live`.
//!
//! Every frame sent is recorded in one [`Sent`] log, in time order across all cameras (the frame's
//! `t` is the epoch time taken under the log's lock). A viewer's latency for a step at `t` is its
//! receive time minus the send time of the newest frame with a `t` at or before the step's: the
//! wait from the last input that step could hold to a viewer having it.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use rand::SeedableRng;
use rand::rngs::StdRng;
use tokio::time::{Instant, MissedTickBehavior};
use tokio_tungstenite::tungstenite::Message;

use super::people::{Crowd, line};
use super::site::BenchCamera;

/// The time-ordered log of every frame sent: (`t` in seconds, as sent; when it was sent).
#[derive(Default)]
pub struct Sent(Mutex<Vec<(f64, Instant)>>);

impl Sent {
    /// Takes the frame time now (µs precision, as the server logs it) and records it.
    fn stamp(&self) -> f64 {
        let mut log = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let t = crate::timestamps::now_micros() as f64 / 1e6;
        log.push((t, Instant::now()));
        t
    }

    /// When the newest frame with a time at or before `t` was sent.
    fn newest_at(&self, t: f64) -> Option<Instant> {
        let log = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let k = log.partition_point(|(s, _)| *s <= t + 5e-7);
        k.checked_sub(1).map(|k| log[k].1)
    }
}

/// The schedule every client follows.
#[derive(Clone, Copy)]
pub struct Schedule {
    /// Clients start sending/reading now.
    pub start: Instant,
    /// Counting starts here (after the warm-up).
    pub measure_from: Instant,
    /// And ends here; the clients stop.
    pub stop_at: Instant,
}

/// How long a camera waits for its last acks after it stopped sending.
const ACK_PATIENCE: Duration = Duration::from_secs(60);

/// What one camera client saw in the measured period.
#[derive(Default)]
pub struct IngestStats {
    /// Frames sent.
    pub sent: u64,
    /// Frames acknowledged.
    pub acked: u64,
    /// Send → ack, milliseconds.
    pub ack_ms: Vec<f64>,
    /// Detections in the frames sent.
    pub detections: u64,
    /// Error messages or a dropped connection.
    pub errors: u64,
}

/// Streams `camera`'s frames at `fps` until the schedule ends.
pub async fn camera(addr: SocketAddr, camera: Arc<BenchCamera>, crowd: Arc<Crowd>, fps: f64, phase: Duration, sent_log: Arc<Sent>, at: Schedule) -> IngestStats {
    let mut stats = IngestStats::default();
    let url = format!("ws://{addr}/api/v1/cameras/{}/ingest", camera.id);
    let ws = match tokio_tungstenite::connect_async(url).await {
        Ok((ws, _)) => ws,
        Err(e) => {
            eprintln!("bench-live: camera {} cannot connect: {e}", camera.name);
            stats.errors += 1;
            return stats;
        }
    };
    let (mut sink, mut stream) = ws.split();
    let inflight: Arc<Mutex<VecDeque<(Instant, bool)>>> = Arc::default();
    let reader = tokio::spawn({
        let inflight = inflight.clone();
        async move {
            let mut s = IngestStats::default();
            while let Some(Ok(msg)) = stream.next().await {
                let Message::Text(text) = msg else { continue };
                let now = Instant::now();
                let v: serde_json::Value = serde_json::from_str(text.as_str()).unwrap_or_default();
                if v["type"] != "ack" {
                    s.errors += 1;
                    continue;
                }
                let Some((at_send, measured)) = inflight.lock().unwrap_or_else(|e| e.into_inner()).pop_front() else { continue };
                if measured {
                    s.acked += v["accepted"].as_u64().unwrap_or(0);
                    s.ack_ms.push((now - at_send).as_secs_f64() * 1e3);
                }
            }
            s
        }
    });
    let mut rng = StdRng::seed_from_u64(0x5eed ^ camera.name.len() as u64 ^ (phase.as_nanos() as u64));
    let mut ticks = tokio::time::interval_at(at.start + phase, Duration::from_secs_f64(1.0 / fps));
    // A live camera that falls behind drops frames; it does not send a burst of old ones.
    ticks.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut frame = 0u64;
    loop {
        let now = ticks.tick().await;
        if now >= at.stop_at {
            break;
        }
        // The line is made with the time it is sent at; the positions need only be close to it.
        let t_approx = crate::timestamps::now_micros() as f64 / 1e6;
        let feet = crowd.feet(&camera.ground, t_approx);
        let t = sent_log.stamp();
        let (text, boxes) = line(&camera, frame, t, &feet, &mut rng);
        let measured = Instant::now() >= at.measure_from;
        inflight.lock().unwrap_or_else(|e| e.into_inner()).push_back((Instant::now(), measured));
        if sink.send(Message::text(text)).await.is_err() {
            stats.errors += 1;
            break;
        }
        if measured {
            stats.sent += 1;
            stats.detections += boxes as u64;
        }
        frame += 1;
    }
    // Close; the reader ends with the server's close, after the last acks (a backlog may hold
    // them for seconds).
    let _ = sink.send(Message::Close(None)).await;
    let mut reader = reader;
    let read = match tokio::time::timeout(ACK_PATIENCE, &mut reader).await {
        Ok(r) => r.ok(),
        Err(_) => {
            reader.abort();
            None
        }
    };
    if let Some(r) = read {
        stats.acked = r.acked;
        stats.ack_ms = r.ack_ms;
        stats.errors += r.errors;
    }
    stats
}

/// What one viewer saw in the measured period.
#[derive(Default)]
pub struct ViewerStats {
    /// Steps received.
    pub steps: u64,
    /// Steps the server said this client skipped (it was not ready for them).
    pub skipped: u64,
    /// Step latencies, milliseconds.
    pub latency_ms: Vec<f64>,
    /// The connection failed or dropped.
    pub errors: u64,
}

#[derive(serde::Deserialize)]
struct Head {
    #[serde(rename = "type")]
    kind: String,
    t: f64,
    #[serde(default)]
    skipped: u64,
}

/// Reads the site's live websocket until the schedule ends.
pub async fn viewer(addr: SocketAddr, site_id: String, sent_log: Arc<Sent>, at: Schedule) -> ViewerStats {
    let mut stats = ViewerStats::default();
    let url = format!("ws://{addr}/api/v1/sites/{site_id}/live");
    let mut ws = match tokio_tungstenite::connect_async(url).await {
        Ok((ws, _)) => ws,
        Err(e) => {
            eprintln!("bench-live: a viewer cannot connect: {e}");
            stats.errors += 1;
            return stats;
        }
    };
    loop {
        let msg = match tokio::time::timeout_at(at.stop_at, ws.next()).await {
            Err(_) => break,
            Ok(Some(Ok(m))) => m,
            Ok(_) => {
                stats.errors += 1;
                break;
            }
        };
        let now = Instant::now();
        let Message::Text(text) = msg else { continue };
        if now < at.measure_from {
            continue;
        }
        // Only the envelope is read: decoding every object 200 times would load the machine more
        // than the server's fan-out does.
        let Ok(head) = serde_json::from_str::<Head>(text.as_str()) else {
            stats.errors += 1;
            continue;
        };
        if head.kind != "step" {
            continue;
        }
        stats.steps += 1;
        stats.skipped += head.skipped;
        if let Some(sent) = sent_log.newest_at(head.t) {
            stats.latency_ms.push((now - sent).as_secs_f64() * 1e3);
        }
    }
    let _ = ws.close(None).await;
    stats
}
