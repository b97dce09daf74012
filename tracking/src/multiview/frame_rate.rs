//! The cameras' frame rate from a recording's frame numbers and timestamps, for the trackers'
//! frame-based windows when nobody says the rate.
//!
//! Per camera, each pair of consecutive frames gives `Δframe / Δt`; the median over all pairs of all
//! cameras is robust to a dropped frame (a doubled Δframe over a doubled Δt gives the same rate) and
//! to the odd jittered timestamp.

use std::collections::HashMap;
use std::hash::Hash;

/// The median rate over `(camera, frame number, time in seconds)` triples given in time order;
/// `None` when no camera has two frames with increasing number and time.
pub fn estimate_fps<K: Eq + Hash>(frames: impl IntoIterator<Item = (K, u64, f64)>) -> Option<f64> {
    let mut last: HashMap<K, (u64, f64)> = HashMap::new();
    let mut rates = Vec::new();
    for (camera, frame, t) in frames {
        if let Some((f0, t0)) = last.insert(camera, (frame, t))
            && frame > f0
            && t > t0
        {
            rates.push((frame - f0) as f64 / (t - t0));
        }
    }
    if rates.is_empty() {
        return None;
    }
    rates.sort_by(f64::total_cmp);
    let r = rates[rates.len() / 2];
    (r.is_finite() && r > 0.0).then_some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_rate_ignores_dropped_frames_and_other_cameras_clocks() {
        // Camera 0 at 10 fps with frame 3 dropped; camera 1 at 10 fps, offset by 0.03 s.
        let mut frames = vec![(0, 0, 0.0), (0, 1, 0.1), (0, 2, 0.2), (0, 4, 0.4), (0, 5, 0.5)];
        frames.extend((0..5u64).map(|k| (1, k + 100, 0.03 + k as f64 * 0.1)));
        let fps = estimate_fps(frames).unwrap();
        assert!((fps - 10.0).abs() < 1e-9, "{fps}");
    }

    #[test]
    fn no_rate_without_two_increasing_frames() {
        assert_eq!(estimate_fps(Vec::<(u8, u64, f64)>::new()), None);
        assert_eq!(estimate_fps([("a", 3, 1.0), ("b", 4, 2.0)]), None, "one frame per camera");
        assert_eq!(estimate_fps([("a", 3, 1.0), ("a", 2, 2.0)]), None, "frame number went back");
    }
}
