//! Image-based camera-motion estimation (`gmc::SparseFlow`) on synthetic frames with a known
//! motion: a smooth random texture (value noise — continuous, so a warped frame is rendered exactly
//! rather than resampled) moved by a shift, a rotation about an off-centre point, a zoom. The bar
//! is issue #9's: the estimate maps every point of a grid within 0.5 px of the true motion. Then
//! an independently moving object (masked by its detection box, and not), degenerate frames, and
//! the tracker keeping ids under a pan measured from the pixels.

use sitetwin_tracking::gmc::SparseFlow;
use sitetwin_tracking::image::GrayImage;
use sitetwin_tracking::{Affine2, BBox, Detection, Lifecycle, Tracker, TrackerConfig};

mod gmc_common;

use gmc_common::*;

/// Estimates the motion between two renders of the scene, first frame at `base`.
fn estimate_between(base: &Affine2, motion: &Affine2) -> Affine2 {
    let mut flow = SparseFlow::default();
    assert_eq!(flow.estimate(&render(base, None), &[]), Affine2::IDENTITY, "the first frame has nothing to compare with");
    flow.estimate(&render(&compose(motion, base), None), &[])
}

#[test]
fn shifts_rotations_and_zooms_are_measured_within_half_a_pixel() {
    let base = Affine2::IDENTITY;
    let cases = [
        ("sub-pixel shift", about(0.0, 1.0, (0.0, 0.0), (0.4, -0.25))),
        ("shift", about(0.0, 1.0, (0.0, 0.0), (7.3, -3.6))),
        ("large shift", about(0.0, 1.0, (0.0, 0.0), (-24.6, 11.2))),
        ("1.5° about (180, 100) + shift", about(1.5, 1.0, (180.0, 100.0), (3.2, -1.7))),
        ("−1° about (500, 300)", about(-1.0, 1.0, (500.0, 300.0), (0.0, 0.0))),
        ("zoom 1.015 about (400, 150) + shift", about(0.0, 1.015, (400.0, 150.0), (-2.5, 1.25))),
        ("zoom 0.99, 0.8°, shift", about(0.8, 0.99, (250.0, 220.0), (5.0, 2.0))),
    ];
    for (name, truth) in cases {
        let est = estimate_between(&base, &truth);
        let err = grid_error(&est, &truth);
        println!("{name}: worst grid error {err:.3} px, estimate {:?}", est.0);
        assert!(err < 0.5, "{name}: worst grid error {err:.3} px (estimate {:?}, truth {:?})", est.0, truth.0);
    }
}

#[test]
fn identical_frames_give_the_identity() {
    let mut flow = SparseFlow::default();
    let frame = render(&Affine2::IDENTITY, None);
    flow.estimate(&frame, &[]);
    let est = flow.estimate(&frame, &[]);
    let err = grid_error(&est, &Affine2::IDENTITY);
    assert!(err < 0.02, "identical frames moved by up to {err} px: {:?}", est.0);
}

#[test]
fn an_object_moving_on_its_own_is_masked_out_by_its_detection_box() {
    let camera = about(0.6, 1.0, (320.0, 180.0), (4.3, -2.2));
    // The camera turns 0.6° and shifts by a fraction of a pixel. A large (200×150) object moves
    // (8, 1) px in the image, about (4, 3) px more than the scene around it. Its contrast dwarfs
    // the scene's, so unmasked it gets the strongest corners, and its motion is close enough to the
    // camera's to pass as inliers.
    let box0 = BBox { x1: 220.0, y1: 110.0, x2: 420.0, y2: 260.0 };
    let box1 = BBox { x1: box0.x1 + 8.0, y1: box0.y1 + 1.0, x2: box0.x2 + 8.0, y2: box0.y2 + 1.0 };
    let f0 = render(&Affine2::IDENTITY, Some((box0, (0.0, 0.0))));
    let f1 = render(&camera, Some((box1, (0.0, 0.0))));
    let mut masked = SparseFlow::default();
    masked.estimate(&f0, &[box0]);
    let with_mask = grid_error(&masked.estimate(&f1, &[box1]), &camera);
    let mut unmasked = SparseFlow::default();
    unmasked.estimate(&f0, &[]);
    let without_mask = grid_error(&unmasked.estimate(&f1, &[]), &camera);
    println!("worst grid error with the box masked {with_mask:.3} px, without {without_mask:.3} px");
    assert!(with_mask < 0.5, "masked: {with_mask} px");
    assert!(without_mask > 1.0 && without_mask > 4.0 * with_mask, "the object should pull the unmasked estimate off: {without_mask} px");
}

#[test]
fn degenerate_frames_give_the_identity_without_panicking() {
    let mut flow = SparseFlow::default();
    let flat = GrayImage::new(W, H, vec![117; (W * H) as usize]).unwrap();
    for _ in 0..3 {
        assert_eq!(flow.estimate(&flat, &[]), Affine2::IDENTITY);
    }
    let tiny = GrayImage::new(1, 1, vec![3]).unwrap();
    for _ in 0..3 {
        assert_eq!(flow.estimate(&tiny, &[BBox { x1: -5.0, y1: -5.0, x2: 5.0, y2: 5.0 }]), Affine2::IDENTITY);
    }
    let empty = GrayImage::new(0, 0, Vec::new()).unwrap();
    assert_eq!(flow.estimate(&empty, &[]), Affine2::IDENTITY);
    // Boxes anywhere, even absurd ones, only mask.
    let weird = [BBox { x1: f64::NAN, y1: 0.0, x2: 1e300, y2: -1e300 }, BBox { x1: -1e9, y1: -1e9, x2: 1e9, y2: 1e9 }];
    flow.estimate(&render(&Affine2::IDENTITY, None), &weird);
    assert_eq!(flow.estimate(&render(&Affine2::IDENTITY, None), &weird), Affine2::IDENTITY, "no corners outside a box covering everything");
}

