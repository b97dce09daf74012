//! Track lifecycle through the public tracker API: tentative → confirmed → lost → re-found, and
//! tentative → removed, lost → removed after the (frame-rate scaled) buffer; plus GMC, keypoint foot
//! points, bad detections and determinism.

use sitetwin_tracking::detection::{COCO17_KEYPOINTS, LEFT_ANKLE, RIGHT_ANKLE};
use sitetwin_tracking::foot::FootSource;
use sitetwin_tracking::{Affine2, BBox, Detection, Lifecycle, Tracker, TrackerConfig};

fn det(x: f64, score: f64) -> Detection {
    Detection::new(BBox::from_tlwh(x, 100.0, 40.0, 100.0), score)
}

fn states(t: &Tracker) -> Vec<(u64, Lifecycle)> {
    let mut v: Vec<(u64, Lifecycle)> = t.tracks().map(|t| (t.id(), t.state())).collect();
    v.sort_by_key(|x| x.0);
    v
}

#[test]
fn tentative_confirmed_lost_refound_removed() {
    let mut tr = Tracker::new(TrackerConfig::paper(), 30.0).unwrap();
    // Frame 1 is special in BoT-SORT (tracks confirmed at once): start with an empty frame.
    tr.update(&[], None).unwrap();
    tr.update(&[det(100.0, 0.9)], None).unwrap();
    assert_eq!(states(&tr), vec![(1, Lifecycle::Tentative)]);
    assert_eq!(
        tr.confirmed().count(),
        0,
        "tentative tracks are not reported"
    );
    tr.update(&[det(102.0, 0.9)], None).unwrap();
    assert_eq!(states(&tr), vec![(1, Lifecycle::Confirmed)]);
    assert_eq!(tr.confirmed().count(), 1);
    for k in 0..5 {
        tr.update(&[det(104.0 + 2.0 * k as f64, 0.9)], None)
            .unwrap();
    }
    // Missed: lost since frame 9.
    tr.update(&[], None).unwrap();
    assert_eq!(states(&tr), vec![(1, Lifecycle::Lost { since_frame: 9 })]);
    assert_eq!(tr.confirmed().count(), 0);
    tr.update(&[], None).unwrap();
    // Re-found with the same id near its predicted position.
    tr.update(&[det(120.0, 0.9)], None).unwrap();
    assert_eq!(states(&tr), vec![(1, Lifecycle::Confirmed)]);
    assert_eq!(tr.confirmed().next().map(|t| t.id()), Some(1));
    // Lost for good: 30 frames at 30 fps (+1, BoT-SORT's bookkeeping), then removed.
    let last = tr.frame();
    let mut removed_at = None;
    for _ in 0..40 {
        tr.update(&[], None).unwrap();
        if states(&tr) == vec![(1, Lifecycle::Removed)] {
            removed_at = Some(tr.frame());
            break;
        }
    }
    assert_eq!(removed_at, Some(last + 32));
    tr.update(&[], None).unwrap();
    assert!(
        states(&tr).is_empty(),
        "removed tracks are dropped after one update"
    );
}

#[test]
fn unmatched_tentative_track_dies_and_low_scores_do_not_start_tracks() {
    let mut tr = Tracker::new(TrackerConfig::paper(), 30.0).unwrap();
    tr.update(&[], None).unwrap();
    tr.update(&[det(100.0, 0.9), det(400.0, 0.65)], None)
        .unwrap();
    assert_eq!(
        states(&tr),
        vec![(1, Lifecycle::Tentative)],
        "0.65 < new_track_thresh 0.7"
    );
    tr.update(&[], None).unwrap();
    assert_eq!(states(&tr), vec![(1, Lifecycle::Removed)]);
}

#[test]
fn lost_buffer_scales_with_frame_rate() {
    let run = |fps: f64| {
        let mut tr = Tracker::new(TrackerConfig::paper(), fps).unwrap();
        tr.update(&[det(0.0, 0.9)], None).unwrap(); // frame 1: confirmed at once
        let mut n = 0;
        while tr.tracks().any(|t| t.state() != Lifecycle::Removed) {
            tr.update(&[], None).unwrap();
            n += 1;
        }
        n
    };
    assert_eq!(run(30.0), 32);
    assert_eq!(run(10.0), 12);
}

