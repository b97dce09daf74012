//! Server configuration: what `sitetwin serve` (and `demo`) is told on the command line or through the
//! environment, validated once at start-up so the rest of the server can trust it.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// Everything the server needs to start.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Address to listen on (default `127.0.0.1:8080`).
    pub bind: SocketAddr,
    /// Directory holding the SQLite database (when used) and every stored cloud file.
    pub data_dir: PathBuf,
    /// `sqlite://…` or `postgres://…`; `None` means the embedded SQLite file in `data_dir`.
    pub database_url: Option<String>,
    /// Largest accepted upload body, in bytes.
    pub max_upload_bytes: u64,
    /// Skip authentication entirely (only allowed on a loopback bind).
    pub no_auth: bool,
    /// How many background cloud jobs (LAZ copies, …) run at once.
    pub background_workers: usize,
    /// The `sitetwin` executable that runs decoder-heavy jobs in a child process (`sitetwin convert`),
    /// so a decoder crash on a hostile file cannot take the server down. `None` runs them in-process.
    pub worker_exe: Option<PathBuf>,
    /// Settings of every site's live pipeline (re-ordering window, fusion step, …).
    pub pipeline: crate::ingest::RunnerConfig,
    /// How long fused positions are kept before each site's newest step (`None`: forever).
    pub position_retention: Option<Duration>,
    /// How many registration jobs run at once (default 1: each one already uses every core).
    pub registration_workers: usize,
    /// The detector run on cameras that send images (`None`: such cameras are told it is missing).
    pub detector: Option<crate::vision::DetectorSettings>,
    /// Refine every site's camera poses from shared sightings this often (`None`, the default: only
    /// when asked over the API).
    pub refine_extrinsics_every: Option<Duration>,
}

/// Default upload limit: 20 GiB, enough for a paper-scale TLS scan as uncompressed LAS.
pub const DEFAULT_MAX_UPLOAD_BYTES: u64 = 20 << 30;

impl ServerConfig {
    /// A configuration with the documented defaults and the given data directory.
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        ServerConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: data_dir.into(),
            database_url: None,
            max_upload_bytes: DEFAULT_MAX_UPLOAD_BYTES,
            no_auth: false,
            background_workers: 1,
            worker_exe: None,
            pipeline: crate::ingest::RunnerConfig::default(),
            position_retention: Some(crate::objects::DEFAULT_RETENTION),
            registration_workers: 1,
            detector: None,
            refine_extrinsics_every: None,
        }
    }

    /// Refuses combinations that would be unsafe or meaningless.
    pub fn validate(&self) -> Result<(), String> {
        if self.no_auth && !self.bind.ip().is_loopback() {
            return Err(format!(
                "--no-auth is only allowed on a loopback address, not {}: bind 127.0.0.1 or create tokens \
                 with `sitetwin token create --role admin`",
                self.bind
            ));
        }
        if self.max_upload_bytes == 0 {
            return Err("--max-upload-bytes must be greater than zero".into());
        }
        let p = &self.pipeline;
        if !(p.reorder_window.is_finite() && (0.0..=10.0).contains(&p.reorder_window)) {
            return Err(format!("--reorder-window must be between 0 and 10 seconds, got {}", p.reorder_window));
        }
        if p.fusion_step.is_some_and(|s| !(s.is_finite() && s > 0.0 && s <= 10.0)) {
            // (0 was turned into `None` by the flag parser: a step per input timestamp.)
            return Err("--fusion-step must be a positive number of seconds up to 10 (or 0 for a step per input timestamp)".into());
        }
        if p.smoothing_lag.is_some_and(|s| !(s.is_finite() && s > 0.0 && s <= 60.0)) {
            // Memory grows with the lag: every object's states over it are held.
            return Err("--smoothing-lag must be a positive number of seconds up to 60 (or 0 to store the filtered positions)".into());
        }
        if self.background_workers == 0 {
            return Err("at least one background worker is needed".into());
        }
        if self.registration_workers == 0 {
            return Err("--registration-workers must be at least 1".into());
        }
        Ok(())
    }

    /// The database URL actually used: the explicit one, or the SQLite file in the data directory.
    pub fn effective_database_url(&self) -> String {
        match &self.database_url {
            Some(url) => url.clone(),
            None => format!("sqlite://{}?mode=rwc", self.data_dir.join("sitetwin.db").display()),
        }
    }
}

