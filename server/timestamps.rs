//! Time as the server stores and shows it: integer microseconds since the Unix epoch in the database,
//! RFC 3339 (UTC) in JSON.

use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;

/// Now, in microseconds since the Unix epoch.
pub fn now_micros() -> i64 {
    let now = OffsetDateTime::now_utc();
    (now.unix_timestamp_nanos() / 1000) as i64
}

/// RFC 3339 text of a microsecond timestamp (UTC).
pub fn rfc3339(micros: i64) -> String {
    OffsetDateTime::from_unix_timestamp_nanos(micros as i128 * 1000)
        .ok()
        .and_then(|t| t.format(&Rfc3339).ok())
        .unwrap_or_else(|| micros.to_string())
}

/// Parses RFC 3339 text into microseconds since the Unix epoch.
pub fn parse_rfc3339(text: &str) -> Option<i64> {
    OffsetDateTime::parse(text, &Rfc3339).ok().map(|t| (t.unix_timestamp_nanos() / 1000) as i64)
}

/// Parses a time given on the HTTP API: seconds since the Unix epoch (`1700000000.25`) or RFC 3339
/// (`2023-11-14T22:13:20.25Z`), into microseconds. The error says which forms are accepted.
pub fn parse_api_time(text: &str) -> Result<i64, String> {
    let t = text.trim();
    if let Ok(seconds) = t.parse::<f64>() {
        // ±1e11 s spans years 1 to 5138, well inside i64 microseconds.
        if seconds.is_finite() && seconds.abs() < 1e11 {
            return Ok((seconds * 1e6).round() as i64);
        }
        return Err(format!("`{t}` is out of range: give seconds since the Unix epoch or an RFC 3339 time"));
    }
    parse_rfc3339(t).ok_or_else(|| format!("`{t}` is not a time: give seconds since the Unix epoch (e.g. 1700000000.5) or RFC 3339 (e.g. 2023-11-14T22:13:20Z)"))
}

/// Microseconds as seconds (f64), as the API shows `t`.
pub fn seconds(micros: i64) -> f64 {
    micros as f64 / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_rfc3339() {
        let t = 1_700_000_000_123_456;
        let s = rfc3339(t);
        assert_eq!(s, "2023-11-14T22:13:20.123456Z");
        assert_eq!(parse_rfc3339(&s), Some(t));
    }

    #[test]
    fn api_times_are_seconds_or_rfc3339() {
        assert_eq!(parse_api_time("1700000000.123456"), Ok(1_700_000_000_123_456));
        assert_eq!(parse_api_time("2023-11-14T22:13:20.123456Z"), Ok(1_700_000_000_123_456));
        assert_eq!(parse_api_time("2023-11-14T23:13:20+01:00"), Ok(1_700_000_000_000_000));
        assert!(parse_api_time("yesterday").unwrap_err().contains("RFC 3339"));
        assert!(parse_api_time("1e300").is_err());
        assert!(parse_api_time("NaN").is_err());
    }
}
