//! Starting, supervising and stopping one camera stream.
//!
//! [`spawn_source`] picks the protocol from the URL scheme and starts a supervisor task that runs
//! one session after another: connect, stream frames into the slot, and on any failure (connect
//! error, end of stream, persistent decode errors, or a stall: no frame for
//! [`SourceOptions::stall_timeout`]) wait out an exponential back-off and start over. The back-off
//! returns to its minimum once a session has streamed for [`SourceOptions::stable_after`]. Stopping
//! (or dropping the handle) ends the supervisor and closes the slot, so the consumer's
//! `next()` returns `None`.

use std::sync::Arc;
use std::time::Duration;

use serde::Serialize;
use tokio::sync::watch;

use super::backoff::Backoff;
use super::mjpeg::MjpegSource;
use super::rtsp::RtspSource;
use super::sink::FrameSink;
use super::{FrameSlot, VideoError};

/// How RTP packets travel for an RTSP source.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Transport {
    /// Interleaved in the RTSP TCP connection: works through NAT and firewalls, no loss. Default.
    #[default]
    Tcp,
    /// Separate UDP ports: lower latency on a LAN, but lost packets are lost frames.
    Udp,
}

/// Settings of a video source; `Default` gives values that suit CCTV on a site network.
#[derive(Clone, Debug)]
pub struct SourceOptions {
    /// First reconnection delay (default 0.5 s).
    pub backoff_min: Duration,
    /// Longest reconnection delay (default 30 s).
    pub backoff_max: Duration,
    /// A session that streamed this long resets the back-off to its minimum (default 60 s).
    pub stable_after: Duration,
    /// RTP transport for RTSP (default TCP).
    pub transport: Transport,
    /// Time allowed to connect and get the stream going (RTSP DESCRIBE/SETUP/PLAY, HTTP response
    /// headers; default 10 s).
    pub connect_timeout: Duration,
    /// No decoded frame for this long counts as a failure and reconnects (default 10 s).
    pub stall_timeout: Duration,
    /// This many frames in a row failing to decode reconnect (default 50).
    pub max_decode_errors: u32,
}

impl Default for SourceOptions {
    fn default() -> Self {
        SourceOptions {
            backoff_min: Duration::from_millis(500),
            backoff_max: Duration::from_secs(30),
            stable_after: Duration::from_secs(60),
            transport: Transport::Tcp,
            connect_timeout: Duration::from_secs(10),
            stall_timeout: Duration::from_secs(10),
            max_decode_errors: 50,
        }
    }
}

impl SourceOptions {
    /// With the back-off going from `min` to `max`.
    pub fn with_backoff(mut self, min: Duration, max: Duration) -> Self {
        self.backoff_min = min;
        self.backoff_max = max;
        self
    }

    /// With the given RTSP transport.
    pub fn with_transport(mut self, transport: Transport) -> Self {
        self.transport = transport;
        self
    }

    /// With the given connect timeout.
    pub fn with_connect_timeout(mut self, timeout: Duration) -> Self {
        self.connect_timeout = timeout;
        self
    }

    /// With the given stall timeout.
    pub fn with_stall_timeout(mut self, timeout: Duration) -> Self {
        self.stall_timeout = timeout;
        self
    }

    fn validate(&self) -> Result<(), VideoError> {
        let positive = [("backoff_min", self.backoff_min), ("connect_timeout", self.connect_timeout), ("stall_timeout", self.stall_timeout)];
        if let Some((name, _)) = positive.iter().find(|(_, d)| d.is_zero()) {
            return Err(VideoError::BadOptions(format!("{name} must be longer than zero")));
        }
        if self.backoff_max < self.backoff_min {
            return Err(VideoError::BadOptions("backoff_max must not be shorter than backoff_min".into()));
        }
        if self.max_decode_errors == 0 {
            return Err(VideoError::BadOptions("max_decode_errors must be at least 1".into()));
        }
        Ok(())
    }
}

