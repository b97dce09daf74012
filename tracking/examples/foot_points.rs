//! How the 3D stage consumes the tracker: feed DESIGN.md JSONL detections with COCO-17 keypoints
//! and read each confirmed track's smoothed foot point and 2×2 pixel covariance.
//!
//! ```text
//! cargo run -p sitetwin-tracking --example foot_points -- [detections.jsonl] [--camera ID]
//! ```
//! Without a file it tracks a small synthetic walk (a worker whose ankles are visible, then hidden).

use sitetwin_tracking::foot::FootSource;
use sitetwin_tracking::io::jsonl;
use sitetwin_tracking::{Tracker, TrackerConfig};

fn synthetic() -> String {
    let mut s = String::new();
    for f in 0..20 {
        let x = 100.0 + 3.0 * f as f64;
        let mut kp = vec![[0.0f64, 0.0, 0.0]; 17];
        let conf = if f < 12 { 0.9 } else { 0.1 }; // ankles occluded from frame 12 on
        kp[15] = [x + 12.0, 296.0, conf];
        kp[16] = [x + 28.0, 298.0, conf];
        let kps: Vec<String> = kp
            .iter()
            .map(|k| format!("[{},{},{}]", k[0], k[1], k[2]))
            .collect();
        s.push_str(&format!(
            "{{\"camera\":\"cam0\",\"frame\":{f},\"t\":{:.3},\"detections\":[{{\"bbox\":[{x},100,{},300],\"score\":0.97,\"class\":\"person\",\"keypoints\":[{}]}}]}}\n",
            f as f64 / 10.0,
            x + 40.0,
            kps.join(",")
        ));
    }
    s
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let camera = args
        .iter()
        .position(|a| a == "--camera")
        .and_then(|i| args.get(i + 1))
        .cloned();
    let file = args
        .iter()
        .find(|a| !a.starts_with("--") && Some(*a) != camera.as_ref());
    let text = match file {
        Some(f) => std::fs::read_to_string(f)?,
        None => synthetic(),
    };
    let frames = jsonl::parse(&text, "detections", camera.as_deref())?;
    let mut tracker = Tracker::new(TrackerConfig::default(), 10.0)?;
    for f in &frames {
        tracker.update(&f.detections, f.motion.as_ref())?;
        for t in tracker.confirmed() {
            let [u, v] = t.foot_point();
            let c = t.foot_covariance();
            let src = match t.foot_source() {
                FootSource::Ankles => "ankles",
                FootSource::BoxBottom => "box bottom (degraded)",
            };
            println!(
                "frame {:>3} track {:>2} {:<8} foot ({u:7.1}, {v:7.1}) px  σ = ({:.1}, {:.1}) px  from {src}",
                f.frame,
                t.id(),
                t.class().unwrap_or("?"),
                c[0][0].sqrt(),
                c[1][1].sqrt()
            );
        }
    }
    Ok(())
}
