//! The ONNX detector against a NumPy/OpenCV re-implementation of ultralytics' pre- and
//! post-processing (`scripts/yolo_reference.py`), on frames rendered here and models whose boxes
//! are computed from the pixels (`scripts/make_test_models.py`): bright red (`person`) and blue
//! (`equipment`) squares on a grey, noisy background.
//!
//! Needs `scripts/.venv-onnx` (`bash scripts/onnx_venv.sh`, ~20 s); prints `NOTICE:` and passes
//! without it.
//!
//! Tolerances, and why they are tight enough to catch a wrong pipeline:
//! - the letterboxed bytes must equal `cv2.resize` + `copyMakeBorder`'s to ±1 (they are identical
//!   on all five sizes here; ±1 is allowed because where OpenCV switches from its SIMD rounding to
//!   its scalar one depends on the CPU it runs on; a wrong half-pixel convention, edge rule or pad
//!   changes whole rows and columns of the noisy background by tens of levels);
//! - boxes and keypoints agree to 0.25 frame pixels: the test model's masks are linear in the pixel
//!   values, so ±1 level in a few edge pixels moves a box by hundredths of a pixel, while mapping
//!   back with a pad off by one moves it by `1/r` ≥ 0.5 px (a pad wrong both ways cancels in the
//!   boxes; the byte comparison above catches that) and a corner-aligned resize by half a source pixel;
//! - scores agree to 0.01 (a score is a containment ratio to the 8th power);
//! - the squares are found where they were drawn to 1 px (measured: 0.48 px at worst; the model's
//!   size is the square root of a resized mass), and the ankle midpoints at their bottom centres
//!   to 1.5 px; a BGR frame swaps the classes and fails this.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;
use sitetwin_tracking::detection::{LEFT_ANKLE, RIGHT_ANKLE};
use sitetwin_tracking::detector::letterbox::Letterbox;
use sitetwin_tracking::detector::{BatchSize, DetectorConfig, OnnxDetector, OnnxReid, ReidConfig, Task};
use sitetwin_tracking::image::RgbImage;
use sitetwin_tracking::{BBox, Detection};

const RED: [u8; 3] = [255, 0, 0];
const BLUE: [u8; 3] = [0, 0, 255];

/// The venv's python and runtime library, and the generated models' directory.
struct Env {
    python: PathBuf,
    runtime: PathBuf,
    models: PathBuf,
    tmp: PathBuf,
}

fn env() -> Option<&'static Env> {
    static ENV: OnceLock<Option<Env>> = OnceLock::new();
    ENV.get_or_init(|| {
        let scripts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts");
        let python = scripts.join(".venv-onnx/bin/python");
        let Ok(runtime) = std::fs::read_to_string(scripts.join(".venv-onnx/ORT_LIB")) else {
            println!("NOTICE: scripts/.venv-onnx missing (run bash scripts/onnx_venv.sh); ONNX detector checks skipped");
            return None;
        };
        let tmp = std::env::temp_dir().join(format!("sitetwin-detector-{}", std::process::id()));
        let models = tmp.join("models");
        let status = Command::new(&python).arg(scripts.join("make_test_models.py")).arg(&models).status().unwrap();
        assert!(status.success(), "make_test_models.py failed");
        Some(Env { python, runtime: PathBuf::from(runtime.trim()), models, tmp })
    })
    .as_ref()
}

/// A square drawn into a test frame: top-left corner, side, colour, and whether a later square
/// covers part of it (its visible pixels are then not a square).
#[derive(Clone, Copy)]
struct Square {
    x: u32,
    y: u32,
    side: u32,
    rgb: [u8; 3],
    occluded: bool,
}

const fn sq(x: u32, y: u32, side: u32, rgb: [u8; 3]) -> Square {
    Square { x, y, side, rgb, occluded: false }
}

