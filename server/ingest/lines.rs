//! Reading the detection lines a camera sends (DESIGN.md JSONL, one frame per line) and refusing what
//! the pipeline cannot use, with the line number and the reason.

use sitetwin_tracking::io::jsonl;

use super::ParsedFrame;

/// Longest accepted line (a frame of a few hundred detections with keypoints and embeddings).
pub const MAX_LINE_BYTES: usize = 1 << 20;
/// Most frames in one batch.
pub const MAX_FRAMES_PER_BATCH: usize = 10_000;

/// A line that cannot be ingested.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LineError {
    /// 1-based line number within the batch or message.
    pub line: usize,
    /// What is wrong and what to do.
    pub detail: String,
}

impl std::fmt::Display for LineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.detail)
    }
}

/// Parses every non-blank line of `text` as a frame of the camera named `camera` (a line naming
/// another camera is refused: it was sent to the wrong endpoint). Every frame needs a finite `t`.
pub fn parse_batch(text: &str, camera: &str) -> Result<Vec<ParsedFrame>, LineError> {
    let mut frames = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let raw = raw.trim();
        if raw.is_empty() {
            continue;
        }
        if frames.len() >= MAX_FRAMES_PER_BATCH {
            return Err(LineError { line, detail: format!("more than {MAX_FRAMES_PER_BATCH} frames in one batch; split it") });
        }
        frames.push(parse_line(raw, camera).map_err(|detail| LineError { line, detail })?);
    }
    Ok(frames)
}

fn parse_line(raw: &str, camera: &str) -> Result<ParsedFrame, String> {
    if raw.len() > MAX_LINE_BYTES {
        return Err(format!("the line is {} bytes; at most {MAX_LINE_BYTES} are accepted", raw.len()));
    }
    let mut parsed = jsonl::parse_all(raw, "line").map_err(|e| {
        let text = e.to_string();
        // The reader names a file and line; here the caller already knows which line.
        format!("not a DESIGN.md detection line: {}", text.strip_prefix("line:1: ").unwrap_or(&text))
    })?;
    let (name, frame) = match (parsed.pop(), parsed.is_empty()) {
        (Some(one), true) => one,
        _ => return Err("expected exactly one JSON object on the line".into()),
    };
    if !name.is_empty() && name != camera {
        return Err(format!("the line is for camera {name:?}, but this is camera {camera:?}'s stream"));
    }
    match frame.t {
        None => return Err("the frame has no `t` (seconds since the Unix epoch); fusion needs one per frame".into()),
        Some(t) if !(t.is_finite() && t.abs() < 1e11) => return Err(format!("t = {t} is not a usable time in seconds")),
        Some(_) => {}
    }
    if frame.frame > i64::MAX as u64 {
        return Err(format!("frame number {} is too large", frame.frame));
    }
    Ok(ParsedFrame { frame, line: raw.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"camera":"cam0","frame":3,"t":1700000000.5,"detections":[{"bbox":[1,2,30,80],"score":0.9,"class":"person"}]}"#;

    #[test]
    fn good_lines_parse_with_their_text() {
        let text = format!("{GOOD}\n\n{}\n", GOOD.replace("\"frame\":3", "\"frame\":4"));
        let frames = parse_batch(&text, "cam0").unwrap();
        assert_eq!(frames.len(), 2);
        assert_eq!(frames[1].frame.frame, 4);
        assert_eq!(frames[0].frame.detections.len(), 1);
        assert_eq!(frames[0].line, GOOD);
    }

    #[test]
    fn bad_lines_are_refused_with_their_number() {
        let cases = [
            (format!("{GOOD}\nnot json"), 2, "detection line"),
            (GOOD.replace("cam0", "cam9"), 1, "cam9"),
            (GOOD.replace(",\"t\":1700000000.5", ""), 1, "no `t`"),
            (GOOD.replace("[1,2,30,80]", "[1,2]"), 1, ""),
            (format!("{GOOD}\n{GOOD}{GOOD}"), 2, ""),
        ];
        for (text, line, needle) in cases {
            let e = parse_batch(&text, "cam0").unwrap_err();
            assert_eq!(e.line, line, "{e}");
            assert!(e.detail.contains(needle), "{e}");
        }
        let huge = format!("{{\"camera\":\"cam0\",\"frame\":1,\"t\":1,\"detections\":[],\"pad\":\"{}\"}}", "x".repeat(MAX_LINE_BYTES));
        assert!(parse_batch(&huge, "cam0").unwrap_err().detail.contains("bytes"));
    }
}
