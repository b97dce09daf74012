//! A worker's body as the detector sees it: COCO-17 keypoints in 3-D from the foot point, heading,
//! height and gait phase, and the capsule that occludes other workers.
//!
//! The ankles are modelled at ground level, symmetric about the foot point (one forward, one back
//! by the gait), so the midpoint of the two ankle keypoints *is* the ground-truth foot point — the
//! quantity DESIGN.md's fused `position` is — and projecting it lands on the ankle midpoint up to
//! perspective (sub-pixel) and the keypoint noise.

use super::movers::State;

/// (lateral to the left, forward, height) of each COCO-17 keypoint as fractions of body height,
/// before the gait swing. Order: nose, l/r eye, l/r ear, l/r shoulder, l/r elbow, l/r wrist,
/// l/r hip, l/r knee, l/r ankle.
const KEYPOINTS: [(f64, f64, f64); 17] = [
    (0.0, 0.06, 0.935),
    (0.018, 0.05, 0.95),
    (-0.018, 0.05, 0.95),
    (0.045, 0.0, 0.94),
    (-0.045, 0.0, 0.94),
    (0.115, 0.0, 0.82),
    (-0.115, 0.0, 0.82),
    (0.135, 0.0, 0.63),
    (-0.135, 0.0, 0.63),
    (0.13, 0.03, 0.485),
    (-0.13, 0.03, 0.485),
    (0.06, 0.0, 0.53),
    (-0.06, 0.0, 0.53),
    (0.06, 0.0, 0.285),
    (-0.06, 0.0, 0.285),
    (0.06, 0.0, 0.0),
    (-0.06, 0.0, 0.0),
];

/// Capsule radius of a body for occlusion, metres.
pub const BODY_RADIUS: f64 = 0.22;

/// 3-D keypoints of a worker of `height` in `state` at time `t`, plus the top of the head (index 17).
pub fn keypoints(state: &State, height: f64, t: f64) -> [[f64; 3]; 18] {
    let (c, s) = (state.heading.cos(), state.heading.sin());
    let fwd = [c, s];
    let left = [-s, c];
    let swing = (state.speed / 1.2).min(1.0);
    let phase = std::f64::consts::TAU * 0.9 * t;
    let stride = 0.32 * swing * phase.sin(); // metres, left ankle forward when positive
    let mut out = [[0.0; 3]; 18];
    for (k, (l, f, z)) in KEYPOINTS.iter().enumerate() {
        let side = if k % 2 == 1 { 1.0 } else { -1.0 };
        let mut fwd_m = f * height;
        match k {
            15 | 16 => fwd_m += side * stride,
            13 | 14 => fwd_m += side * 0.5 * stride,
            9 | 10 | 7 | 8 => fwd_m -= side * 0.5 * stride,
            _ => {}
        }
        let lat_m = l * height;
        out[k] = [
            state.foot[0] + lat_m * left[0] + fwd_m * fwd[0],
            state.foot[1] + lat_m * left[1] + fwd_m * fwd[1],
            state.foot[2] + z * height,
        ];
    }
    out[17] = [state.foot[0], state.foot[1], state.foot[2] + height];
    out
}

/// Whether the segment from `a` to `b` passes through the body capsule (axis from foot + r to head
/// − r) before its last `slack` metres.
pub fn blocks(foot: [f64; 3], height: f64, a: [f64; 3], b: [f64; 3], slack: f64) -> bool {
    let p0 = [foot[0], foot[1], foot[2] + BODY_RADIUS];
    let p1 = [foot[0], foot[1], foot[2] + height - BODY_RADIUS];
    let (s, t, d2) = segment_distance(a, b, p0, p1);
    let _ = t;
    let len = dist(a, b);
    d2 < BODY_RADIUS * BODY_RADIUS && s * len < len - slack
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Closest points of segments p(s) = a + s (b − a), q(t) = c + t (d − c), s, t ∈ [0, 1]:
/// returns (s, t, squared distance).
fn segment_distance(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> (f64, f64, f64) {
    let sub = |x: [f64; 3], y: [f64; 3]| [x[0] - y[0], x[1] - y[1], x[2] - y[2]];
    let dot = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    let (u, v, w) = (sub(b, a), sub(d, c), sub(a, c));
    let (aa, bb, cc, dd, ee) = (dot(u, u), dot(u, v), dot(v, v), dot(u, w), dot(v, w));
    let den = aa * cc - bb * bb;
    let mut s = if den > 1e-12 { ((bb * ee - cc * dd) / den).clamp(0.0, 1.0) } else { 0.0 };
    let mut t = if cc > 1e-12 { ((bb * s + ee) / cc).clamp(0.0, 1.0) } else { 0.0 };
    if aa > 1e-12 {
        s = ((bb * t - dd) / aa).clamp(0.0, 1.0);
        t = if cc > 1e-12 { ((bb * s + ee) / cc).clamp(0.0, 1.0) } else { 0.0 };
    }
    let p = [a[0] + s * u[0], a[1] + s * u[1], a[2] + s * u[2]];
    let q = [c[0] + t * v[0], c[1] + t * v[1], c[2] + t * v[2]];
    let e = sub(p, q);
    (s, t, dot(e, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ankle_midpoint_is_the_foot_point() {
        let st = State { foot: [3.0, -2.0, 1.25], heading: 0.7, speed: 1.3, velocity: [0.0; 3] };
        for t in [0.0, 0.13, 0.77] {
            let k = keypoints(&st, 1.8, t);
            for i in 0..3 {
                assert!((0.5 * (k[15][i] + k[16][i]) - st.foot[i]).abs() < 1e-12);
            }
            assert!((k[17][2] - 3.05).abs() < 1e-12);
        }
    }

    #[test]
    fn capsule_blocks_a_line_through_it_only() {
        let foot = [0.0, 0.0, 0.0];
        assert!(blocks(foot, 1.8, [-5.0, 0.0, 1.0], [5.0, 0.0, 1.0], 0.1));
        assert!(!blocks(foot, 1.8, [-5.0, 0.5, 1.0], [5.0, 0.5, 1.0], 0.1));
        // Target just in front of the body: not blocked.
        assert!(!blocks(foot, 1.8, [-5.0, 0.0, 1.0], [-1.0, 0.0, 1.0], 0.1));
    }
}
