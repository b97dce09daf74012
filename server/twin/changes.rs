//! Change notices per site: a site's cameras were added, edited or removed, its map got a new
//! version, or its origin was set. The live pipeline watches them and rebuilds what depends on them; whoever makes a change
//! calls the matching method after the change is stored.
//!
//! A `tokio::sync::watch` per site carries a pair of generation counters, so a watcher that was busy
//! sees the latest state once, never a queue of stale notices.

use std::collections::HashMap;
use std::sync::Mutex;

use tokio::sync::watch;

/// Counters that go up by one on each change.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Generation {
    /// Bumped when a camera of the site is created, replaced or deleted.
    pub cameras: u64,
    /// Bumped when the site's map gets a new version.
    pub map: u64,
    /// Bumped when the site itself changes (its origin).
    pub site: u64,
}

/// See the module docs (one per server, shared through `AppState`).
#[derive(Debug, Default)]
pub struct Changes {
    sites: Mutex<HashMap<String, watch::Sender<Generation>>>,
}

impl Changes {
    /// The current generation of `site_id`, and a receiver that wakes on each later change.
    pub fn watch(&self, site_id: &str) -> watch::Receiver<Generation> {
        self.sender(site_id, |tx| tx.subscribe())
    }

    /// A camera of `site_id` was created, replaced or deleted.
    pub fn cameras_changed(&self, site_id: &str) {
        self.sender(site_id, |tx| tx.send_modify(|g| g.cameras += 1));
    }

    /// `site_id`'s map has a new current version.
    pub fn map_changed(&self, site_id: &str) {
        self.sender(site_id, |tx| tx.send_modify(|g| g.map += 1));
    }

    /// `site_id`'s origin was set or moved.
    pub fn site_changed(&self, site_id: &str) {
        self.sender(site_id, |tx| tx.send_modify(|g| g.site += 1));
    }

    fn sender<R>(&self, site_id: &str, f: impl FnOnce(&watch::Sender<Generation>) -> R) -> R {
        // A poisoned lock only means another thread panicked mid-insert; the map is still usable.
        let mut sites = self.sites.lock().unwrap_or_else(|e| e.into_inner());
        let tx = sites.entry(site_id.to_string()).or_insert_with(|| watch::channel(Generation::default()).0);
        f(tx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_watcher_sees_the_latest_generation_once() {
        let changes = Changes::default();
        let mut rx = changes.watch("site_a");
        changes.cameras_changed("site_a");
        changes.cameras_changed("site_a");
        changes.map_changed("site_a");
        changes.map_changed("site_b");
        assert!(rx.has_changed().unwrap());
        assert_eq!(*rx.borrow_and_update(), Generation { cameras: 2, map: 1, site: 0 });
        assert!(!rx.has_changed().unwrap());
        assert_eq!(*changes.watch("site_b").borrow(), Generation { cameras: 0, map: 1, site: 0 });
    }
}
