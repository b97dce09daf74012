//! The fan-out point between the per-site pipelines and the live websocket clients.
//!
//! One `tokio::sync::watch` per site holds the newest step only: [`LiveHub::publish`] replaces it
//! (a hash lookup and a pointer swap under a short lock, never waiting on a consumer), and each
//! client task reads the newest value whenever it is ready for one. A slow client therefore skips
//! stale steps instead of queueing them, and no client can slow the pipeline or another client.
//! Every step carries a per-site sequence number so a client can be told how many it missed.

use std::collections::HashMap;
use std::ops::Deref;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use axum::extract::ws::Utf8Bytes;
use tokio::sync::watch;

use crate::twin::FusedStep;

/// A published step with its place in the site's sequence.
#[derive(Debug)]
pub struct LiveStep {
    /// 1 for the site's first published step, then +1 per step.
    pub seq: u64,
    /// The step, shared with the other consumers.
    pub step: Arc<FusedStep>,
    /// The step's JSON, serialised once by the first client that sends it unfiltered.
    json: OnceLock<String>,
    /// The whole `step` message for a client that missed nothing, built once and shared by
    /// reference count (200 clients of a 30 KB step would otherwise copy 6 MB per step).
    message: OnceLock<Utf8Bytes>,
}

impl LiveStep {
    fn new(seq: u64, step: Arc<FusedStep>) -> LiveStep {
        LiveStep { seq, step, json: OnceLock::new(), message: OnceLock::new() }
    }

    /// The step as a JSON object (cached: every unfiltered client sends the same text).
    pub fn json(&self) -> &str {
        self.json.get_or_init(|| serde_json::to_string(&*self.step).unwrap_or_else(|_| String::from("{}")))
    }

    /// The unfiltered `step` message with nothing skipped (cached; cloning it copies nothing).
    pub fn step_message(&self) -> Utf8Bytes {
        self.message.get_or_init(|| super::session::envelope("step", self.seq, 0, self.json()).into()).clone()
    }
}

impl Deref for LiveStep {
    type Target = FusedStep;
    fn deref(&self) -> &FusedStep {
        &self.step
    }
}

/// What a subscriber watches: the newest step of the site, `None` before the first.
pub type LiveReceiver = watch::Receiver<Option<Arc<LiveStep>>>;

/// A site's channel; the hub's map holds it behind an `Arc` so publishing (and waking the
/// site's clients) happens outside the hub's lock.
type SiteChannel = Arc<watch::Sender<Option<Arc<LiveStep>>>>;

/// How client sessions keep alive and give up; [`Default`] suits browsers on a site network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionTiming {
    /// How often the server pings a client; one that answers nothing for two intervals is
    /// dropped. Default 15 s.
    pub ping_interval: Duration,
    /// How long one send may wait on a client that does not read before it is dropped. Default 10 s.
    pub send_timeout: Duration,
}

impl Default for SessionTiming {
    fn default() -> Self {
        SessionTiming { ping_interval: Duration::from_secs(15), send_timeout: Duration::from_secs(10) }
    }
}

/// See the module docs (one per server, shared through `AppState`).
#[derive(Debug)]
pub struct LiveHub {
    timing: SessionTiming,
    sites: Mutex<HashMap<String, SiteChannel>>,
    shutdown: watch::Sender<bool>,
    clients: Arc<AtomicUsize>,
}

impl Default for LiveHub {
    fn default() -> Self {
        Self::with_timing(SessionTiming::default())
    }
}

impl LiveHub {
    /// A hub whose sessions use `timing`.
    pub fn with_timing(timing: SessionTiming) -> Self {
        LiveHub { timing, sites: Mutex::new(HashMap::new()), shutdown: watch::channel(false).0, clients: Arc::new(AtomicUsize::new(0)) }
    }

    /// The sessions' timing.
    pub fn timing(&self) -> SessionTiming {
        self.timing
    }