/// What a source is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SourceState {
    /// Connecting, or connected and waiting for the first frame.
    Connecting,
    /// Frames are arriving.
    Streaming,
    /// The last session failed; waiting before the next attempt.
    BackingOff,
    /// Stopped for good.
    Stopped,
}

/// A source's health, for the API and logs.
#[derive(Serialize, utoipa::ToSchema, Clone, Debug)]
pub struct SourceStatus {
    /// What the source is doing.
    pub state: SourceState,
    /// The stream's URL with any `user:password@` replaced by `***@`.
    pub url: String,
    /// Why the last session ended, if one did.
    pub last_error: Option<String>,
    /// Frames decoded since the source started.
    pub frames: u64,
    /// Frames skipped before decoding (the decoder was busy, or waited for a key frame).
    pub skipped: u64,
    /// Reconnection attempts after the first connection.
    pub reconnects: u64,
    /// Decoded frames per second over the last 30 frames of the current session.
    pub fps: Option<f64>,
    /// Width of the last frame.
    pub width: Option<u32>,
    /// Height of the last frame.
    pub height: Option<u32>,
    /// Site time of the last frame (Unix seconds).
    pub last_frame_t: Option<f64>,
}

/// A running source; [`stop`](SourceHandle::stop) or drop it to end it.
pub struct SourceHandle {
    sink: Arc<FrameSink>,
    stop: watch::Sender<bool>,
}

impl SourceHandle {
    /// The source's current status.
    pub fn status(&self) -> SourceStatus {
        self.sink.status()
    }

    /// Ends the source: the connection closes, the state becomes `stopped` and the slot is closed.
    pub fn stop(&self) {
        self.stop.send_replace(true);
    }
}

