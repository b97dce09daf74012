//! RTSP sessions with H.264 video, through `retina`.
//!
//! One session: DESCRIBE, SETUP of the first H.264 video stream, PLAY, then depacketized access
//! units. retina's "simple" frame format gives Annex B with the SPS/PPS (from the SDP's
//! `sprop-parameter-sets` or in-band, whichever is newest) before every key frame, so the decoder
//! can start at any key frame, including after a reconnect.
//!
//! Timing ([`RtpClock`]): a frame's RTP timestamp is mapped to Unix seconds through the latest RTCP
//! sender report's (NTP, RTP) pair when the server sends one; until then through the wall clock at
//! the first frame. The RTP clock thus sets the spacing of frames, not their arrival jitter.

use std::sync::Arc;

use futures_util::StreamExt;
use retina::client::{Credentials, PlayOptions, Session, SessionOptions, SetupOptions};
use retina::codec::{CodecItem, FrameFormat};
use sitetwin_tracking::image::RgbImage;

use super::decode_stage::{DecodeStage, FrameDecoder, Offer};
use super::h264::H264Decoder;
use super::sink::FrameSink;
use super::source::{SourceOptions, Transport, credentials};
use super::{VideoError, unix_now};

/// An `rtsp://` source: the URL without credentials (retina takes them separately).
pub(crate) struct RtspSource {
    url: url::Url,
    creds: Option<(String, String)>,
    shown: String,
}

impl RtspSource {
    pub(crate) fn new(mut url: url::Url, shown: String) -> Result<Self, VideoError> {
        let creds = credentials(&url);
        let cleared = url.set_username("").is_ok() && url.set_password(None).is_ok();
        if !cleared || url.host_str().is_none_or(str::is_empty) {
            return Err(VideoError::BadUrl { url: shown, reason: "an rtsp:// URL needs a host".into() });
        }
        Ok(RtspSource { url, creds, shown })
    }

    /// One session, until it fails or the stream ends.
    pub(crate) async fn run_session(&self, sink: &Arc<FrameSink>, opts: &SourceOptions) -> Result<(), VideoError> {
        let (mut demuxed, stream_i) = tokio::time::timeout(opts.connect_timeout, self.start(opts))
            .await
            .map_err(|_| self.connect_error(format!("no answer within {:.1} s", opts.connect_timeout.as_secs_f64())))??;
        let stage = DecodeStage::spawn(|| Ok(AccessUnitDecoder(H264Decoder::new()?)), Arc::clone(sink), opts.max_decode_errors, self.shown.clone())?;
        let mut clock = RtpClock::default();
        // After a skipped access unit the decoder's references are gone: wait for a key frame.
        let mut need_key_frame = true;
        loop {
            if let Some(e) = stage.failure() {
                return Err(e);
            }
            let item = match demuxed.next().await {
                None => return Err(VideoError::EndOfStream { url: self.shown.clone() }),
                Some(Err(e)) => return Err(self.protocol_error(e.to_string())),
                Some(Ok(item)) => item,
            };
            match item {
                CodecItem::VideoFrame(frame) if frame.stream_id() == stream_i => {
                    let t = clock.frame_time(frame.timestamp());
                    let key = frame.is_random_access_point();
                    if frame.loss() > 0 && !key {
                        need_key_frame = true;
                    }
                    if need_key_frame && !key {
                        sink.count_skipped();
                        continue;
                    }
                    match stage.offer(AccessUnit { t, data: frame.into_data() })? {
                        Offer::Taken => need_key_frame = false,
                        Offer::Busy => {
                            sink.count_skipped();
                            need_key_frame = true;
                        }
                    }
                }
                CodecItem::Rtcp(rtcp) if rtcp.stream_id() == stream_i => {
                    let Some(rtp) = rtcp.rtp_timestamp() else { continue };
                    if let Some(Ok(Some(report))) = rtcp.pkts().next().map(|p| p.as_sender_report()) {
                        let was_server_clock = clock.is_server_clock();
                        clock.on_sender_report(rtp, report.ntp_timestamp());
                        if !was_server_clock && clock.is_server_clock() {
                            tracing::info!(url = %self.shown, "frame times now follow the camera's RTCP sender reports");
                        }
                    }
                }
                _ => {}
            }
        }
    }

    async fn start(&self, opts: &SourceOptions) -> Result<(retina::client::Demuxed, usize), VideoError> {
        let creds = self.creds.as_ref().map(|(username, password)| Credentials { username: username.clone(), password: password.clone() });
        let options = SessionOptions::default().creds(creds).user_agent("sitetwin".into());
        let mut session = Session::describe(self.url.clone(), options).await.map_err(|e| self.connect_error(e.to_string()))?;
        let Some(stream_i) = session.streams().iter().position(|s| s.media() == "video" && s.encoding_name().eq_ignore_ascii_case("h264")) else {
            let offered: Vec<String> = session.streams().iter().map(|s| format!("{}/{}", s.media(), s.encoding_name())).collect();
            return Err(self.protocol_error(format!(
                "no H.264 video stream (it offers {}); set the camera's stream to H.264",
                if offered.is_empty() { "nothing".to_string() } else { offered.join(", ") }
            )));
        };
        let transport = match opts.transport {
            Transport::Tcp => retina::client::Transport::Tcp(Default::default()),
            Transport::Udp => retina::client::Transport::Udp(Default::default()),
        };
        let setup = SetupOptions::default().transport(transport).frame_format(FrameFormat::SIMPLE);
        session.setup(stream_i, setup).await.map_err(|e| self.connect_error(e.to_string()))?;
        let playing = session.play(PlayOptions::default()).await.map_err(|e| self.connect_error(e.to_string()))?;
        let demuxed = playing.demuxed().map_err(|e| self.protocol_error(e.to_string()))?;
        Ok((demuxed, stream_i))
    }