    fn sites(&self) -> std::sync::MutexGuard<'_, HashMap<String, SiteChannel>> {
        // A poisoned lock only means another thread panicked while holding it; the map is intact.
        self.sites.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Makes `step` the newest of its site. Synchronous and never waits for a consumer: a hash
    /// lookup under the hub's lock, then a pointer swap and a wake-up of the site's idle clients.
    pub fn publish(&self, step: Arc<FusedStep>) {
        let channel = {
            let mut sites = self.sites();
            match sites.get(&step.site_id) {
                Some(c) => c.clone(),
                None => sites.entry(step.site_id.clone()).or_insert_with(new_channel).clone(),
            }
        };
        // The sequence number is taken from the value it replaces, under the channel's own lock,
        // so concurrent publishers of one site cannot interleave numbers and values.
        let mut old = None;
        channel.send_modify(|newest| {
            let seq = newest.as_ref().map_or(0, |s| s.seq) + 1;
            old = newest.replace(Arc::new(LiveStep::new(seq, step)));
        });
        drop(old);
    }

    /// The newest step of `site_id` (borrow it now) and a receiver that wakes on each later one.
    /// The receiver reports the channel closed when the site is deleted ([`Self::close_site`]).
    pub fn subscribe(&self, site_id: &str) -> LiveReceiver {
        let mut sites = self.sites();
        match sites.get(site_id) {
            Some(c) => c.subscribe(),
            None => sites.entry(site_id.to_string()).or_insert_with(new_channel).subscribe(),
        }
    }

    /// Forgets a deleted site: its subscribers see their channel close and end their connections.
    pub fn close_site(&self, site_id: &str) {
        let removed = self.sites().remove(site_id);
        drop(removed);
    }

    /// Asks every client connection to close (server shutdown).
    pub fn shutdown(&self) {
        self.shutdown.send_replace(true);
    }

    /// A receiver whose value turns `true` at shutdown.
    pub fn shutdown_signal(&self) -> watch::Receiver<bool> {
        self.shutdown.subscribe()
    }

    /// Counts a connected client until the guard is dropped.
    pub fn client(&self) -> ClientGuard {
        self.clients.fetch_add(1, Ordering::SeqCst);
        ClientGuard(self.clients.clone())
    }

    /// Connected clients now.
    pub fn client_count(&self) -> usize {
        self.clients.load(Ordering::SeqCst)
    }

    /// Waits until every client connection has closed, or `limit` passed; true when all closed.
    pub async fn drained(&self, limit: Duration) -> bool {
        let deadline = tokio::time::Instant::now() + limit;
        while self.client_count() > 0 {
            if tokio::time::Instant::now() >= deadline {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        true
    }
}

fn new_channel() -> SiteChannel {
    Arc::new(watch::channel(None).0)
}

/// Held by a connected client; see [`LiveHub::client`].
#[derive(Debug)]
pub struct ClientGuard(Arc<AtomicUsize>);

impl Drop for ClientGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(site: &str, t: f64) -> Arc<FusedStep> {
        Arc::new(FusedStep { site_id: site.into(), t, map_version: None, objects: vec![] })
    }

    #[test]
    fn a_subscriber_sees_only_the_newest_step_with_its_sequence() {
        let hub = LiveHub::default();
        hub.publish(step("a", 1.0));
        let mut rx = hub.subscribe("a");
        assert_eq!(rx.borrow_and_update().as_ref().map(|s| (s.seq, s.t)), Some((1, 1.0)));
        for t in 2..=5 {
            hub.publish(step("a", t as f64));
        }
        hub.publish(step("b", 9.0));
        assert!(rx.has_changed().unwrap());
        assert_eq!(rx.borrow_and_update().as_ref().map(|s| (s.seq, s.t)), Some((5, 5.0)));
        assert!(!rx.has_changed().unwrap());
        assert_eq!(hub.subscribe("b").borrow().as_ref().map(|s| s.seq), Some(1));
    }

    #[test]
    fn closing_a_site_closes_its_subscribers_and_restarts_its_sequence() {
        let hub = LiveHub::default();
        let rx = hub.subscribe("a");
        hub.publish(step("a", 1.0));
        hub.close_site("a");
        assert!(rx.has_changed().is_err());
        hub.publish(step("a", 2.0));
        assert_eq!(hub.subscribe("a").borrow().as_ref().map(|s| s.seq), Some(1));
    }

    #[test]
    fn the_cached_json_is_the_step_serialised() {
        let hub = LiveHub::default();
        hub.publish(step("a", 1.5));
        let rx = hub.subscribe("a");
        let s = rx.borrow().clone().unwrap();
        assert_eq!(s.json(), serde_json::to_string(&*s.step).unwrap());
    }
}
