//! Line and token reading for the text formats (ascii PLY and PCD, XYZ), with a cap on line
//! length so a file without newlines cannot make us buffer all of it.

use std::io::{BufRead, Read};

use super::{Format, IoError};

/// Longest line accepted in a text body.
pub(crate) const MAX_LINE: u64 = 1 << 20;

/// Reads lines one at a time, counting them (1-based) for error messages.
pub(crate) struct Lines<R> {
    r: R,
    buf: String,
    pub line_no: u64,
    format: Format,
}

impl<R: BufRead> Lines<R> {
    pub(crate) fn new(r: R, format: Format, first_line_no: u64) -> Self {
        Lines { r, buf: String::new(), line_no: first_line_no.saturating_sub(1), format }
    }

    /// The next line without its line ending, or `None` at the end of the file.
    pub(crate) fn next_line(&mut self) -> Result<Option<&str>, IoError> {
        self.buf.clear();
        let n = self.r.by_ref().take(MAX_LINE).read_line(&mut self.buf).map_err(|e| match e.kind() {
            std::io::ErrorKind::InvalidData => {
                IoError::corrupt(self.format, format!("line {} is not text (invalid UTF-8)", self.line_no + 1))
            }
            _ => IoError::Io(e),
        })?;
        if n == 0 {
            return Ok(None);
        }
        self.line_no += 1;
        if n as u64 == MAX_LINE && !self.buf.ends_with('\n') {
            return Err(IoError::corrupt(self.format, format!("line {} is longer than {MAX_LINE} bytes", self.line_no)));
        }
        Ok(Some(self.buf.trim_end_matches(['\n', '\r'])))
    }
}

/// A whitespace token stream over [`Lines`], ignoring line boundaries (ascii PLY allows either).
pub(crate) struct Tokens<R> {
    lines: Lines<R>,
    /// Tokens of the current line, as byte ranges into `line`.
    line: String,
    spans: Vec<(usize, usize)>,
    at: usize,
}

impl<R: BufRead> Tokens<R> {
    pub(crate) fn new(lines: Lines<R>) -> Self {
        Tokens { lines, line: String::new(), spans: Vec::new(), at: 0 }
    }

    pub(crate) fn line_no(&self) -> u64 {
        self.lines.line_no
    }

    /// The next token, or `None` at the end of the file.
    pub(crate) fn next_token(&mut self) -> Result<Option<&str>, IoError> {
        while self.at >= self.spans.len() {
            let Some(l) = self.lines.next_line()? else { return Ok(None) };
            self.line.clear();
            self.line.push_str(l);
            self.spans.clear();
            self.at = 0;
            let bytes = self.line.as_bytes();
            let mut i = 0;
            while i < bytes.len() {
                while i < bytes.len() && bytes[i].is_ascii_whitespace() {
                    i += 1;
                }
                let s = i;
                while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
                    i += 1;
                }
                if i > s {
                    self.spans.push((s, i));
                }
            }
        }
        let (s, e) = self.spans[self.at];
        self.at += 1;
        Ok(Some(&self.line[s..e]))
    }
}

/// Parses a number token (Rust float syntax: also accepts `nan`, `inf`; callers check finiteness
/// where a coordinate is meant).
pub(crate) fn number(tok: &str) -> Option<f64> {
    tok.parse::<f64>().ok()
}
