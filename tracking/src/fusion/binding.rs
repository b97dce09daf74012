//! Which object a camera track belongs to, decided by evidence over several frames.
//!
//! One lucky frame must not tie a camera track to an object (two workers side by side in one frame),
//! and one bad frame must not untie it. Each camera track keeps an exponentially decaying tally of the
//! objects it was assigned to; it is *bound* to an object once that object's tally is high and clearly
//! ahead of every other, and re-bound when another object's tally overtakes it by the same margin.
//! A bound track makes its object cheaper in the next assignment (and other objects dearer), which
//! is what keeps the identities of people who meet and part.

/// Evidence of one camera track.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Binding {
    /// The object the track is bound to.
    pub object: Option<u64>,
    tally: Vec<(u64, f64)>,
}

/// Tally decay per assignment: an assignment 5 frames ago counts 0.33 of one now.
const DECAY: f64 = 0.8;
/// Tally needed to bind (≈ 4 consecutive assignments).
const BIND_AT: f64 = 2.9;
/// Lead over the runner-up needed to bind or re-bind.
const MARGIN: f64 = 1.5;

impl Binding {
    /// Records that the track was assigned to `object` in this frame; returns whether the binding
    /// changed.
    pub fn assigned(&mut self, object: u64) -> bool {
        for e in &mut self.tally {
            e.1 *= DECAY;
        }
        match self.tally.iter_mut().find(|e| e.0 == object) {
            Some(e) => e.1 += 1.0,
            None => self.tally.push((object, 1.0)),
        }
        self.tally.retain(|e| e.1 > 0.05);
        let (best, score) = self.tally.iter().copied().fold((object, f64::MIN), |a, e| if e.1 > a.1 { e } else { a });
        let runner_up = self.tally.iter().filter(|e| e.0 != best).map(|e| e.1).fold(0.0, f64::max);
        if Some(best) != self.object && score >= BIND_AT && score - runner_up >= MARGIN {
            self.object = Some(best);
            return true;
        }
        false
    }

    /// The object was merged into another or deleted: move or drop its evidence.
    pub fn rename(&mut self, from: u64, to: Option<u64>) {
        if self.object == Some(from) {
            self.object = to;
        }
        match to {
            Some(to) => {
                let moved: f64 = self.tally.iter().filter(|e| e.0 == from).map(|e| e.1).sum();
                self.tally.retain(|e| e.0 != from);
                match self.tally.iter_mut().find(|e| e.0 == to) {
                    Some(e) => e.1 += moved,
                    None if moved > 0.0 => self.tally.push((to, moved)),
                    None => {}
                }
            }
            None => self.tally.retain(|e| e.0 != from),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binds_after_several_frames_and_rebinds_only_when_evidence_turns() {
        let mut b = Binding::default();
        assert!(!b.assigned(1));
        assert!(!b.assigned(1));
        assert!(!b.assigned(1));
        assert!(b.assigned(1));
        assert_eq!(b.object, Some(1));
        // Two stray frames do not move it.
        b.assigned(2);
        b.assigned(2);
        assert_eq!(b.object, Some(1));
        for _ in 0..6 {
            b.assigned(2);
        }
        assert_eq!(b.object, Some(2));
        b.rename(2, Some(7));
        assert_eq!(b.object, Some(7));
        b.rename(7, None);
        assert_eq!(b.object, None);
    }
}