/// A frame: grey noise (equal in R, G, B, so it carries no colour) around 40, then the squares.
fn render(width: u32, height: u32, squares: &[Square], seed: u32) -> RgbImage {
    let mut img = RgbImage::filled(width, height, [0; 3]);
    let mut state = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    for y in 0..height {
        for x in 0..width {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let g = 30 + (state >> 28) as u8;
            img.set_pixel(x, y, [g, g, g]);
        }
    }
    for s in squares {
        for y in s.y..(s.y + s.side).min(height) {
            for x in s.x..(s.x + s.side).min(width) {
                img.set_pixel(x, y, s.rgb);
            }
        }
    }
    img
}

/// The test scenes: several sizes and aspect ratios (down-, up- and unscaled), both colours,
/// squares at the borders, a blue square over a red one.
fn scenes() -> Vec<(RgbImage, Vec<Square>)> {
    let mut red_under = sq(400, 450, 100, RED);
    red_under.occluded = true;
    let defs: Vec<(u32, u32, Vec<Square>)> = vec![
        (1280, 720, vec![sq(100, 200, 120, RED), sq(700, 300, 80, BLUE), sq(1216, 40, 64, RED), red_under, sq(470, 520, 60, BLUE)]),
        (480, 640, vec![sq(0, 100, 50, RED), sq(300, 500, 90, BLUE), sq(200, 20, 40, RED), sq(380, 590, 50, RED)]),
        (640, 640, vec![sq(60, 70, 30, RED), sq(400, 380, 45, BLUE)]),
        (333, 249, vec![sq(50, 50, 40, RED), sq(250, 180, 30, BLUE)]),
        (1000, 701, vec![sq(20, 600, 90, BLUE), sq(500, 0, 100, RED), sq(930, 330, 70, RED)]),
    ];
    defs.into_iter().enumerate().map(|(i, (w, h, s))| (render(w, h, &s, i as u32), s)).collect()
}

/// Runs the reference on `frames` and returns its per-frame detections.
fn reference(env: &Env, model: &str, frames: &[&RgbImage], tag: &str, letterbox_out: bool) -> Vec<Vec<Value>> {
    let dir = env.tmp.join(tag);
    std::fs::create_dir_all(&dir).unwrap();
    let frames_json: Vec<Value> = frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let path = dir.join(format!("{i}.rgb"));
            std::fs::write(&path, f.as_bytes()).unwrap();
            let mut v = serde_json::json!({"rgb": path, "width": f.width(), "height": f.height()});
            if letterbox_out {
                v["letterbox_out"] = dir.join(format!("{i}.boxed")).to_string_lossy().into();
            }
            v
        })
        .collect();
    let job = serde_json::json!({"model": env.models.join(model), "conf": 0.25, "iou": 0.7, "max_det": 300, "frames": frames_json});
    let job_path = dir.join("job.json");
    std::fs::write(&job_path, job.to_string()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/yolo_reference.py");
    let out = Command::new(&env.python).arg(script).arg(&job_path).output().unwrap();
    assert!(out.status.success(), "yolo_reference.py: {}", String::from_utf8_lossy(&out.stderr));
    let parsed: Value = serde_json::from_slice(&out.stdout).unwrap();
    parsed["frames"].as_array().unwrap().iter().map(|f| f.as_array().unwrap().clone()).collect()
}

fn detector(env: &Env, model: &str) -> OnnxDetector {
    OnnxDetector::load(&DetectorConfig::new(env.models.join(model)).with_runtime(&env.runtime)).unwrap()
}

