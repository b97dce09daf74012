//! Progress on stderr: one line per stage with its elapsed time, and a percentage every 10 % for
//! long stages. Library callers can silence it.

use std::time::Instant;

/// Stage reporter.
pub struct Progress {
    start: Instant,
    quiet: bool,
    last_pct: i64,
    /// (stage, seconds) in order.
    pub timings: Vec<(String, f64)>,
    stage_start: Instant,
    stage: String,
}

impl Progress {
    /// A reporter; `quiet` prints nothing.
    pub fn new(quiet: bool) -> Self {
        let now = Instant::now();
        Progress { start: now, quiet, last_pct: -1, timings: Vec::new(), stage_start: now, stage: String::new() }
    }

    /// Ends the current stage (recording its time) and starts `name`.
    pub fn stage(&mut self, name: &str) {
        self.finish_stage();
        self.stage = name.to_string();
        self.stage_start = Instant::now();
        self.last_pct = -1;
        if !self.quiet {
            eprintln!("synth: [{:7.1} s] {name}", self.start.elapsed().as_secs_f64());
        }
    }

    /// Records the running stage's time.
    pub fn finish_stage(&mut self) {
        if !self.stage.is_empty() {
            self.timings.push((std::mem::take(&mut self.stage), self.stage_start.elapsed().as_secs_f64()));
        }
    }

    /// Reports `done` of `total` within the stage.
    pub fn fraction(&mut self, done: usize, total: usize) {
        let pct = (done as f64 / total.max(1) as f64 * 100.0) as i64 / 10 * 10;
        if pct > self.last_pct && !self.quiet {
            eprintln!("synth:   {} {pct}%", self.stage);
        }
        self.last_pct = self.last_pct.max(pct);
    }

    /// Total seconds since the start.
    pub fn total(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}
