//! The smoother of one site's stored history, on a thread of its own.
//!
//! The pipeline thread fuses frames and emits the live steps; the fixed-lag smoother's backward
//! pass runs every half lag over every object's last 1.5 lags of states, a burst that held the live
//! steps behind it (bench-live, 16 cameras × 25 fps × 20 people: ingest → live p99 35 → 173 ms).
//! Here it runs beside the pipeline: the runner sends it the pipeline's records and live steps in
//! order and takes the smoothed steps back when it next looks. Its input queue is bounded, so a
//! smoother that falls behind slows the pipeline rather than growing without end.

use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, channel, sync_channel};

use sitetwin_tracking::multiview::smoothing::StepSmoother;
use sitetwin_tracking::multiview::{SmootherInput, Step};

/// Inputs that may wait for the smoother: a few seconds of a busy site's frames.
const QUEUE: usize = 1024;

enum Job {
    Push(SmootherInput),
    /// The input has been quiet: the held steps, smoothed with what there is.
    Held,
}

/// Handle on the smoother thread; dropping it stops the thread.
pub struct Smoothing {
    jobs: SyncSender<Job>,
    done: Receiver<Vec<Step>>,
}

impl Smoothing {
    /// Starts the thread of `site_id`'s smoother over `lag` seconds; `None` when no thread can start.
    pub fn start(site_id: &str, lag: f64) -> Option<Smoothing> {
        let (jobs, rx) = sync_channel::<Job>(QUEUE);
        // Unbounded back: the runner may wait on a full job queue, so the smoother must never wait
        // on it (what comes back is at most what went in).
        let (tx, done) = channel();
        let spawned = std::thread::Builder::new().name(format!("smoother-{site_id}")).spawn(move || {
            let mut smoother = StepSmoother::new(lag);
            while let Ok(job) = rx.recv() {
                let out = match job {
                    Job::Push(input) => smoother.push(input.records, input.steps),
                    Job::Held => smoother.provisional(),
                };
                if !out.is_empty() && tx.send(out).is_err() {
                    break;
                }
            }
        });
        match spawned {
            Ok(_) => Some(Smoothing { jobs, done }),
            Err(e) => {
                tracing::error!(site = %site_id, error = %e, "cannot start the history smoother; the stored history stays filtered");
                None
            }
        }
    }

    /// Passes the pipeline's new records and steps on (waits while the queue is full).
    pub fn push(&self, input: SmootherInput) {
        if !(input.records.is_empty() && input.steps.is_empty()) {
            let _ = self.jobs.send(Job::Push(input));
        }
    }

    /// Asks for the held steps, smoothed with what there is (nothing when nothing came in since).
    pub fn held(&self) {
        let _ = self.jobs.send(Job::Held);
    }

    /// The smoothed steps ready now, in order.
    pub fn ready(&self) -> Vec<Step> {
        let mut out = Vec::new();
        loop {
            match self.done.try_recv() {
                Ok(steps) => out.extend(steps),
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => return out,
            }
        }
    }
}