#[test]
fn camera_motion_compensation_keeps_identity_under_a_large_pan() {
    // The camera pans 60 px per frame: without GMC the static person's boxes never overlap.
    let cfg = TrackerConfig::paper();
    let mut with = Tracker::new(cfg.clone(), 30.0).unwrap();
    let mut without = Tracker::new(cfg, 30.0).unwrap();
    let pan = Affine2([[1.0, 0.0, -60.0], [0.0, 1.0, 0.0]]);
    for k in 0..6 {
        let d = [det(500.0 - 60.0 * k as f64, 0.95)];
        with.update(&d, if k == 0 { None } else { Some(&pan) })
            .unwrap();
        without.update(&d, None).unwrap();
    }
    let ids = |t: &Tracker| {
        t.tracks()
            .filter(|t| t.state() != Lifecycle::Removed)
            .map(|t| t.id())
            .collect::<Vec<_>>()
    };
    assert_eq!(ids(&with), vec![1]);
    assert!(without.tracks().count() > 1);
}

#[test]
fn foot_point_uses_ankles_and_is_exposed_with_covariance() {
    let mut tr = Tracker::new(TrackerConfig::default(), 30.0).unwrap();
    for k in 0..10 {
        let mut d = det(100.0, 0.97);
        let mut kp = Box::new([[0.0f32; 3]; COCO17_KEYPOINTS]);
        kp[LEFT_ANKLE] = [110.0, 190.0 + k as f32 * 0.0, 0.9];
        kp[RIGHT_ANKLE] = [130.0, 194.0, 0.9];
        d.keypoints = Some(kp);
        tr.update(&[d], None).unwrap();
    }
    let t = tr.confirmed().next().expect("confirmed");
    let [u, v] = t.foot_point();
    // The ankle midpoint (120, 192), pulled a little toward the box bottom (v = 200) by their
    // variances.
    assert!(
        (u - 120.0).abs() < 1e-6 && v > 192.0 && v < 193.0,
        "{u} {v}"
    );
    assert_eq!(t.foot_source(), FootSource::Ankles);
    let c = t.foot_covariance();
    assert!(c[0][0] > 0.0 && c[1][1] > 0.0 && (c[0][1] - c[1][0]).abs() < 1e-12);
    // Box bottom is the fallback.
    tr.update(&[det(100.0, 0.97)], None).unwrap();
    let t = tr.confirmed().next().expect("confirmed");
    assert_eq!(t.foot_source(), FootSource::BoxBottom);
    assert!(t.foot_point()[1] > 192.0 && t.foot_point()[1] < 200.0);
}

#[test]
fn bad_detections_are_errors_not_panics() {
    let mut tr = Tracker::new(TrackerConfig::default(), 30.0).unwrap();
    let nan = Detection::new(
        BBox {
            x1: f64::NAN,
            y1: 0.0,
            x2: 1.0,
            y2: 1.0,
        },
        0.9,
    );
    assert!(tr.update(&[nan], None).is_err());
    let neg = Detection::new(
        BBox {
            x1: 5.0,
            y1: 0.0,
            x2: 1.0,
            y2: 1.0,
        },
        0.9,
    );
    assert!(tr.update(&[neg], None).is_err());
    assert!(
        tr.update(&[det(0.0, 3.5)], None).is_err(),
        "scores must be probabilities"
    );
    assert_eq!(tr.frame(), 0, "a rejected frame changes nothing");
    assert!(Tracker::new(TrackerConfig::default(), 0.0).is_err());
}

#[test]
fn appearance_keeps_identity_when_two_people_cross() {
    // Two people swap places between frames (boxes overlap strongly both ways); embeddings tell them
    // apart, IoU alone would keep whoever is nearer.
    let mut tr = Tracker::new(TrackerConfig::paper(), 30.0).unwrap();
    let person = |x: f64, e: [f32; 2]| {
        let mut d = det(x, 0.95);
        d.embedding = Some(e.to_vec());
        d
    };
    for k in 0..5 {
        let off = k as f64;
        tr.update(
            &[
                person(100.0 + off, [1.0, 0.0]),
                person(120.0 - off, [0.0, 1.0]),
            ],
            None,
        )
        .unwrap();
    }
    let before: Vec<(u64, f64)> = tr
        .confirmed()
        .map(|t| (t.id(), t.feature().unwrap()[0] as f64))
        .collect();
    tr.update(
        &[person(116.0, [1.0, 0.0]), person(104.0, [0.0, 1.0])],
        None,
    )
    .unwrap();
    for t in tr.confirmed() {
        let was = before.iter().find(|b| b.0 == t.id()).expect("same ids");
        assert!(
            (t.feature().unwrap()[0] as f64 - was.1).abs() < 0.2,
            "track {} changed person",
            t.id()
        );
    }
}
