//! Fixed-lag smoothing of the pipeline's steps, for offline runs.
//!
//! A step is held until the fusion has recorded `lag` seconds of frames after it, then its objects
//! get their smoothed states ([`crate::fusion::smoother`]): position, covariance and velocity from
//! the frames before *and* after. A fixed lag rather than the whole run keeps memory bounded on a
//! day of video: a few seconds of states per object. The backward pass runs in blocks of half the
//! lag, so each state is smoothed about three times, not once per step.
//!
//! Past a couple of seconds a later frame says almost nothing more about an earlier position of a
//! walking person (the process noise forgets it), so the default lag of `sitetwin fuse` is 2 s.
//!
//! A live server cannot call [`StepSmoother::finish`] when its cameras pause: they may resume, and
//! the held steps would then be final without the frames after the pause. [`StepSmoother::provisional`]
//! gives the held steps smoothed with what there is and keeps them, so a stream that ends still gets
//! every step smoothed (as `finish` would), and one that resumes revises them again once final.

use std::collections::VecDeque;

use crate::fusion::smoother::{Chains, FilterRecord};

use super::Step;

/// Holds steps until they can be smoothed; see the module docs.
#[derive(Debug)]
pub struct StepSmoother {
    lag: f64,
    chains: Chains,
    pending: VecDeque<Step>,
    newest: f64,
    /// Records or steps came in since the last [`StepSmoother::provisional`]: a pause that repeats
    /// (a server's idle flush every few hundred milliseconds) asks again, with nothing new to say.
    changed: bool,
}

impl StepSmoother {
    /// A smoother that releases a step once `lag` seconds (> 0) of later frames are recorded.
    pub fn new(lag: f64) -> StepSmoother {
        StepSmoother { lag, chains: Chains::new(), pending: VecDeque::new(), newest: f64::NEG_INFINITY, changed: false }
    }

    /// Takes the fusion's new records and the pipeline's new steps; returns the steps that are
    /// final now, smoothed, in order.
    pub fn push(&mut self, records: Vec<FilterRecord>, steps: Vec<Step>) -> Vec<Step> {
        self.take(records, steps);
        let Some(oldest) = self.pending.front().map(|s| s.t) else {
            self.chains.forget_before(self.newest - self.lag);
            return Vec::new();
        };
        if self.newest - oldest < 1.5 * self.lag {
            return Vec::new();
        }
        self.release(self.newest - self.lag)
    }

    /// End of input: every step held, smoothed with what there is.
    pub fn finish(&mut self, records: Vec<FilterRecord>, steps: Vec<Step>) -> Vec<Step> {
        self.take(records, steps);
        self.release(f64::INFINITY)
    }

    /// The steps held, smoothed with every record taken so far, without releasing them: the same
    /// states [`StepSmoother::finish`] would give them now. Empty when nothing came in since the
    /// last call.
    pub fn provisional(&mut self) -> Vec<Step> {
        if !std::mem::take(&mut self.changed) || self.pending.is_empty() {
            return Vec::new();
        }
        self.chains.smooth();
        self.pending.iter().cloned().map(|step| self.smoothed(step)).collect()
    }

    /// Steps held.
    pub fn held(&self) -> usize {
        self.pending.len()
    }

    fn take(&mut self, records: Vec<FilterRecord>, steps: Vec<Step>) {
        self.changed |= !records.is_empty() || !steps.is_empty();
        for r in records {
            self.newest = self.newest.max(r.filter.t);
            self.chains.push(r);
        }
        self.pending.extend(steps);
    }

    fn release(&mut self, until: f64) -> Vec<Step> {
        self.chains.smooth();
        let mut out = Vec::new();
        while self.pending.front().is_some_and(|s| s.t <= until) {
            let Some(step) = self.pending.pop_front() else { break };
            out.push(self.smoothed(step));
        }
        let keep_from = self.pending.front().map_or(until, |s| s.t);
        self.chains.forget_before(keep_from);
        out
    }

    /// `step` with its objects' states as of the last [`Chains::smooth`].
    fn smoothed(&self, mut step: Step) -> Step {
        for o in &mut step.objects {
            let Some(s) = self.chains.at(o.id, step.t) else { continue };
            let z = o.position.z;
            o.position = s.position();
            if o.predicted {
                // The pipeline put a coasting object on the terrain; the smoothed height is
                // no better informed than the filter's was.
                o.position.z = z;
            }
            o.covariance = s.position_covariance();
            o.velocity = s.velocity();
        }
        step
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Point3, Vector3};

    use super::*;
    use crate::fusion::filter::{CvFilter, Process};
    use crate::fusion::ObjectEstimate;

