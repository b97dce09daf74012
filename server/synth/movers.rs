//! Workers: plausible paths across the uneven ground, as piecewise-linear walks with pauses. Four
//! behaviours by index: standing still, climbing the ramp in or out of the pit, walking in pairs
//! (the second 0.7 m to the side of the first), and wandering between random waypoints of a work
//! zone. Segments are checked against the obstacles' footprints so nobody walks through a wall, a
//! stack or a machine's swept area. Heights come from the terrain: the foot point is on the
//! ray-cast surface.

use rand::Rng;
use rand::rngs::StdRng;

use super::layout::{RAMP, WORK_ZONES};
use super::rng::{stream, uniform};
use super::scene::Scene;

/// One leg of a path: from `a` at `t0` to `b` at `t1` (a pause when `a == b`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    t0: f64,
    t1: f64,
    a: (f64, f64),
    b: (f64, f64),
}

/// Behaviour of a worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Behaviour {
    /// Stands in one place.
    Standing,
    /// Walks up or down the ramp.
    Ramp,
    /// Leads a pair.
    PairLeader,
    /// Walks 0.7 m to the left of the previous worker.
    PairFollower,
    /// Wanders between waypoints.
    Wander,
}

impl Behaviour {
    /// Lower-case name for the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Behaviour::Standing => "standing",
            Behaviour::Ramp => "ramp",
            Behaviour::PairLeader => "pair_leader",
            Behaviour::PairFollower => "pair_follower",
            Behaviour::Wander => "wander",
        }
    }
}

/// A worker and their path.
#[derive(Debug, Clone)]
pub struct Worker {
    /// `w0`, `w1` …
    pub id: String,
    /// Body height, metres.
    pub height: f64,
    /// What they do.
    pub behaviour: Behaviour,
    legs: Vec<Leg>,
    /// Lateral offset from the legs' line (pair followers), metres to the left.
    offset: f64,
    heading0: f64,
}

/// Position state at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Foot point on the ground, site frame.
    pub foot: [f64; 3],
    /// Heading, radians from east.
    pub heading: f64,
    /// Horizontal speed, m/s.
    pub speed: f64,
    /// Ground velocity.
    pub velocity: [f64; 3],
}

impl Worker {
    fn planar(&self, t: f64) -> ((f64, f64), f64, f64) {
        let leg = self.legs.iter().find(|l| t <= l.t1).or(self.legs.last());
        let Some(l) = leg else { return ((0.0, 0.0), self.heading0, 0.0) };
        let (dx, dy) = (l.b.0 - l.a.0, l.b.1 - l.a.1);
        let len = dx.hypot(dy);
        let f = if l.t1 > l.t0 { ((t - l.t0) / (l.t1 - l.t0)).clamp(0.0, 1.0) } else { 1.0 };
        let p = (l.a.0 + f * dx, l.a.1 + f * dy);
        if len < 1e-9 {
            // Pause: face the direction of the previous moving leg.
            let h = self.legs.iter().rev().find(|m| m.t1 <= l.t0 + 1e-9 && (m.b.0 - m.a.0).hypot(m.b.1 - m.a.1) > 1e-9).map(|m| (m.b.1 - m.a.1).atan2(m.b.0 - m.a.0)).unwrap_or(self.heading0);
            return (p, h, 0.0);
        }
        (p, dy.atan2(dx), len / (l.t1 - l.t0))
    }

    /// The worker's state at time `t` on the terrain of `scene`.
    pub fn state(&self, scene: &Scene, t: f64) -> State {
        let ((x, y), heading, speed) = self.planar(t);
        let (x, y) = (x - self.offset * heading.sin(), y + self.offset * heading.cos());
        let z = scene.terrain.height(x, y).unwrap_or(0.0);
        let dt = 0.05;
        let ((x2, y2), h2, _) = self.planar(t + dt);
        let (x2, y2) = (x2 - self.offset * h2.sin(), y2 + self.offset * h2.cos());
        let z2 = scene.terrain.height(x2, y2).unwrap_or(z);
        State { foot: [x, y, z], heading, speed, velocity: [(x2 - x) / dt, (y2 - y) / dt, (z2 - z) / dt] }
    }
}

