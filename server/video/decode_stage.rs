//! One decode thread per source, fed through a short bounded channel.
//!
//! Decoding a 1080p H.264 or JPEG frame takes milliseconds of CPU, which must not run on the async
//! executor. A dedicated thread (rather than `spawn_blocking` per frame) keeps the stateful H.264
//! decoder on one thread, which openh264 requires. The channel holds two jobs: when the decoder
//! falls behind, [`DecodeStage::offer`] says so at once and the network task decides what to skip
//! (any JPEG; for H.264, everything up to the next key frame), so nothing queues without bound.

use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};

use sitetwin_tracking::image::RgbImage;

use super::VideoError;
use super::sink::FrameSink;

/// Jobs waiting for the decoder at most.
const QUEUE: usize = 2;

/// A decoder for one stream: turns a job (compressed frame and its time) into a picture.
pub(crate) trait FrameDecoder {
    type Job: Send + 'static;
    /// `Ok(None)` when the job held no picture (e.g. parameter sets only).
    fn decode(&mut self, job: Self::Job) -> Result<Option<(f64, RgbImage)>, VideoError>;
}

/// Whether the decoder took a job.
pub(crate) enum Offer {
    Taken,
    Busy,
}

pub(crate) struct DecodeStage<J> {
    jobs: SyncSender<J>,
    failure: Arc<Mutex<Option<VideoError>>>,
}

impl<J: Send + 'static> DecodeStage<J> {
    /// Starts the thread; `make` builds the decoder on it. After `max_errors` failed jobs in a row
    /// the thread ends and [`failure`](Self::failure) reports why.
    pub(crate) fn spawn<D, F>(make: F, sink: Arc<FrameSink>, max_errors: u32, shown_url: String) -> Result<Self, VideoError>
    where
        D: FrameDecoder<Job = J>,
        F: FnOnce() -> Result<D, VideoError> + Send + 'static,
    {
        let (jobs, rx) = sync_channel(QUEUE);
        let failure = Arc::new(Mutex::new(None));
        let failure_out = Arc::clone(&failure);
        std::thread::Builder::new()
            .name("video-decode".into())
            .spawn(move || {
                if let Err(e) = run(make, rx, &sink, max_errors, shown_url) {
                    *failure_out.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                }
            })
            .map_err(|e| VideoError::BadOptions(format!("could not start a decode thread: {e}")))?;
        Ok(DecodeStage { jobs, failure })
    }

    /// Hands a job to the decoder unless it is still busy with earlier ones.
    pub(crate) fn offer(&self, job: J) -> Result<Offer, VideoError> {
        match self.jobs.try_send(job) {
            Ok(()) => Ok(Offer::Taken),
            Err(TrySendError::Full(_)) => Ok(Offer::Busy),
            Err(TrySendError::Disconnected(_)) => Err(self.failure().unwrap_or_else(|| VideoError::H264("the decode thread ended".into()))),
        }
    }

    /// Why the decode thread gave up, if it did.
    pub(crate) fn failure(&self) -> Option<VideoError> {
        self.failure.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

fn run<D: FrameDecoder, F: FnOnce() -> Result<D, VideoError>>(
    make: F,
    jobs: Receiver<D::Job>,
    sink: &FrameSink,
    max_errors: u32,
    shown_url: String,
) -> Result<(), VideoError> {
    let mut decoder = make()?;
    let mut failures_in_a_row = 0u32;
    // Ends when the session drops its sender.
    while let Ok(job) = jobs.recv() {
        match decoder.decode(job) {
            Ok(Some((t, image))) => {
                failures_in_a_row = 0;
                sink.push(t, image);
            }
            Ok(None) => {}
            Err(e) => {
                failures_in_a_row += 1;
                tracing::debug!(url = %shown_url, error = %e, failures_in_a_row, "video frame failed to decode");
                if failures_in_a_row >= max_errors {
                    return Err(VideoError::PersistentDecodeErrors { url: shown_url, count: failures_in_a_row, last: e.to_string() });
                }
            }
        }
    }
    Ok(())
}