#[test]
fn a_size_change_re_seeds_and_the_next_frame_is_measured_again() {
    let mut flow = SparseFlow::default();
    flow.estimate(&render(&Affine2::IDENTITY, None), &[]);
    // The camera reconnects at half the resolution.
    let half = |img: &GrayImage| {
        let px = (0..H / 2).flat_map(|y| (0..W / 2).map(move |x| (x, y))).map(|(x, y)| img.get(2 * x, 2 * y)).collect();
        GrayImage::new(W / 2, H / 2, px).unwrap()
    };
    assert_eq!(flow.estimate(&half(&render(&Affine2::IDENTITY, None)), &[]), Affine2::IDENTITY);
    let est = flow.estimate(&half(&render(&about(0.0, 1.0, (0.0, 0.0), (6.0, 3.0)), None)), &[]);
    // At half resolution the scene's (6, 3) is (3, 1.5).
    let (dx, dy) = est.map(100.0, 80.0);
    assert!((dx - 103.0).abs() < 0.5 && (dy - 81.5).abs() < 0.5, "after the size change: {:?}", est.0);
}

#[test]
fn a_tracker_fed_the_measured_pan_keeps_its_ids() {
    // The camera pans 45 px per frame over a static scene with three standing workers (40 px
    // wide boxes): without compensation consecutive boxes of one worker never overlap.
    let workers = [(120.0, 150.0), (300.0, 120.0), (470.0, 170.0)];
    let cfg = TrackerConfig::paper();
    let mut with = Tracker::new(cfg.clone(), 30.0).unwrap();
    let mut without = Tracker::new(cfg, 30.0).unwrap();
    let mut flow = SparseFlow::default();
    for k in 0..6 {
        let pan = -45.0 * k as f64 + 90.0;
        let camera = about(0.0, 1.0, (0.0, 0.0), (pan, 0.0));
        let boxes: Vec<BBox> = workers.iter().map(|&(x, y)| BBox::from_tlwh(x + pan, y, 40.0, 100.0)).collect();
        let motion = flow.estimate(&render(&camera, None), &boxes);
        if k > 0 {
            assert!(grid_error(&motion, &about(0.0, 1.0, (0.0, 0.0), (-45.0, 0.0))) < 0.5, "frame {k}: {:?}", motion.0);
        }
        let dets: Vec<Detection> = boxes.iter().map(|&b| Detection::new(b, 0.95)).collect();
        with.update(&dets, (k > 0).then_some(&motion)).unwrap();
        without.update(&dets, None).unwrap();
    }
    let ids = |t: &Tracker| {
        let mut v: Vec<u64> = t.tracks().filter(|t| t.state() != Lifecycle::Removed).map(|t| t.id()).collect();
        v.sort();
        v
    };
    assert_eq!(ids(&with), vec![1, 2, 3]);
    assert!(without.tracks().count() > 3, "without compensation the pan should break the tracks");
}

#[test]
fn motion_written_into_the_jsonl_lines_compensates_a_replay() {
    // What the server's video ingest does: measure each frame's motion, write it into the line;
    // what `sitetwin track` does later: read the lines and track them.
    use sitetwin_tracking::io::{FrameDetections, jsonl};
    use sitetwin_tracking::sequence::track_sequence;
    let workers = [(120.0, 150.0), (300.0, 120.0), (470.0, 170.0)];
    let mut flow = SparseFlow::default();
    let mut text = String::new();
    for k in 0..6u64 {
        let pan = -45.0 * k as f64 + 90.0;
        let boxes: Vec<BBox> = workers.iter().map(|&(x, y)| BBox::from_tlwh(x + pan, y, 40.0, 100.0)).collect();
        let motion = flow.estimate(&render(&about(0.0, 1.0, (0.0, 0.0), (pan, 0.0)), None), &boxes);
        let frame = FrameDetections {
            frame: k + 1,
            t: Some(k as f64 / 30.0),
            detections: boxes.iter().map(|&b| Detection::new(b, 0.95)).collect(),
            motion: (k > 0).then_some(motion),
        };
        text += &jsonl::to_line("cam0", &frame).unwrap();
        text.push('\n');
    }
    let mut frames = jsonl::parse(&text, "replay", None).unwrap();
    assert!(frames[1..].iter().all(|f| f.motion.is_some()));
    // (frame, id) of every reported (confirmed) box.
    let reported = |frames: &[FrameDetections]| {
        let run = track_sequence(frames, 1, TrackerConfig::paper(), 30.0).unwrap();
        run.rows.iter().map(|r| (r.frame, r.id)).collect::<Vec<_>>()
    };
    let all: Vec<(u64, i64)> = (1..=6).flat_map(|f| (1..=3).map(move |id| (f, id))).collect();
    assert_eq!(reported(&frames), all, "every worker reported in every frame under its first id");
    frames.iter_mut().for_each(|f| f.motion = None);
    let without = reported(&frames);
    assert!(without.len() < all.len(), "without the motion the replay should lose the workers: {without:?}");
}
