//! Process metrics in the Prometheus text exposition format, kept in plain atomics and one small
//! map so recording a request costs next to nothing and `/metrics` needs no exporter crate.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};

/// Counters and gauges of one server process.
#[derive(Debug, Default)]
pub struct Metrics {
    http: Mutex<BTreeMap<(String, String, u16), (u64, f64)>>,
    /// Bytes received in cloud uploads (accepted or not).
    pub upload_bytes: AtomicU64,
    /// Uploads stored.
    pub uploads_accepted: AtomicU64,
    /// Uploads refused (bad format, too large, corrupt, …).
    pub uploads_rejected: AtomicU64,
    /// Background jobs running now.
    pub jobs_running: AtomicI64,
    /// Background jobs finished successfully.
    pub jobs_succeeded: AtomicU64,
    /// Background jobs that failed.
    pub jobs_failed: AtomicU64,
}

impl Metrics {
    /// Records one HTTP request by method, matched route template and status.
    pub fn record_request(&self, method: &str, route: &str, status: u16, seconds: f64) {
        let mut map = self.http.lock().unwrap_or_else(|p| p.into_inner());
        let e = map.entry((method.to_string(), route.to_string(), status)).or_default();
        e.0 += 1;
        e.1 += seconds;
    }

    /// Renders every metric; `database_up` is sampled by the caller.
    pub fn render(&self, database_up: bool) -> String {
        let mut out = String::new();
        out.push_str("# HELP sitetwin_http_requests_total HTTP requests by method, route and status.\n");
        out.push_str("# TYPE sitetwin_http_requests_total counter\n");
        let map = self.http.lock().unwrap_or_else(|p| p.into_inner()).clone();
        for ((m, r, s), (n, _)) in &map {
            let _ = writeln!(out, "sitetwin_http_requests_total{{method=\"{m}\",route=\"{}\",status=\"{s}\"}} {n}", escape(r));
        }
        out.push_str("# HELP sitetwin_http_request_duration_seconds_sum Time spent answering requests.\n");
        out.push_str("# TYPE sitetwin_http_request_duration_seconds_sum counter\n");
        for ((m, r, s), (_, secs)) in &map {
            let _ = writeln!(
                out,
                "sitetwin_http_request_duration_seconds_sum{{method=\"{m}\",route=\"{}\",status=\"{s}\"}} {secs:.6}",
                escape(r)
            );
        }
        let counters = [
            ("sitetwin_upload_bytes_total", "Bytes received in cloud uploads.", self.upload_bytes.load(Ordering::Relaxed) as i64),
            ("sitetwin_uploads_accepted_total", "Cloud uploads stored.", self.uploads_accepted.load(Ordering::Relaxed) as i64),
            ("sitetwin_uploads_rejected_total", "Cloud uploads refused.", self.uploads_rejected.load(Ordering::Relaxed) as i64),
            ("sitetwin_jobs_succeeded_total", "Background jobs finished.", self.jobs_succeeded.load(Ordering::Relaxed) as i64),
            ("sitetwin_jobs_failed_total", "Background jobs failed.", self.jobs_failed.load(Ordering::Relaxed) as i64),
        ];
        for (name, help, v) in counters {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}");
        }
        let gauges = [
            ("sitetwin_jobs_running", "Background jobs running now.", self.jobs_running.load(Ordering::Relaxed)),
            ("sitetwin_database_up", "1 when the database answered the last probe.", database_up as i64),
        ];
        for (name, help, v) in gauges {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {v}");
        }
        out
    }
}

fn escape(label: &str) -> String {
    label.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_prometheus_text() {
        let m = Metrics::default();
        m.record_request("GET", "/api/v1/sites", 200, 0.5);
        m.record_request("GET", "/api/v1/sites", 200, 0.25);
        let text = m.render(true);
        assert!(text.contains("sitetwin_http_requests_total{method=\"GET\",route=\"/api/v1/sites\",status=\"200\"} 2"));
        assert!(text.contains("sitetwin_http_request_duration_seconds_sum{method=\"GET\",route=\"/api/v1/sites\",status=\"200\"} 0.750000"));
        assert!(text.contains("sitetwin_database_up 1"));
    }
}