fn bbox_of(v: &Value) -> BBox {
    let b: Vec<f64> = v["bbox"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    BBox { x1: b[0], y1: b[1], x2: b[2], y2: b[3] }
}

/// Pairs every reference detection with ours (same class, best IoU, one to one), checks the
/// counts, boxes, scores and keypoints, and returns the largest coordinate difference.
fn compare(ours: &[Detection], theirs: &[Value], what: &str) -> f64 {
    assert_eq!(ours.len(), theirs.len(), "{what}: {} detections, reference {}: {ours:?} vs {theirs:?}", ours.len(), theirs.len());
    let mut used = vec![false; ours.len()];
    let mut worst = 0.0f64;
    for t in theirs {
        let tb = bbox_of(t);
        let class = t["class"].as_str().unwrap();
        let (i, d) = ours
            .iter()
            .enumerate()
            .filter(|(i, d)| !used[*i] && d.class.as_deref() == Some(class))
            .max_by(|a, b| a.1.bbox.iou(&tb).total_cmp(&b.1.bbox.iou(&tb)))
            .unwrap_or_else(|| panic!("{what}: no {class} detection of ours for reference {t}"));
        used[i] = true;
        let diffs = [d.bbox.x1 - tb.x1, d.bbox.y1 - tb.y1, d.bbox.x2 - tb.x2, d.bbox.y2 - tb.y2];
        let mut max = diffs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((d.score - t["score"].as_f64().unwrap()).abs() < 0.01, "{what}: score {} vs {t}", d.score);
        if let Some(kpts) = t.get("keypoints") {
            let ours_k = d.keypoints.as_ref().unwrap_or_else(|| panic!("{what}: pose detection without keypoints"));
            for (k, tk) in ours_k.iter().zip(kpts.as_array().unwrap()) {
                let tk: Vec<f64> = tk.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
                max = max.max((k[0] as f64 - tk[0]).abs()).max((k[1] as f64 - tk[1]).abs());
                assert!((k[2] as f64 - tk[2]).abs() < 0.01, "{what}: keypoint confidence");
            }
        }
        assert!(max < 0.25, "{what}: box {:?} vs reference {tb:?} ({max:.3} px apart)", d.bbox);
        worst = worst.max(max);
    }
    worst
}

/// How far the closest detection of `class` is from the drawn square (largest edge difference, px).
fn placement_error(dets: &[Detection], s: &Square, class: &str) -> f64 {
    let drawn = BBox::from_tlwh(s.x as f64, s.y as f64, s.side as f64, s.side as f64);
    dets.iter()
        .filter(|d| d.class.as_deref() == Some(class))
        .map(|d| [d.bbox.x1 - drawn.x1, d.bbox.y1 - drawn.y1, d.bbox.x2 - drawn.x2, d.bbox.y2 - drawn.y2].iter().fold(0.0f64, |m, v| m.max(v.abs())))
        .fold(f64::INFINITY, f64::min)
}

/// Whether a detection of `class` lies on the drawn square (every edge within 1 px).
fn found(dets: &[Detection], s: &Square, class: &str) -> bool {
    placement_error(dets, s, class) < 1.0
}

fn class_of(s: &Square) -> &'static str {
    if s.rgb == RED { "person" } else { "equipment" }
}

#[test]
fn letterbox_bytes_match_opencv() {
    let Some(env) = env() else { return };
    let scenes = scenes();
    let frames: Vec<&RgbImage> = scenes.iter().map(|(f, _)| f).collect();
    reference(env, "squares_detect.onnx", &frames, "letterbox", true);
    for (i, f) in frames.iter().enumerate() {
        let ours = Letterbox::new(f.width(), f.height(), 640, 640).unwrap().apply(f);
        let theirs = std::fs::read(env.tmp.join(format!("letterbox/{i}.boxed"))).unwrap();
        assert_eq!(ours.len(), theirs.len());
        let differing = ours.iter().zip(&theirs).filter(|(a, b)| a != b).count();
        let max = ours.iter().zip(&theirs).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
        println!("letterbox {}×{}: {differing} of {} bytes differ from OpenCV, by at most {max}", f.width(), f.height(), ours.len());
        assert!(max <= 1, "{}×{}: a byte differs by {max}", f.width(), f.height());
    }
}