fn segment_walkable(scene: &Scene, a: (f64, f64), b: (f64, f64)) -> bool {
    let n = ((b.0 - a.0).hypot(b.1 - a.1) / 0.4).ceil().max(1.0) as usize;
    (0..=n).all(|k| {
        let f = k as f64 / n as f64;
        scene.walkable(a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
    })
}

fn random_point(scene: &Scene, rng: &mut StdRng, zone: usize) -> (f64, f64) {
    let z = WORK_ZONES[zone % WORK_ZONES.len()];
    for _ in 0..200 {
        let p = (uniform(rng, z.x0, z.x1), uniform(rng, z.y0, z.y1));
        if scene.walkable(p.0, p.1) {
            return p;
        }
    }
    z.centre()
}

fn wander(scene: &Scene, rng: &mut StdRng, zone: usize, seconds: f64, speed: f64) -> Vec<Leg> {
    let mut legs = Vec::new();
    let mut p = random_point(scene, rng, zone);
    let mut t = 0.0;
    while t < seconds + 1.0 {
        if rng.random::<f64>() < 0.4 {
            let d = uniform(rng, 1.0, 4.0);
            legs.push(Leg { t0: t, t1: t + d, a: p, b: p });
            t += d;
        }
        let mut q = p;
        for _ in 0..50 {
            let c = random_point(scene, rng, zone);
            if segment_walkable(scene, p, c) && (c.0 - p.0).hypot(c.1 - p.1) > 3.0 {
                q = c;
                break;
            }
        }
        let d = (q.0 - p.0).hypot(q.1 - p.1) / speed;
        if d < 1e-6 {
            legs.push(Leg { t0: t, t1: t + 1.0, a: p, b: p });
            t += 1.0;
            continue;
        }
        legs.push(Leg { t0: t, t1: t + d, a: p, b: q });
        t += d;
        p = q;
    }
    legs
}

fn ramp_walk(rng: &mut StdRng, seconds: f64, speed: f64) -> Vec<Leg> {
    let y = 0.5 * (RAMP.y0 + RAMP.y1) + uniform(rng, -1.2, 1.2);
    let bottom = (RAMP.x0 - uniform(rng, 3.0, 8.0), y);
    let top = (RAMP.x1 + 1.5, y);
    let (mut p, mut q) = if rng.random::<bool>() { (bottom, top) } else { (top, bottom) };
    // Start part-way along so the climb is under way at t = 0.
    let f = uniform(rng, 0.0, 0.5);
    p = (p.0 + f * (q.0 - p.0), p.1);
    let mut legs = Vec::new();
    let mut t = 0.0;
    while t < seconds + 1.0 {
        let d = (q.0 - p.0).abs() / speed;
        legs.push(Leg { t0: t, t1: t + d, a: p, b: q });
        t += d;
        let pause = uniform(rng, 1.0, 3.0);
        legs.push(Leg { t0: t, t1: t + pause, a: q, b: q });
        t += pause;
        let far = if (q.0 - top.0).abs() < 1e-9 { bottom } else { top };
        p = q;
        q = far;
    }
    legs
}

/// Builds `count` workers for a scenario of `seconds`.
pub fn workers(scene: &Scene, count: usize, seconds: f64, seed: u64) -> Vec<Worker> {
    let mut out: Vec<Worker> = Vec::new();
    for i in 0..count {
        let mut rng = stream(seed, 4, i as u64);
        let height = uniform(&mut rng, 1.60, 1.90);
        let speed = uniform(&mut rng, 0.9, 1.4);
        let heading0 = uniform(&mut rng, -std::f64::consts::PI, std::f64::consts::PI);
        let mut behaviour = match i % 6 {
            0 => Behaviour::Standing,
            1 => Behaviour::Ramp,
            2 => Behaviour::PairLeader,
            3 => Behaviour::PairFollower,
            _ => Behaviour::Wander,
        };
        if behaviour == Behaviour::PairLeader && i + 1 >= count {
            behaviour = Behaviour::Wander;
        }
        let zone = (i / 2) % WORK_ZONES.len();
        let (legs, offset) = match behaviour {
            Behaviour::Standing => {
                let p = random_point(scene, &mut rng, zone);
                (vec![Leg { t0: 0.0, t1: seconds + 1.0, a: p, b: p }], 0.0)
            }
            Behaviour::Ramp => (ramp_walk(&mut rng, seconds, speed), 0.0),
            Behaviour::PairFollower => match out.last() {
                Some(lead) => (lead.legs.clone(), 0.7),
                None => (wander(scene, &mut rng, zone, seconds, speed), 0.0),
            },
            Behaviour::PairLeader | Behaviour::Wander => (wander(scene, &mut rng, if behaviour == Behaviour::PairLeader { 0 } else { zone }, seconds, speed), 0.0),
        };
        out.push(Worker { id: format!("w{i}"), height, behaviour, legs, offset, heading0 });
    }
    out
}
