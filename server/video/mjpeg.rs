//! MJPEG over HTTP: a `GET` whose response is `multipart/x-mixed-replace`, one JPEG per part.
//!
//! A small hand-written HTTP/1.1 client over `TcpStream`: the request is one GET (with Basic auth
//! from the URL's user info), the response is read as a status line and headers (`httparse`), then
//! a body that may be chunked. Parts are found by the boundary from `Content-Type`; a part's length
//! comes from its `Content-Length` when it has one, else from the next boundary. A part's capture
//! time is its `X-Timestamp` header (Unix seconds, or milliseconds when over 10¹¹) when present,
//! else its arrival time. A connection that closes mid-part ends the session (the supervisor
//! reconnects); the half part is never decoded.

use std::sync::Arc;

use base64::Engine as _;
use bytes::{Buf, BytesMut};
use sitetwin_tracking::image::RgbImage;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use super::decode_stage::{DecodeStage, FrameDecoder, Offer};
use super::sink::FrameSink;
use super::source::{SourceOptions, credentials};
use super::{VideoError, decode_jpeg, unix_now};

/// Largest response or part header block.
const MAX_HEADER_BYTES: usize = 16 * 1024;
/// Largest part (a JPEG of 8192² pixels at high quality fits).
const MAX_PART_BYTES: usize = 64 * 1024 * 1024;

/// An `http://` MJPEG source.
pub(crate) struct MjpegSource {
    host: String,
    port: u16,
    target: String,
    authorization: Option<String>,
    shown: String,
}

impl MjpegSource {
    pub(crate) fn new(url: &url::Url, shown: String) -> Result<Self, VideoError> {
        let host = url
            .host_str()
            .filter(|h| !h.is_empty())
            .ok_or_else(|| VideoError::BadUrl { url: shown.clone(), reason: "an http:// URL needs a host".into() })?;
        let port = url.port_or_known_default().unwrap_or(80);
        let mut target = url.path().to_string();
        if let Some(query) = url.query() {
            target.push('?');
            target.push_str(query);
        }
        let authorization = credentials(url)
            .map(|(user, password)| format!("Basic {}", base64::engine::general_purpose::STANDARD.encode(format!("{user}:{password}"))));
        Ok(MjpegSource { host: host.trim_matches(['[', ']']).to_string(), port, target, authorization, shown })
    }

    /// One HTTP response's worth of parts, until it fails or ends.
    pub(crate) async fn run_session(&self, sink: &Arc<FrameSink>, opts: &SourceOptions) -> Result<(), VideoError> {
        let (body, delimiter) = tokio::time::timeout(opts.connect_timeout, self.open())
            .await
            .map_err(|_| self.connect_error(format!("no response within {:.1} s", opts.connect_timeout.as_secs_f64())))??;
        let stage = DecodeStage::spawn(|| Ok(JpegPartDecoder), Arc::clone(sink), opts.max_decode_errors, self.shown.clone())?;
        let mut parts = Multipart { body, delimiter };
        loop {
            if let Some(e) = stage.failure() {
                return Err(e);
            }
            let part = parts.next_part().await.map_err(|e| e.into_video_error(&self.shown))?;
            let Some(part) = part else {
                return Err(VideoError::EndOfStream { url: self.shown.clone() });
            };
            if let Offer::Busy = stage.offer(part)? {
                sink.count_skipped();
            }
        }
    }