#[test]
fn detections_match_the_reference_and_the_drawn_squares() {
    let Some(env) = env() else { return };
    let mut det = detector(env, "squares_detect.onnx");
    let info = det.info().clone();
    assert_eq!((info.task, info.input_width, info.input_height, info.batch), (Task::Detect, 640, 640, BatchSize::Dynamic));
    assert_eq!(info.class_names, ["person", "equipment"]);
    let scenes = scenes();
    let frames: Vec<&RgbImage> = scenes.iter().map(|(f, _)| f).collect();
    let theirs = reference(env, "squares_detect.onnx", &frames, "detect", false);
    let mut worst = 0.0f64;
    let mut worst_placement = 0.0f64;
    for ((frame, squares), theirs) in scenes.iter().zip(&theirs) {
        let what = format!("{}×{}", frame.width(), frame.height());
        let ours = det.detect(frame).unwrap();
        worst = worst.max(compare(&ours, theirs, &what));
        for s in squares.iter().filter(|s| !s.occluded) {
            worst_placement = worst_placement.max(placement_error(&ours, s, class_of(s)));
            assert!(found(&ours, s, class_of(s)), "{what}: {} square at ({}, {}) side {} not found in {ours:?}", class_of(s), s.x, s.y, s.side);
        }
        assert!(ours.len() >= squares.len(), "{what}: {ours:?}");
    }
    println!("detect: boxes within {worst:.4} px of the NumPy reference, within {worst_placement:.3} px of the drawn squares");
}

#[test]
fn a_bgr_frame_fails() {
    let Some(env) = env() else { return };
    let mut det = detector(env, "squares_detect.onnx");
    let (frame, squares) = &scenes()[0];
    let mut bgr = frame.clone();
    for p in bgr.as_bytes_mut().chunks_exact_mut(3) {
        p.swap(0, 2);
    }
    let dets = det.detect(&bgr).unwrap();
    for s in squares.iter().filter(|s| !s.occluded) {
        assert!(!found(&dets, s, class_of(s)), "a BGR frame still finds the {} square at ({}, {})", class_of(s), s.x, s.y);
    }
}

#[test]
fn class_filter_keeps_only_the_named_classes() {
    let Some(env) = env() else { return };
    let config = DetectorConfig::new(env.models.join("squares_detect.onnx")).with_runtime(&env.runtime).with_classes(["equipment"]);
    let mut det = OnnxDetector::load(&config).unwrap();
    let dets = det.detect(&scenes()[0].0).unwrap();
    assert!(!dets.is_empty() && dets.iter().all(|d| d.class.as_deref() == Some("equipment")), "{dets:?}");
    let unknown = DetectorConfig { classes: Some(vec!["forklift".into()]), ..config };
    assert!(OnnxDetector::load(&unknown).unwrap_err().to_string().contains("forklift"));
}

#[test]
fn batch_equals_single() {
    let Some(env) = env() else { return };
    let mut det = detector(env, "squares_detect.onnx");
    let scenes = scenes();
    let frames: Vec<&RgbImage> = scenes.iter().map(|(f, _)| f).collect();
    let batched = det.detect_batch(&frames).unwrap();
    assert_eq!(batched.len(), frames.len());
    for (f, b) in frames.iter().zip(&batched) {
        let single = det.detect(f).unwrap();
        assert_eq!(single.len(), b.len());
        for (s, b) in single.iter().zip(b) {
            assert_eq!(s.class, b.class);
            assert!(s.bbox.iou(&b.bbox) > 0.9999 && (s.score - b.score).abs() < 1e-5, "{s:?} vs {b:?}");
        }
    }
}

#[test]
fn pose_keypoints_match_the_reference_and_ankles_are_the_bottom_centre() {
    let Some(env) = env() else { return };
    let mut det = detector(env, "squares_pose.onnx");
    assert_eq!(det.info().task, Task::Pose);
    assert_eq!(det.info().class_names, ["person"]);
    let scenes = scenes();
    let frames: Vec<&RgbImage> = scenes.iter().map(|(f, _)| f).collect();
    let theirs = reference(env, "squares_pose.onnx", &frames, "pose", false);
    let mut worst = 0.0f64;
    for ((frame, squares), theirs) in scenes.iter().zip(&theirs) {
        let what = format!("pose {}×{}", frame.width(), frame.height());
        let ours = det.detect(frame).unwrap();
        worst = worst.max(compare(&ours, theirs, &what));
        for s in squares.iter().filter(|s| !s.occluded && s.rgb == RED) {
            let foot = [s.x as f64 + s.side as f64 / 2.0, (s.y + s.side) as f64];
            let near = ours.iter().filter_map(|d| d.ankle_midpoint(0.5)).any(|(p, _)| (p[0] - foot[0]).abs() < 1.5 && (p[1] - foot[1]).abs() < 1.5);
            assert!(near, "{what}: no ankle midpoint at the bottom centre {foot:?} of the square at ({}, {})", s.x, s.y);
        }
        for d in &ours {
            let k = d.keypoints.as_ref().unwrap();
            assert!(k[LEFT_ANKLE][0] < k[RIGHT_ANKLE][0], "{what}: left ankle left of right ankle in the image");
        }
    }
    println!("pose: boxes and keypoints within {worst:.4} px of the NumPy reference");
}

