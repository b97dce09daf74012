//! One live websocket client: `{"type":"snapshot",…}` with the newest step (or, before the site's
//! first step, an empty one at the server's current time, `seq` 0), then
//! `{"type":"step",…}` for each newer step the client is ready for, with `skipped` when it missed
//! some. Each message is the step's JSON (`site_id`, `t`, `map_version`, `objects` as
//! `FusedPosition`) with `type` and `seq` (the site's step sequence number) in front.
//!
//! The client task only ever holds the newest step: while a send waits on a slow client, newer
//! steps replace each other in the hub, and the next message is the newest. A client that takes
//! no data for the send timeout or answers no ping for two ping intervals is dropped
//! ([`SessionTiming`](super::hub::SessionTiming)). The connection closes with 1000 when the site
//! is deleted and 1001 when the server shuts down (or the client stopped answering).

use std::fmt::Write;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::{CloseFrame, Message, WebSocket, close_code};
use tokio::time::{Instant, MissedTickBehavior};

use super::{Filter, LiveHub, LiveStep};
use crate::twin::FusedStep;

/// Why a session ended (for the log).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum End {
    ClientGone,
    SiteDeleted,
    Shutdown,
    Unresponsive,
}

/// Serves one client of `site_id` until it leaves, the site is deleted or the server stops.
pub async fn run(mut socket: WebSocket, hub: Arc<LiveHub>, site_id: String, filter: Filter) {
    let _guard = hub.client();
    let timing = hub.timing();
    let (ping_every, limit) = (timing.ping_interval, timing.send_timeout);
    let mut shutdown = hub.shutdown_signal();
    let mut rx = hub.subscribe(&site_id);
    let first = rx.borrow_and_update().clone();
    let end = 'session: {
        if *shutdown.borrow_and_update() {
            break 'session End::Shutdown;
        }
        let snapshot = match &first {
            Some(step) => message("snapshot", step.seq, 0, step, &filter),
            None => {
                let empty = FusedStep { site_id: site_id.clone(), t: crate::timestamps::now_micros() as f64 / 1e6, map_version: None, objects: vec![] };
                envelope("snapshot", 0, 0, &serde_json::to_string(&empty).unwrap_or_default())
            }
        };
        if !send(&mut socket, limit, Message::Text(snapshot.into())).await {
            break 'session End::ClientGone;
        }
        let mut last_seq = first.map_or(0, |s| s.seq);
        let mut ping = tokio::time::interval_at(Instant::now() + ping_every, ping_every);
        ping.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut last_heard = Instant::now();
        loop {
            tokio::select! {
                changed = rx.changed() => {
                    if changed.is_err() {
                        break 'session End::SiteDeleted;
                    }
                    let Some(step) = rx.borrow_and_update().clone() else { continue };
                    // A site closed and reopened restarts its sequence.
                    let skipped = if step.seq > last_seq { step.seq - last_seq - 1 } else { 0 };
                    last_seq = step.seq;
                    let text = if skipped == 0 && filter.is_empty() { step.step_message() } else { message("step", step.seq, skipped, &step, &filter).into() };
                    if !send(&mut socket, limit, Message::Text(text)).await {
                        break 'session End::ClientGone;
                    }
                }
                incoming = socket.recv() => match incoming {
                    // Pings are answered by the websocket layer; anything the client says proves it alive.
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break 'session End::ClientGone,
                    Some(Ok(_)) => last_heard = Instant::now(),
                },
                _ = ping.tick() => {
                    if last_heard.elapsed() > 2 * ping_every {
                        break 'session End::Unresponsive;
                    }
                    if !send(&mut socket, limit, Message::Ping(bytes::Bytes::from_static(b"sitetwin"))).await {
                        break 'session End::ClientGone;
                    }
                }
                _ = shutdown.changed() => break 'session End::Shutdown,
            }
        }
    };
    let close = match end {
        End::SiteDeleted => Some((close_code::NORMAL, "the site was deleted")),
        End::Shutdown => Some((close_code::AWAY, "the server is shutting down")),
        End::Unresponsive => Some((close_code::AWAY, "no answer to pings")),
        End::ClientGone => None,
    };
    if let Some((code, reason)) = close {
        let _ = send(&mut socket, limit, Message::Close(Some(CloseFrame { code, reason: reason.into() }))).await;
    }
    tracing::debug!(site = %site_id, end = ?end, "live client left");
}

/// Sends, waiting at most `limit`; false when the client is gone or stuck.
async fn send(socket: &mut WebSocket, limit: Duration, msg: Message) -> bool {
    matches!(tokio::time::timeout(limit, socket.send(msg)).await, Ok(Ok(())))
}

/// The message for `step` as this client sees it: the shared serialisation when unfiltered.
fn message(kind: &str, seq: u64, skipped: u64, step: &LiveStep, filter: &Filter) -> String {
    if filter.is_empty() {
        envelope(kind, seq, skipped, step.json())
    } else {
        envelope(kind, seq, skipped, &serde_json::to_string(&filter.apply(step)).unwrap_or_default())
    }
}

/// `{"type":kind,"seq":n[,"skipped":k], <the fields of the JSON object body>}`.
pub(super) fn envelope(kind: &str, seq: u64, skipped: u64, body: &str) -> String {
    let fields = body.strip_prefix('{').unwrap_or("}");
    let mut out = String::with_capacity(body.len() + 48);
    let _ = write!(out, r#"{{"type":"{kind}","seq":{seq}"#);
    if skipped > 0 {
        let _ = write!(out, r#","skipped":{skipped}"#);
    }
    if !fields.starts_with('}') {
        out.push(',');
    }
    out.push_str(fields);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_envelope_is_the_step_with_type_seq_and_skipped_in_front() {
        let step = FusedStep { site_id: "site_a".into(), t: 2.5, map_version: Some(3), objects: vec![] };
        let body = serde_json::to_string(&step).unwrap();
        let v: serde_json::Value = serde_json::from_str(&envelope("step", 7, 2, &body)).unwrap();
        assert_eq!(v, serde_json::json!({"type": "step", "seq": 7, "skipped": 2, "site_id": "site_a", "t": 2.5, "map_version": 3, "objects": []}));
        let v: serde_json::Value = serde_json::from_str(&envelope("snapshot", 0, 0, "{}")).unwrap();
        assert_eq!(v, serde_json::json!({"type": "snapshot", "seq": 0}));
    }

    #[test]
    fn the_shared_step_message_is_what_an_unfiltered_client_would_build() {
        let hub = LiveHub::default();
        let mut rx = hub.subscribe("site_a");
        hub.publish(Arc::new(FusedStep { site_id: "site_a".into(), t: 2.5, map_version: Some(3), objects: vec![] }));
        let step = rx.borrow_and_update().clone().unwrap();
        assert_eq!(step.step_message().as_str(), message("step", step.seq, 0, &step, &Filter::default()));
    }
}