    /// Connects, sends the GET and reads the response head; gives the body and the part delimiter.
    async fn open(&self) -> Result<(Body, Vec<u8>), VideoError> {
        let mut stream = TcpStream::connect((self.host.as_str(), self.port)).await.map_err(|e| self.connect_error(e.to_string()))?;
        stream.set_nodelay(true).ok();
        let host_header = if self.host.contains(':') { format!("[{}]:{}", self.host, self.port) } else { format!("{}:{}", self.host, self.port) };
        let mut request = format!(
            "GET {} HTTP/1.1\r\nHost: {host_header}\r\nUser-Agent: sitetwin\r\nAccept: multipart/x-mixed-replace, */*\r\nConnection: close\r\n",
            self.target
        );
        if let Some(auth) = &self.authorization {
            request.push_str(&format!("Authorization: {auth}\r\n"));
        }
        request.push_str("\r\n");
        stream.write_all(request.as_bytes()).await.map_err(|e| self.connect_error(e.to_string()))?;

        let mut raw = Raw { stream, buf: BytesMut::with_capacity(64 * 1024) };
        let head = raw.read_head().await.map_err(|e| e.into_video_error(&self.shown))?;
        let mut headers = [httparse::EMPTY_HEADER; 64];
        let mut response = httparse::Response::new(&mut headers);
        response.parse(&head).map_err(|e| self.protocol_error(format!("malformed HTTP response: {e}")))?;
        let code = response.code.unwrap_or(0);
        if code != 200 {
            let hint = match code {
                401 | 403 => "; check the user and password in the URL",
                404 => "; check the stream's path",
                _ => "",
            };
            return Err(self.connect_error(format!("HTTP {code} {}{hint}", response.reason.unwrap_or(""))));
        }
        let header =
            |name: &str| response.headers.iter().find(|h| h.name.eq_ignore_ascii_case(name)).map(|h| String::from_utf8_lossy(h.value).into_owned());
        let content_type = header("content-type").unwrap_or_default();
        let boundary = multipart_boundary(&content_type).ok_or_else(|| {
            self.protocol_error(format!(
                "Content-Type is `{content_type}`, not multipart/x-mixed-replace with a boundary; is this the camera's MJPEG URL?"
            ))
        })?;
        let chunked = header("transfer-encoding").is_some_and(|v| v.to_ascii_lowercase().contains("chunked"));
        // A boundary given with its leading dashes (a common camera quirk) is used as it stands.
        let delimiter = if boundary.starts_with("--") { boundary.into_bytes() } else { format!("--{boundary}").into_bytes() };
        Ok((Body { raw, chunked: chunked.then_some(Chunked::default()), out: BytesMut::new() }, delimiter))
    }

    fn connect_error(&self, reason: String) -> VideoError {
        VideoError::Connect { url: self.shown.clone(), reason }
    }

    fn protocol_error(&self, reason: String) -> VideoError {
        VideoError::Protocol { url: self.shown.clone(), reason }
    }
}

/// The `boundary` parameter of a `multipart/…` content type, unquoted.
fn multipart_boundary(content_type: &str) -> Option<String> {
    let mut params = content_type.split(';');
    if !params.next()?.trim().to_ascii_lowercase().starts_with("multipart/") {
        return None;
    }
    params.find_map(|p| {
        let (name, value) = p.split_once('=')?;
        let value = value.trim().trim_matches('"');
        (name.trim().eq_ignore_ascii_case("boundary") && !value.is_empty()).then(|| value.to_string())
    })
}

/// Why reading the stream failed, before the URL is attached.
enum ReadError {
    Io(std::io::Error),
    Closed,
    Malformed(String),
}

impl ReadError {
    fn into_video_error(self, shown: &str) -> VideoError {
        match self {
            ReadError::Io(e) => VideoError::Connect { url: shown.to_string(), reason: e.to_string() },
            ReadError::Closed => VideoError::EndOfStream { url: shown.to_string() },
            ReadError::Malformed(reason) => VideoError::Protocol { url: shown.to_string(), reason },
        }
    }
}

/// The socket and the bytes read from it but not consumed yet.
struct Raw {
    stream: TcpStream,
    buf: BytesMut,
}

impl Raw {
    /// Reads more; `Ok(false)` at end of stream.
    async fn fill(&mut self) -> Result<bool, ReadError> {
        self.buf.reserve(64 * 1024);
        Ok(self.stream.read_buf(&mut self.buf).await.map_err(ReadError::Io)? > 0)
    }

    /// The response head up to and including the blank line.
    async fn read_head(&mut self) -> Result<BytesMut, ReadError> {
        loop {
            if let Some(end) = find(&self.buf, b"\r\n\r\n", 0) {
                return Ok(self.buf.split_to(end + 4));
            }
            if self.buf.len() > MAX_HEADER_BYTES {
                return Err(ReadError::Malformed(format!("HTTP response headers longer than {MAX_HEADER_BYTES} bytes")));
            }
            if !self.fill().await? {
                return Err(ReadError::Closed);
            }
        }
    }
}

/// Where a chunked body's decoder stands.
#[derive(Default)]
struct Chunked {
    /// Bytes left in the current chunk.
    left: usize,
    /// The CRLF after a finished chunk is still to be read.
    crlf_due: bool,
}