impl Drop for SourceHandle {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The protocol a source speaks, chosen from the URL.
pub(crate) enum Protocol {
    Rtsp(RtspSource),
    Mjpeg(MjpegSource),
}

/// Starts reading `url` into `slot` on the current tokio runtime: `rtsp://` is RTSP with H.264,
/// `http://` is MJPEG (`multipart/x-mixed-replace`). Fails at once on a URL or options that can
/// never work; everything else (an unreachable camera, say) is retried and shows in the status.
pub fn spawn_source(url: &str, slot: Arc<FrameSlot>, opts: SourceOptions) -> Result<SourceHandle, VideoError> {
    opts.validate()?;
    let shown = redact_url(url);
    let parsed = url::Url::parse(url).map_err(|e| VideoError::BadUrl { url: shown.clone(), reason: e.to_string() })?;
    let protocol = match parsed.scheme() {
        "rtsp" => Protocol::Rtsp(RtspSource::new(parsed, shown.clone())?),
        "http" => Protocol::Mjpeg(MjpegSource::new(&parsed, shown.clone())?),
        "https" => {
            return Err(VideoError::Protocol {
                url: shown,
                reason: "https MJPEG is not supported (no TLS client is built in); use the camera's http:// URL on the site \
                         network or a local TLS-terminating proxy"
                    .into(),
            });
        }
        other => return Err(VideoError::UnsupportedScheme { scheme: other.to_string() }),
    };
    let runtime = tokio::runtime::Handle::try_current().map_err(|_| VideoError::NoRuntime)?;
    let sink = Arc::new(FrameSink::new(slot, shown));
    let (stop, stop_rx) = watch::channel(false);
    runtime.spawn(supervise(protocol, Arc::clone(&sink), opts, stop_rx));
    Ok(SourceHandle { sink, stop })
}

async fn supervise(protocol: Protocol, sink: Arc<FrameSink>, opts: SourceOptions, mut stop: watch::Receiver<bool>) {
    let shown = sink.status().url;
    let mut backoff = Backoff::new(opts.backoff_min, opts.backoff_max);
    let mut attempt = 0u64;
    loop {
        sink.begin_session(attempt > 0);
        attempt += 1;
        let session = async {
            match &protocol {
                Protocol::Rtsp(source) => source.run_session(&sink, &opts).await,
                Protocol::Mjpeg(source) => source.run_session(&sink, &opts).await,
            }
        };
        let error = tokio::select! {
            biased;
            _ = stop.wait_for(|stopped| *stopped) => break,
            result = session => match result {
                Ok(()) => VideoError::EndOfStream { url: shown.clone() },
                Err(e) => e,
            },
            e = stall_watchdog(&sink, opts.stall_timeout, &shown) => e,
        };
        if sink.streaming_for().is_some_and(|d| d >= opts.stable_after) {
            backoff.reset();
        }
        let delay = backoff.next_delay();
        tracing::warn!(url = %shown, error = %error, retry_in_s = delay.as_secs_f64(), "video source lost; reconnecting");
        sink.backing_off(error.to_string());
        tokio::select! {
            biased;
            _ = stop.wait_for(|stopped| *stopped) => break,
            _ = tokio::time::sleep(delay) => {}
        }
    }
    tracing::info!(url = %shown, "video source stopped");
    sink.stopped();
}

/// Returns (an error) once no frame has been pushed for `stall`.
async fn stall_watchdog(sink: &FrameSink, stall: Duration, shown: &str) -> VideoError {
    loop {
        let quiet = sink.since_last_frame();
        if quiet >= stall {
            return VideoError::Stalled { url: shown.to_string(), seconds: quiet.as_secs_f64() };
        }
        tokio::time::sleep(stall - quiet).await;
    }
}

/// `url` with any user and password between `://` and the host replaced by `***` — for logs,
/// errors and status. Works on strings that do not parse as URLs too.
pub fn redact_url(url: &str) -> String {
    let Some(scheme_end) = url.find("://").map(|i| i + 3) else {
        return url.to_string();
    };
    let authority_end = url[scheme_end..].find(['/', '?', '#']).map_or(url.len(), |i| scheme_end + i);
    match url[scheme_end..authority_end].rfind('@') {
        Some(at) => format!("{}***{}", &url[..scheme_end], &url[scheme_end + at..]),
        None => url.to_string(),
    }
}

/// User and password from a URL, percent-decoded; `None` when it has no user.
pub(crate) fn credentials(url: &url::Url) -> Option<(String, String)> {
    if url.username().is_empty() {
        return None;
    }
    let decode = |s: &str| percent_encoding::percent_decode_str(s).decode_utf8_lossy().into_owned();
    Some((decode(url.username()), decode(url.password().unwrap_or(""))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn credentials_are_redacted() {
        assert_eq!(redact_url("rtsp://admin:secret@10.0.0.5:554/stream1"), "rtsp://***@10.0.0.5:554/stream1");
        assert_eq!(redact_url("http://user@cam/mjpg?x=a@b"), "http://***@cam/mjpg?x=a@b");
        assert_eq!(redact_url("http://cam/mjpg?x=a@b"), "http://cam/mjpg?x=a@b");
        assert_eq!(redact_url("rtsp://a:p@ss@host"), "rtsp://***@host");
        assert_eq!(redact_url("not a url"), "not a url");
    }

    #[test]
    fn credentials_are_percent_decoded() {
        let url = url::Url::parse("rtsp://ad%20min:p%40ss@host/x").unwrap();
        assert_eq!(credentials(&url), Some(("ad min".into(), "p@ss".into())));
        assert_eq!(credentials(&url::Url::parse("rtsp://host/x").unwrap()), None);
    }

    #[test]
    fn bad_options_are_refused() {
        assert!(SourceOptions::default().with_stall_timeout(Duration::ZERO).validate().is_err());
        assert!(SourceOptions::default().with_backoff(Duration::from_secs(2), Duration::from_secs(1)).validate().is_err());
        assert!(SourceOptions::default().validate().is_ok());
    }
}