    fn estimate(id: u64, f: &CvFilter) -> ObjectEstimate {
        ObjectEstimate {
            id,
            class: "person".into(),
            position: f.position(),
            covariance: f.position_covariance(),
            velocity: f.velocity(),
            method: "raymarch",
            predicted: false,
            degraded: false,
            sources: Vec::new(),
        }
    }

    #[test]
    fn steps_come_out_in_order_after_the_lag_smoothed_and_all_at_the_end() {
        let process = Process { q_h: 0.3, q_v: 0.1, velocity_tau: f64::INFINITY };
        let r = Matrix3::from_diagonal(&Vector3::new(0.16, 0.01, 0.01));
        let mut smoother = StepSmoother::new(1.0);
        let mut f = CvFilter::new(0.0, &Point3::origin(), &r, 1.5);
        let (mut out, mut raw_err) = (Vec::new(), 0.0);
        for k in 0..200 {
            let t = k as f64 * 0.04;
            f = f.predicted_by(t, &process);
            f.update(&Point3::new(t + if k % 2 == 0 { 0.4 } else { -0.4 }, 0.0, 0.0), &r);
            raw_err += (f.position().x - t).abs();
            let record = FilterRecord { id: 3, filter: f.clone(), process };
            out.extend(smoother.push(vec![record], vec![Step { t, objects: vec![estimate(3, &f)] }]));
            assert!(out.last().is_none_or(|s| s.t <= t - 1.0), "released before its lag");
        }
        assert!(smoother.held() > 0 && out.len() > 100);
        out.extend(smoother.finish(Vec::new(), Vec::new()));
        assert_eq!(out.len(), 200);
        assert!(out.windows(2).all(|w| w[0].t < w[1].t));
        let smooth_err: f64 = out.iter().map(|s| (s.objects[0].position.x - s.t).abs()).sum();
        assert!(smooth_err < 0.6 * raw_err, "smoothed {smooth_err} against filtered {raw_err}");
        // An object with no records is passed through unchanged.
        let mut lone = StepSmoother::new(1.0);
        let e = estimate(9, &f);
        let got = lone.finish(Vec::new(), vec![Step { t: 1.0, objects: vec![e.clone()] }]);
        assert_eq!(got[0].objects[0], e);
    }

    #[test]
    fn provisional_steps_are_what_finish_gives_and_stay_held() {
        let process = Process { q_h: 0.3, q_v: 0.1, velocity_tau: f64::INFINITY };
        let r = Matrix3::from_diagonal(&Vector3::new(0.16, 0.01, 0.01));
        let (mut live, mut offline) = (StepSmoother::new(1.0), StepSmoother::new(1.0));
        let mut f = CvFilter::new(0.0, &Point3::origin(), &r, 1.5);
        let (mut released, mut offline_out) = (Vec::new(), Vec::new());
        let feed = |k: usize, f: &mut CvFilter, live: &mut StepSmoother, offline: &mut StepSmoother| {
            let t = k as f64 * 0.04;
            *f = f.predicted_by(t, &process);
            f.update(&Point3::new(t + if k % 2 == 0 { 0.4 } else { -0.4 }, 0.0, 0.0), &r);
            let record = FilterRecord { id: 3, filter: f.clone(), process };
            let step = Step { t, objects: vec![estimate(3, f)] };
            (live.push(vec![record.clone()], vec![step.clone()]), offline.push(vec![record], vec![step]))
        };
        for k in 0..60 {
            let (a, b) = feed(k, &mut f, &mut live, &mut offline);
            released.extend(a);
            offline_out.extend(b);
        }
        // A pause: the held steps smoothed as finish would, still held; asking again says nothing new.
        let held = live.held();
        let pause = live.provisional();
        assert!(held > 0 && pause.len() == held);
        assert!(live.provisional().is_empty(), "nothing new since the last call");
        assert_eq!(live.held(), held);
        let mut ended = StepSmoother::new(1.0);
        let mut g = CvFilter::new(0.0, &Point3::origin(), &r, 1.5);
        let mut all = Vec::new();
        for k in 0..60 {
            all.extend(feed(k, &mut g, &mut ended, &mut StepSmoother::new(1.0)).0);
        }
        all.extend(ended.finish(Vec::new(), Vec::new()));
        assert_eq!(all[all.len() - held..], pause[..], "a pause's steps are those the end of the input gives");
        // The frames resume: the held steps come out again, final, as if there had been no pause.
        for k in 60..200 {
            let (a, b) = feed(k, &mut f, &mut live, &mut offline);
            released.extend(a);
            offline_out.extend(b);
        }
        released.extend(live.finish(Vec::new(), Vec::new()));
        offline_out.extend(offline.finish(Vec::new(), Vec::new()));
        assert_eq!(released, offline_out);
        assert_ne!(pause.last(), released.iter().find(|s| Some(s.t) == pause.last().map(|p| p.t)), "the last held step was revised with later frames");
    }
}
