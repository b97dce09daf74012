//! The frames several synchronised cameras took at one instant, associated together.
//!
//! Fused one camera after another, the first camera of an instant decides against the prediction
//! alone, and every later camera against a state the earlier ones already moved. At low frame
//! rates that order is what loses identities: at WILDTRACK's 2 Hz a prediction has spread over
//! half a metre, two people pass each other a metre apart, and one camera's box, elongated along
//! its grazing ray, fits either of them. The other six cameras saw the same two people at the same
//! instant, and together they say which is which.
//!
//! So each camera's assignment is decided against the objects as the *other* cameras' observations
//! of the instant place them: starting from every camera against the prediction, each camera in
//! turn is re-assigned against the prediction updated with what the other cameras are currently
//! assigned, until no assignment changes (a few rounds; it is a coordinate descent of the joint
//! assignment, each step the same one-to-one problem [`super::associate`] solves). Leaving the
//! camera's own observations out keeps an assignment from confirming itself.
//!
//! Only association is decided here; [`super::Fusion::update_instant`] then fuses the observations
//! camera by camera as before, and starts objects from those that fit none.

use std::collections::HashMap;

use super::associate::associate;
use super::binding::Binding;
use super::object::Object;
use super::{FusionConfig, Observation};

/// Most re-assignment rounds, each re-deciding every camera. On WILDTRACK (seven cameras, up to 40
/// people per instant) 8 rounds give the same results as 4; 1 round does not.
const MAX_ROUNDS: usize = 4;

/// One camera's frame of the instant: its index and its (finite) observations.
pub(super) type CameraObservations<'a> = (usize, Vec<&'a Observation>);

/// Per frame, its `(observation, object)` pairs, decided jointly (see the module docs). `objects`
/// are predicted to the instant.
pub(super) fn joint_matches(
    cfg: &FusionConfig,
    objects: &[Object],
    bindings: &HashMap<(usize, u64), Binding>,
    t: f64,
    frames: &[CameraObservations],
) -> Vec<Vec<(usize, usize)>> {
    let decide = |objects: &[Object], (camera, observations): &CameraObservations| {
        let mut m = associate(cfg, objects, bindings, *camera, t, observations);
        m.sort_unstable();
        m
    };
    let mut plans: Vec<Vec<(usize, usize)>> = frames.iter().map(|f| decide(objects, f)).collect();
    if frames.len() < 2 {
        return plans;
    }
    for _ in 0..MAX_ROUNDS {
        let mut changed = false;
        for k in 0..frames.len() {
            let others = placed_by_others(objects, frames, &plans, k, t);
            let plan = decide(&others, &frames[k]);
            if plan != plans[k] {
                plans[k] = plan;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    plans
}

/// The objects updated with every frame's assigned observations but frame `k`'s, and counted as
/// seen now where any were.
fn placed_by_others(objects: &[Object], frames: &[CameraObservations], plans: &[Vec<(usize, usize)>], k: usize, t: f64) -> Vec<Object> {
    let mut out = objects.to_vec();
    for (f, plan) in plans.iter().enumerate().filter(|(f, _)| *f != k) {
        for &(i, j) in plan {
            let p = &frames[f].1[i].point;
            out[j].filter.update(&p.position, &p.covariance);
            out[j].last_seen = t;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Point3, Vector3};

    use super::*;
    use crate::fusion::Fusion;
    use crate::fusion::tests::obs;

    /// Two people predicted at x = 0 (A) and x = 1 (B), 0.5 m uncertain, who both stepped half a
    /// metre west: A is at −0.5, B at 0.4. Camera 0 sees only B, along its ray (0.6 m along x);
    /// cameras 1 and 2 see both sharply.
    fn crossing() -> (Vec<Object>, Vec<Vec<Observation>>) {
        let person = |id, x: f64| {
            let mut o = Object::new(id, "person", 1.0, &Point3::new(x, 0.0, 0.0), &Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.01)), 0.1);
            o.confirmed = true;
            o
        };
        let mut along_ray = obs(0, 1, 0.4, 0.0);
        along_ray.point.covariance = Matrix3::from_diagonal(&Vector3::new(0.36, 0.0025, 0.0004));
        let sharp = |camera, track, x| {
            let mut o = obs(camera, track, x, 0.0);
            o.point.covariance = Matrix3::from_diagonal(&Vector3::new(0.0025, 0.0025, 0.0004));
            o
        };
        let frames = vec![vec![along_ray], vec![sharp(1, 1, -0.5), sharp(1, 2, 0.4)], vec![sharp(2, 1, -0.5), sharp(2, 2, 0.4)]];
        (vec![person(1, 0.0), person(2, 1.0)], frames)
    }

    #[test]
    fn the_other_cameras_decide_what_one_ambiguous_box_is() {
        let (objects, frames) = crossing();
        let cfg = FusionConfig::default();
        let views: Vec<CameraObservations> = frames.iter().enumerate().map(|(c, f)| (c, f.iter().collect())).collect();
        // Alone, camera 0's box is nearer A's prediction.
        assert_eq!(joint_matches(&cfg, &objects, &HashMap::new(), 1.0, &views[..1]), vec![vec![(0, 0)]]);
        let joint = joint_matches(&cfg, &objects, &HashMap::new(), 1.0, &views);
        assert_eq!(joint, vec![vec![(0, 1)], vec![(0, 0), (1, 1)], vec![(0, 0), (1, 1)]]);
    }

    #[test]
    fn fused_camera_by_camera_the_first_box_goes_to_the_wrong_person_and_fused_together_it_does_not() {
        let (objects, frames) = crossing();
        let run = |together: bool| {
            let mut f = Fusion::new(FusionConfig::default()).unwrap();
            f.objects = objects.clone();
            f.next_id = 3;
            if together {
                let views: Vec<(usize, &[Observation])> = frames.iter().enumerate().map(|(c, o)| (c, o.as_slice())).collect();
                f.update_instant(1.0, &views);
            } else {
                for (c, o) in frames.iter().enumerate() {
                    f.update(c, 1.0, o);
                }
            }
            assert_eq!(f.objects.len(), 2, "no one was born");
            // The object camera 0's box was fused into.
            f.objects.iter().find(|o| o.recent.iter().any(|s| s.0 == 0)).map(|o| o.id)
        };
        assert_eq!(run(false), Some(1), "camera by camera, B's box went to A");
        assert_eq!(run(true), Some(2), "together, to B");
    }
}