    fn connect_error(&self, reason: String) -> VideoError {
        VideoError::Connect { url: self.shown.clone(), reason: self.scrub(reason) }
    }

    fn protocol_error(&self, reason: String) -> VideoError {
        VideoError::Protocol { url: self.shown.clone(), reason: self.scrub(reason) }
    }

    /// A library's message with the password taken out, should it ever quote one.
    fn scrub(&self, message: String) -> String {
        match &self.creds {
            Some((_, password)) if !password.is_empty() => message.replace(password.as_str(), "***"),
            _ => message,
        }
    }
}

/// One H.264 access unit, Annex B, with its site time.
pub(crate) struct AccessUnit {
    t: f64,
    data: Vec<u8>,
}

struct AccessUnitDecoder(H264Decoder);

impl FrameDecoder for AccessUnitDecoder {
    type Job = AccessUnit;
    fn decode(&mut self, job: AccessUnit) -> Result<Option<(f64, RgbImage)>, VideoError> {
        Ok(self.0.decode(&job.data)?.map(|image| (job.t, image)))
    }
}

/// Unix time of 2000-01-01: sender reports claiming an earlier NTP time come from a camera whose
/// clock was never set, and are ignored in favour of the wall clock.
const EARLIEST_PLAUSIBLE_NTP_UNIX: f64 = 946_684_800.0;

/// Maps RTP timestamps of one stream to Unix seconds.
#[derive(Default)]
pub(crate) struct RtpClock {
    /// Unix seconds at an RTP timestamp, and where the pair came from.
    anchor: Option<Anchor>,
}

#[derive(Clone, Copy)]
struct Anchor {
    unix: f64,
    rtp: i64,
    from_sender_report: bool,
}

impl RtpClock {
    /// Takes a sender report's (RTP, NTP) pair as the anchor.
    pub(crate) fn on_sender_report(&mut self, rtp: retina::Timestamp, ntp: retina::NtpTimestamp) {
        let unix = ntp_to_unix(ntp);
        if unix < EARLIEST_PLAUSIBLE_NTP_UNIX {
            tracing::debug!(ntp = %ntp, "RTCP sender report with an implausible NTP time; staying on the wall clock");
            return;
        }
        self.anchor = Some(Anchor { unix, rtp: rtp.timestamp(), from_sender_report: true });
    }

    /// The Unix time of a frame with RTP timestamp `ts`.
    pub(crate) fn frame_time(&mut self, ts: retina::Timestamp) -> f64 {
        let anchor = *self.anchor.get_or_insert_with(|| Anchor { unix: unix_now(), rtp: ts.timestamp(), from_sender_report: false });
        anchor.unix + (ts.timestamp() - anchor.rtp) as f64 / f64::from(ts.clock_rate().get())
    }

    /// Whether times come from the server's sender reports (rather than our wall clock).
    pub(crate) fn is_server_clock(&self) -> bool {
        self.anchor.is_some_and(|a| a.from_sender_report)
    }
}

/// NTP (era 0, which lasts until 2036) to Unix seconds; negative before 1970.
fn ntp_to_unix(ntp: retina::NtpTimestamp) -> f64 {
    const NTP_TO_UNIX_SECONDS: f64 = 2_208_988_800.0;
    (ntp.0 >> 32) as f64 - NTP_TO_UNIX_SECONDS + (ntp.0 & 0xFFFF_FFFF) as f64 / 4_294_967_296.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::num::NonZeroU32;

    fn ts(t: i64) -> retina::Timestamp {
        retina::Timestamp::new(t, NonZeroU32::new(90_000).unwrap(), 0).unwrap()
    }

    #[test]
    fn rtp_times_follow_the_sender_report() {
        let mut clock = RtpClock::default();
        let before = unix_now();
        let first = clock.frame_time(ts(1_000));
        assert!(first >= before && !clock.is_server_clock());
        assert!((clock.frame_time(ts(1_000 + 9_000)) - first - 0.1).abs() < 1e-6);
        // NTP 2026-01-01T00:00:00.5Z at RTP 90 000.
        let unix = 1_767_225_600u64;
        let ntp = retina::NtpTimestamp(((unix + 2_208_988_800) << 32) | (1 << 31));
        clock.on_sender_report(ts(90_000), ntp);
        assert!(clock.is_server_clock());
        assert!((clock.frame_time(ts(180_000)) - (unix as f64 + 1.5)).abs() < 1e-6);
    }

    #[test]
    fn an_unset_camera_clock_is_ignored() {
        let mut clock = RtpClock::default();
        clock.on_sender_report(ts(0), retina::NtpTimestamp(5 << 32));
        assert!(!clock.is_server_clock());
        assert!(clock.frame_time(ts(0)) > EARLIEST_PLAUSIBLE_NTP_UNIX);
    }
}