/// Parses a byte size such as `20GiB`, `500M`, `1048576`: binary multiples for K/M/G/T with or
/// without `i`/`B` (a limit is about memory and disk, where powers of two are what people mean).
pub fn parse_byte_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (digits, unit) = t.split_at(split);
    let n: u64 = digits.parse().map_err(|_| format!("`{text}` is not a byte size (e.g. 20GiB, 512M, 1048576)"))?;
    let shift = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" => 10,
        "m" | "mb" | "mib" => 20,
        "g" | "gb" | "gib" => 30,
        "t" | "tb" | "tib" => 40,
        other => return Err(format!("unknown size unit `{other}` in `{text}` (use K, M, G or T)")),
    };
    n.checked_mul(1u64 << shift).ok_or_else(|| format!("`{text}` is too large"))
}

/// Parses a retention such as `7d`, `12h`, `90m`, `3600s` or `3600`; `off`/`forever` is `None`.
pub fn parse_retention(text: &str) -> Result<Option<Duration>, String> {
    let t = text.trim().to_ascii_lowercase();
    if t == "off" || t == "forever" || t == "none" {
        return Ok(None);
    }
    let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (digits, unit) = t.split_at(split);
    let n: u64 = digits.parse().map_err(|_| format!("`{text}` is not a duration (e.g. 7d, 12h, 90m, 3600s, or off)"))?;
    let unit_s = match unit.trim() {
        "" | "s" => 1,
        "m" | "min" => 60,
        "h" => 3600,
        "d" => 86_400,
        "w" => 7 * 86_400,
        other => return Err(format!("unknown duration unit `{other}` in `{text}` (use s, m, h, d or w)")),
    };
    let secs = n.checked_mul(unit_s).filter(|s| *s > 0 && *s < 100 * 365 * 86_400).ok_or_else(|| format!("`{text}` must be between 1 s and 100 years, or off"))?;
    Ok(Some(Duration::from_secs(secs)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_sizes_parse_with_binary_units() {
        assert_eq!(parse_byte_size("1048576"), Ok(1 << 20));
        assert_eq!(parse_byte_size("20GiB"), Ok(20 << 30));
        assert_eq!(parse_byte_size("512M"), Ok(512 << 20));
        assert_eq!(parse_byte_size("3kb"), Ok(3 << 10));
        assert!(parse_byte_size("lots").is_err());
        assert!(parse_byte_size("5 parsecs").is_err());
        assert!(parse_byte_size("99999999999T").is_err());
    }

    #[test]
    fn retentions_parse_with_units() {
        assert_eq!(parse_retention("7d"), Ok(Some(Duration::from_secs(7 * 86_400))));
        assert_eq!(parse_retention("90m"), Ok(Some(Duration::from_secs(5400))));
        assert_eq!(parse_retention("3600"), Ok(Some(Duration::from_secs(3600))));
        assert_eq!(parse_retention("off"), Ok(None));
        assert!(parse_retention("0d").is_err());
        assert!(parse_retention("7 fortnights").is_err());
        assert!(parse_retention("99999999999999w").is_err());
    }

    #[test]
    fn no_auth_only_on_loopback() {
        let mut c = ServerConfig::new("/tmp/x");
        c.no_auth = true;
        assert!(c.validate().is_ok());
        c.bind = "0.0.0.0:8080".parse().unwrap();
        assert!(c.validate().unwrap_err().contains("loopback"));
        c.bind = "[::1]:8080".parse().unwrap();
        assert!(c.validate().is_ok());
    }
}