/// The response body, de-chunked into `out`.
struct Body {
    raw: Raw,
    chunked: Option<Chunked>,
    out: BytesMut,
}

impl Body {
    /// Appends more body bytes to `out`; `Ok(false)` at the body's end.
    async fn fill(&mut self) -> Result<bool, ReadError> {
        let Some(chunked) = &mut self.chunked else {
            if self.raw.buf.is_empty() && !self.raw.fill().await? {
                return Ok(false);
            }
            self.out.extend_from_slice(&self.raw.buf.split());
            return Ok(true);
        };
        loop {
            if chunked.left > 0 {
                if self.raw.buf.is_empty() && !self.raw.fill().await? {
                    return Ok(false);
                }
                let n = chunked.left.min(self.raw.buf.len());
                self.out.extend_from_slice(&self.raw.buf.split_to(n));
                chunked.left -= n;
                chunked.crlf_due = chunked.left == 0;
                return Ok(true);
            }
            let Some(line_end) = find(&self.raw.buf, b"\r\n", 0) else {
                if self.raw.buf.len() > 1024 {
                    return Err(ReadError::Malformed("chunk size line longer than 1024 bytes".into()));
                }
                if !self.raw.fill().await? {
                    return Ok(false);
                }
                continue;
            };
            let line = self.raw.buf.split_to(line_end + 2);
            if chunked.crlf_due {
                if line_end != 0 {
                    return Err(ReadError::Malformed("chunk not followed by CRLF".into()));
                }
                chunked.crlf_due = false;
                continue;
            }
            let size_text = String::from_utf8_lossy(&line[..line_end]);
            let size_text = size_text.split(';').next().unwrap_or("").trim();
            let size = usize::from_str_radix(size_text, 16).map_err(|_| ReadError::Malformed(format!("bad chunk size `{size_text}`")))?;
            if size == 0 {
                return Ok(false);
            }
            chunked.left = size;
        }
    }
}

/// A JPEG part and its capture time.
pub(crate) struct Part {
    t: f64,
    jpeg: BytesMut,
}

/// Splits the body into parts.
struct Multipart {
    body: Body,
    delimiter: Vec<u8>,
}

impl Multipart {
    /// The next part; `Ok(None)` at the closing delimiter.
    async fn next_part(&mut self) -> Result<Option<Part>, ReadError> {
        // 1. The delimiter line (anything before it, such as a preamble or a part's trailing CRLF, is skipped).
        loop {
            if let Some(i) = find(&self.body.out, &self.delimiter, 0) {
                self.body.out.advance(i + self.delimiter.len());
                break;
            }
            // Keep a delimiter's length minus one: it may straddle two reads.
            let keep = self.delimiter.len() - 1;
            if self.body.out.len() > keep {
                let cut = self.body.out.len() - keep;
                self.body.out.advance(cut);
            }
            self.fill_or_closed().await?;
        }
        // 2. The rest of the delimiter line: "--" closes the stream.
        let line_end = loop {
            if let Some(i) = find(&self.body.out, b"\n", 0) {
                break i;
            }
            if self.body.out.starts_with(b"--") {
                return Ok(None);
            }
            self.check_header_size()?;
            self.fill_or_closed().await?;
        };
        if self.body.out.starts_with(b"--") {
            return Ok(None);
        }
        self.body.out.advance(line_end + 1);
        // 3. Part headers, up to the blank line (a part may have none).
        let header_len = loop {
            if self.body.out.starts_with(b"\r\n") {
                break 2;
            }
            if let Some(i) = find(&self.body.out, b"\r\n\r\n", 0) {
                break i + 4;
            }
            self.check_header_size()?;
            self.fill_or_closed().await?;
        };
        let head = self.body.out.split_to(header_len);
        let mut headers = [httparse::EMPTY_HEADER; 32];
        let parsed = match httparse::parse_headers(&head, &mut headers) {
            Ok(httparse::Status::Complete((_, parsed))) => parsed,
            Ok(httparse::Status::Partial) if header_len == 2 => &[][..],
            _ => return Err(ReadError::Malformed("malformed multipart part headers".into())),
        };
        let header =
            |name: &str| parsed.iter().find(|h| h.name.eq_ignore_ascii_case(name)).map(|h| String::from_utf8_lossy(h.value).trim().to_string());
        let t = header("x-timestamp").and_then(|v| parse_timestamp(&v)).unwrap_or_else(unix_now);
        // 4. The body: by Content-Length, or up to the next delimiter.
        let jpeg = match header("content-length") {
            Some(len) => {
                let len: usize = len.parse().map_err(|_| ReadError::Malformed(format!("bad part Content-Length `{len}`")))?;
                if len > MAX_PART_BYTES {
                    return Err(ReadError::Malformed(format!("part of {len} bytes exceeds {MAX_PART_BYTES}")));
                }
                while self.body.out.len() < len {
                    self.fill_or_closed().await?;
                }
                self.body.out.split_to(len)
            }
            None => {
                let mut from = 0;
                let end = loop {
                    if let Some(i) = find(&self.body.out, &self.delimiter, from) {
                        break i;
                    }
                    if self.body.out.len() > MAX_PART_BYTES {
                        return Err(ReadError::Malformed(format!("part without Content-Length longer than {MAX_PART_BYTES} bytes")));
                    }
                    from = self.body.out.len().saturating_sub(self.delimiter.len() - 1);
                    self.fill_or_closed().await?;
                };
                let mut jpeg = self.body.out.split_to(end);
                // The line break before the delimiter belongs to the delimiter.
                let trimmed = jpeg.len() - trailing_line_break(&jpeg);
                jpeg.truncate(trimmed);
                jpeg
            }
        };
        Ok(Some(Part { t, jpeg }))
    }

