//! `metrics3d` on closed-form cases: a fixed offset, interpolation between ticks, the nearest-path
//! variant against the synchronised error, the skip rules, class filter and flag splits.

use sitetwin_tracking::io::objects::{FusedObject, ObjectsLine, method};
use sitetwin_tracking::metrics3d::{Eval3dConfig, evaluate};

fn obj(id: &str, class: &str, p: [f64; 3]) -> FusedObject {
    FusedObject::at(id, class, p, method::RAYMARCH)
}

fn line(t: f64, objects: Vec<FusedObject>) -> ObjectsLine {
    ObjectsLine { t, objects }
}

/// Two workers walking along x at 1 m/s, 4 m apart, truth at 10 Hz for 2 s.
fn truth() -> Vec<ObjectsLine> {
    (0..=20)
        .map(|k| {
            let t = k as f64 / 10.0;
            line(t, vec![obj("a", "person", [t, 0.0, 0.0]), obj("b", "person", [t, 4.0, 0.5])])
        })
        .collect()
}

#[test]
fn a_constant_offset_of_30_cm_is_an_ate_of_30_cm() {
    let hyp: Vec<ObjectsLine> = truth()
        .into_iter()
        .map(|mut l| {
            for o in &mut l.objects {
                o.position[2] += 0.3;
                o.id = format!("h{}", o.id);
            }
            l
        })
        .collect();
    let r = evaluate(&truth(), &hyp, &Eval3dConfig::default()).unwrap();
    assert_eq!(r.ate.count, 42);
    for v in [r.ate.mean, r.ate.rmse, r.ate.median, r.ate.p90, r.ate.max] {
        assert!((v - 0.3).abs() < 1e-12, "{v}");
    }
    assert!(r.ate.mean_xy.abs() < 1e-12);
    assert_eq!((r.identity.mota, r.identity.idf1, r.identity.num_switches), (1.0, 1.0, 0));
    // Planar distances ignore the vertical offset.
    let flat = evaluate(&truth(), &hyp, &Eval3dConfig::default().with_planar(true)).unwrap();
    assert!(flat.ate.mean.abs() < 1e-12);
    // A gate below the offset matches nothing.
    let tight = evaluate(&truth(), &hyp, &Eval3dConfig::default().with_gate(0.29)).unwrap();
    assert_eq!((tight.counts.matches, tight.identity.num_misses, tight.identity.num_false_positives), (0, 42, 42));
    assert!(tight.ate.mean.is_nan());
}

#[test]
fn truth_is_interpolated_halfway_between_ticks() {
    // Hypotheses at t = 0.05, 0.15, …: the truth there is halfway between two ticks.
    let hyp: Vec<ObjectsLine> = (0..20)
        .map(|k| {
            let t = k as f64 / 10.0 + 0.05;
            line(t, vec![obj("1", "person", [t + 0.3, 0.0, 0.0])])
        })
        .collect();
    let r = evaluate(&truth(), &hyp, &Eval3dConfig::default()).unwrap();
    assert_eq!((r.counts.steps, r.counts.matches, r.identity.num_misses), (20, 20, 20));
    assert!((r.ate.mean - 0.3).abs() < 1e-9 && (r.ate.max - 0.3).abs() < 1e-9, "{:?}", r.ate);
    // Every truth tick, even the first and last, has a hypothesis step within half a tick.
    assert_eq!(r.counts.truth_ticks_without_steps, 0);
}

#[test]
fn the_nearest_path_error_never_exceeds_the_synchronised_one() {
    // A hypothesis lagging 0.5 s behind worker a lies on a's path: 0.5 m synchronised, 0 on the path.
    let hyp: Vec<ObjectsLine> = (5..=20)
        .map(|k| {
            let t = k as f64 / 10.0;
            line(t, vec![obj("1", "person", [t - 0.5, 0.1, 0.0])])
        })
        .collect();
    let r = evaluate(&truth(), &hyp, &Eval3dConfig::default()).unwrap();
    assert!((r.ate.mean - (0.25f64 + 0.01).sqrt()).abs() < 1e-9);
    assert!((r.path.mean - 0.1).abs() < 1e-9 && r.path.rmse <= r.ate.rmse);
}

#[test]
fn steps_outside_the_truth_or_across_a_gap_are_skipped_and_counted() {
    let mut gappy = truth();
    gappy.retain(|l| !(0.75..1.25).contains(&l.t)); // a 0.5 s hole, 5 truth steps
    let hyp = vec![
        line(-1.0, vec![obj("1", "person", [0.0; 3])]),
        line(1.0, vec![obj("1", "person", [1.0, 0.0, 0.0])]),
        line(1.5, vec![obj("1", "person", [1.5, 0.0, 0.0])]),
        line(9.0, vec![obj("1", "person", [0.0; 3])]),
    ];
    let r = evaluate(&gappy, &hyp, &Eval3dConfig::default()).unwrap();
    assert_eq!((r.counts.skipped_outside_truth, r.counts.skipped_truth_gap, r.counts.steps), (2, 1, 1));
    assert!((r.max_truth_gap - 0.2).abs() < 1e-9);
}

#[test]
fn classes_filter_both_sides_and_flags_split_the_error() {
    let mut t = truth();
    for l in &mut t {
        l.objects.push(obj("truck", "truck", [10.0, 10.0, 0.0]));
    }
    let hyp: Vec<ObjectsLine> = t
        .iter()
        .map(|l| {
            let mut a = obj("h", "person", l.objects[0].position);
            a.position[0] += 0.2;
            a.predicted = l.t > 1.0;
            let mut k = obj("k", "truck", [10.0, 10.6, 0.0]);
            k.degraded = true;
            line(l.t, vec![a, k])
        })
        .collect();
    let all = evaluate(&t, &hyp, &Eval3dConfig::default()).unwrap();
    assert_eq!((all.counts.truth_ids, all.counts.matches, all.identity.num_misses), (3, 42, 21));
    assert_eq!((all.ate_predicted.count, all.ate_degraded.count, all.ate_normal.count), (10, 21, 11));
    assert!((all.ate_by_class["truck"].mean - 0.6).abs() < 1e-9);
    assert!((all.ate_by_class["person"].mean - 0.2).abs() < 1e-9);
    assert_eq!((all.counts.predicted_hypotheses, all.counts.degraded_hypotheses), (10, 21));
    let trucks = evaluate(&t, &hyp, &Eval3dConfig::default().with_class(Some("truck".into()))).unwrap();
    assert_eq!((trucks.counts.truth_objects, trucks.counts.hypotheses, trucks.identity.mota), (21, 21, 1.0));
}

#[test]
fn refuses_unusable_settings_and_truth() {
    for gate in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
        assert!(evaluate(&truth(), &[], &Eval3dConfig::default().with_gate(gate)).is_err());
    }
    assert!(evaluate(&[], &[], &Eval3dConfig::default()).is_err());
    let twice = vec![line(0.0, vec![]), line(0.0, vec![])];
    assert!(evaluate(&twice, &[], &Eval3dConfig::default()).unwrap_err().to_string().contains("two lines"));
    // No hypotheses at all: every true object missed, nothing to average.
    let r = evaluate(&truth(), &[], &Eval3dConfig::default()).unwrap();
    assert_eq!(r.counts.steps, 0);
    assert!(r.identity.mota.is_nan() && r.ate.mean.is_nan());
}