#[test]
fn reid_embeds_the_colour_of_each_crop() {
    let Some(env) = env() else { return };
    let mut det = detector(env, "squares_detect.onnx");
    let config = ReidConfig { runtime: Some(env.runtime.clone()), ..ReidConfig::new(env.models.join("reid_tiny.onnx")) };
    let mut reid = OnnxReid::load(&config).unwrap();
    let (frame, _) = &scenes()[1];
    let mut dets = det.detect(frame).unwrap();
    reid.embed(frame, &mut dets).unwrap();
    for d in &dets {
        let e = d.embedding.as_ref().unwrap();
        assert_eq!(e.len(), 24);
        // [N, 3, 4, 2] flattened: 8 red cells, 8 green, 8 blue.
        let mean = |c: usize| e[8 * c..8 * c + 8].iter().sum::<f32>() / 8.0;
        let (own, other) = if d.class.as_deref() == Some("person") { (mean(0), mean(2)) } else { (mean(2), mean(0)) };
        assert!(own > 0.8 && other < 0.05 && mean(1) < 0.05, "{d:?}");
    }
}

#[test]
fn bad_inputs_are_clear_errors() {
    let Some(env) = env() else { return };
    let missing = DetectorConfig::new(env.models.join("nope.onnx")).with_runtime(&env.runtime);
    assert!(OnnxDetector::load(&missing).unwrap_err().to_string().contains("not found"));
    let no_lib = DetectorConfig::new(env.models.join("squares_detect.onnx")).with_runtime("/nonexistent/libonnxruntime.so");
    assert!(OnnxDetector::load(&no_lib).unwrap_err().to_string().contains("onnx_venv.sh"));
    // The ReID model's [N, 24] output is not a YOLO layout.
    let reid_as_yolo = DetectorConfig::new(env.models.join("reid_tiny.onnx")).with_runtime(&env.runtime);
    let err = OnnxDetector::load(&reid_as_yolo).unwrap_err().to_string();
    assert!(err.contains("[N, 3, H, W]") || err.contains("YOLO"), "{err}");
    let mut det = detector(env, "squares_detect.onnx");
    let empty = RgbImage::new(0, 0, Vec::new()).unwrap();
    assert!(det.detect(&empty).unwrap_err().to_string().contains("empty frame"));
}

#[test]
fn fixed_batch_and_transposed_exports_give_the_same_detections() {
    let Some(env) = env() else { return };
    let scenes = scenes();
    // Three frames through a batch of 2: the second run is padded with a grey frame.
    let frames: Vec<&RgbImage> = scenes.iter().take(3).map(|(f, _)| f).collect();
    let expected = detector(env, "squares_detect.onnx").detect_batch(&frames).unwrap();
    let mut fixed = detector(env, "squares_detect_b2.onnx");
    assert_eq!(fixed.info().batch, BatchSize::Fixed(2));
    let mut transposed = detector(env, "squares_detect_t.onnx");
    for (name, det) in [("fixed batch", &mut fixed), ("transposed", &mut transposed)] {
        let got = det.detect_batch(&frames).unwrap();
        assert_eq!(got.len(), 3, "{name}");
        for (g, e) in got.iter().zip(&expected) {
            assert_eq!(g.len(), e.len(), "{name}");
            for (g, e) in g.iter().zip(e) {
                assert!(g.class == e.class && g.bbox.iou(&e.bbox) > 0.9999 && (g.score - e.score).abs() < 1e-5, "{name}: {g:?} vs {e:?}");
            }
        }
    }
}