    async fn fill_or_closed(&mut self) -> Result<(), ReadError> {
        if self.body.fill().await? { Ok(()) } else { Err(ReadError::Closed) }
    }

    fn check_header_size(&self) -> Result<(), ReadError> {
        if self.body.out.len() > MAX_HEADER_BYTES {
            return Err(ReadError::Malformed(format!("multipart part headers longer than {MAX_HEADER_BYTES} bytes")));
        }
        Ok(())
    }
}

/// Length of a final CRLF or LF.
fn trailing_line_break(bytes: &[u8]) -> usize {
    if bytes.ends_with(b"\r\n") {
        2
    } else if bytes.ends_with(b"\n") {
        1
    } else {
        0
    }
}

/// An `X-Timestamp` value: Unix seconds, or milliseconds when larger than 10¹¹ (year 5138 in seconds).
fn parse_timestamp(value: &str) -> Option<f64> {
    let v: f64 = value.parse().ok()?;
    let seconds = if v > 1e11 { v / 1000.0 } else { v };
    (seconds.is_finite() && seconds > 0.0).then_some(seconds)
}

/// First index ≥ `from` where `needle` starts in `haystack`.
fn find(haystack: &[u8], needle: &[u8], from: usize) -> Option<usize> {
    if needle.is_empty() || haystack.len() < from + needle.len() {
        return None;
    }
    haystack[from..].windows(needle.len()).position(|w| w == needle).map(|i| i + from)
}

struct JpegPartDecoder;

impl FrameDecoder for JpegPartDecoder {
    type Job = Part;
    fn decode(&mut self, part: Part) -> Result<Option<(f64, RgbImage)>, VideoError> {
        decode_jpeg(&part.jpeg).map(|image| Some((part.t, image)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_is_read_from_the_content_type() {
        assert_eq!(multipart_boundary("multipart/x-mixed-replace; boundary=frame").as_deref(), Some("frame"));
        assert_eq!(multipart_boundary("multipart/x-mixed-replace;boundary=\"--my b\"").as_deref(), Some("--my b"));
        assert_eq!(multipart_boundary("Multipart/X-Mixed-Replace; charset=x; Boundary=ab").as_deref(), Some("ab"));
        assert_eq!(multipart_boundary("image/jpeg"), None);
        assert_eq!(multipart_boundary("multipart/x-mixed-replace"), None);
    }

    #[test]
    fn timestamps_in_seconds_or_milliseconds() {
        assert_eq!(parse_timestamp("1767225600.25"), Some(1_767_225_600.25));
        assert_eq!(parse_timestamp("1767225600250"), Some(1_767_225_600.25));
        assert_eq!(parse_timestamp("soon"), None);
        assert_eq!(parse_timestamp("-3"), None);
    }

    #[test]
    fn find_respects_the_start() {
        assert_eq!(find(b"abcabc", b"bc", 0), Some(1));
        assert_eq!(find(b"abcabc", b"bc", 2), Some(4));
        assert_eq!(find(b"ab", b"abc", 0), None);
    }
}
