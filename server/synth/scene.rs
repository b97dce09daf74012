//! The scene: terrain heightfield, one parry3d [`Compound`] of every static structure, and the
//! machines (each a compound in its own frame, posed per time). [`Scene::cast`] is the one ray cast
//! every sensor uses — UAV pixels, laser beams, CCTV visibility — so they all see the same world.

use parry3d::math::{Pose, Rotation, Vector};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::{Compound, SharedShape};

use super::layout::{BUILDING, CONTAINER, LAYDOWN, PARKED_EXCAVATOR, PIT_EXCAVATOR, ROAD, Rect};
use super::material::Material;
use super::parts::{self, Part};
use super::terrain::{ground_at, Ground, Terrain};

/// A ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray.
    pub t: f64,
    /// Site-frame hit point.
    pub point: [f64; 3],
    /// Unit surface normal, facing the ray's origin.
    pub normal: [f64; 3],
    /// Surface material.
    pub material: Material,
    /// Whether the hit is the terrain (not a structure or a machine).
    pub ground: bool,
}

/// How a machine moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MachineMotion {
    /// Parked.
    Parked,
    /// Driving east along a line at a constant speed (m/s), turning back at the ends of [x0, x1].
    Shuttle {
        /// West end.
        x0: f64,
        /// East end.
        x1: f64,
        /// Speed, m/s.
        speed: f64,
    },
    /// Slewing (yawing) sinusoidally about its position while creeping back and forth along x.
    Slew {
        /// Yaw amplitude, radians.
        amplitude: f64,
        /// Period, seconds.
        period: f64,
        /// Creep amplitude along its heading, metres.
        creep: f64,
    },
}

/// A piece of equipment.
pub struct Machine {
    /// Stable id (`truck0`, `excavator1` …).
    pub id: String,
    /// COCO class name or `equipment`.
    pub class: &'static str,
    /// Shape in the machine's frame (origin at the ground centre, x forward).
    pub shape: Compound,
    /// Material per compound part.
    pub materials: Vec<Material>,
    /// Local bounding box (min, max) for image boxes and footprints.
    pub local_bounds: ([f64; 3], [f64; 3]),
    /// Start position (x, y) and heading (radians from east).
    pub start: (f64, f64, f64),
    /// How it moves.
    pub motion: MachineMotion,
}

impl Machine {
    /// Ground position (x, y) and heading at time `t` (seconds).
    pub fn planar_pose(&self, t: f64) -> (f64, f64, f64) {
        let (x, y, yaw) = self.start;
        match self.motion {
            MachineMotion::Parked => (x, y, yaw),
            MachineMotion::Shuttle { x0, x1, speed } => {
                let len = x1 - x0;
                let s = (x - x0 + speed * t).rem_euclid(2.0 * len);
                if s <= len { (x0 + s, y, 0.0) } else { (x1 - (s - len), y, std::f64::consts::PI) }
            }
            MachineMotion::Slew { amplitude, period, creep } => {
                let ph = std::f64::consts::TAU * t / period;
                let a = yaw + amplitude * ph.sin();
                let c = creep * (0.5 * ph).sin();
                (x + c * yaw.cos(), y + c * yaw.sin(), a)
            }
        }
    }
}

/// The whole site.
pub struct Scene {
    /// The ground.
    pub terrain: Terrain,
    structures: Compound,
    materials: Vec<Material>,
    /// The machines.
    pub machines: Vec<Machine>,
    /// 2-D footprints (with a small margin) of everything a worker cannot walk through.
    pub obstacles: Vec<Rect>,
}

fn compound(parts: &[Part]) -> (Compound, Vec<Material>) {
    let shapes: Vec<(Pose, SharedShape)> = parts.iter().map(|p| (p.pose, p.shape.clone())).collect();
    (Compound::new(shapes), parts.iter().map(|p| p.material).collect())
}

fn local_bounds(parts: &[Part]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in parts {
        let bb = p.shape.compute_aabb(&p.pose);
        for i in 0..3 {
            lo[i] = lo[i].min(bb.mins[i] as f64);
            hi[i] = hi[i].max(bb.maxs[i] as f64);
        }
    }
    (lo, hi)
}

impl Scene {
    /// Builds the site.
    pub fn new() -> Self {
        let terrain = Terrain::new();
        let ground = |x: f64, y: f64| terrain.height(x, y).unwrap_or(0.0);
        let (bx, by) = BUILDING.centre();
        let mut statics = parts::building(ground(bx, by));
        statics.extend(parts::stacks(LAYDOWN, &ground));
        statics.extend(parts::container(CONTAINER.0, CONTAINER.1, ground(CONTAINER.0, CONTAINER.1)));
        let (structures, materials) = compound(&statics);
        let mut obstacles = vec![Rect::new(BUILDING.x0, BUILDING.y0 - 1.6, BUILDING.x1, BUILDING.y1).grown(0.6), LAYDOWN.grown(0.5)];
        obstacles.push(Rect::new(CONTAINER.0 - 3.0, CONTAINER.1 - 1.25, CONTAINER.0 + 3.0, CONTAINER.1 + 1.25).grown(0.6));
        let mk = |id: &str, class: &'static str, parts: Vec<Part>, start: (f64, f64, f64), motion| {
            let (shape, materials) = compound(&parts);
            Machine { id: id.to_string(), class, shape, materials, local_bounds: local_bounds(&parts), start, motion }
        };
        let machines = vec![
            mk(
                "excavator0",
                "equipment",
                parts::excavator(),
                (PIT_EXCAVATOR.0, PIT_EXCAVATOR.1, 0.0),
                MachineMotion::Slew { amplitude: 0.6, period: 40.0, creep: 1.5 },
            ),
            mk("excavator1", "equipment", parts::excavator(), (PARKED_EXCAVATOR.0, PARKED_EXCAVATOR.1, PARKED_EXCAVATOR.2.to_radians()), MachineMotion::Parked),
            mk("truck0", "truck", parts::truck(), (-40.0, 0.5 * (ROAD.y0 + ROAD.y1), 0.0), MachineMotion::Shuttle { x0: -60.0, x1: 60.0, speed: 1.5 }),
        ];
        // Machines' swept footprints are obstacles too (the excavator reaches 6 m).
        obstacles.push(Rect::new(PIT_EXCAVATOR.0 - 7.5, PIT_EXCAVATOR.1 - 7.5, PIT_EXCAVATOR.0 + 7.5, PIT_EXCAVATOR.1 + 7.5));
        obstacles.push(Rect::new(PARKED_EXCAVATOR.0 - 6.5, PARKED_EXCAVATOR.1 - 6.5, PARKED_EXCAVATOR.0 + 6.5, PARKED_EXCAVATOR.1 + 6.5));
        obstacles.push(ROAD.grown(1.0));
        Scene { terrain, structures, materials, machines, obstacles }
    }

    /// The site-frame pose of machine `m` at time `t`, standing on the terrain.
    pub fn machine_pose(&self, m: &Machine, t: f64) -> Pose {
        let (x, y, yaw) = m.planar_pose(t);
        let z = self.terrain.height(x, y).unwrap_or(0.0);
        Pose::from_parts(Vector::new(x as f32, y as f32, z as f32), Rotation::from_rotation_z(yaw as f32))
    }

    /// First hit along the ray from `origin` in unit direction `dir` within `max` metres, with the
    /// machines at time `t`.
    pub fn cast(&self, origin: [f64; 3], dir: [f64; 3], max: f64, t: f64) -> Option<Hit> {
        self.cast_inner(origin, dir, max, Some(t))
    }

    /// First hit against the terrain and the static structures only (no machines).
    pub fn cast_static(&self, origin: [f64; 3], dir: [f64; 3], max: f64) -> Option<Hit> {
        self.cast_inner(origin, dir, max, None)
    }

    fn cast_inner(&self, origin: [f64; 3], dir: [f64; 3], max: f64, machines_at: Option<f64>) -> Option<Hit> {
        let ray = Ray::new(Vector::new(origin[0] as f32, origin[1] as f32, origin[2] as f32), Vector::new(dir[0] as f32, dir[1] as f32, dir[2] as f32));
        let mut best: Option<(f32, Vector, Material, bool)> = None;
        let mut limit = max as f32;
        if let Some(h) = self.terrain.shape.cast_ray_and_get_normal(&self.terrain.pose, &ray, limit, true) {
            let p = ray.point_at(h.time_of_impact);
            let m = match ground_at(p.x as f64, p.y as f64) {
                Ground::Soil => Material::Soil,
                Ground::Clay => Material::Clay,
                Ground::Gravel => Material::Gravel,
            };
            limit = h.time_of_impact;
            best = Some((h.time_of_impact, h.normal, m, true));
        }
        if let Some(h) = self.structures.cast_ray_and_get_normal(&Pose::IDENTITY, &ray, limit, true) {
            limit = h.time_of_impact;
            let m = self.materials.get(h.subshape as usize).copied().unwrap_or(Material::Concrete);
            best = Some((h.time_of_impact, h.normal, m, false));
        }
        for mach in machines_at.iter().flat_map(|_| self.machines.iter()) {
            let pose = self.machine_pose(mach, machines_at.unwrap_or(0.0));
            if let Some(h) = mach.shape.cast_ray_and_get_normal(&pose, &ray, limit, true) {
                limit = h.time_of_impact;
                let m = mach.materials.get(h.subshape as usize).copied().unwrap_or(Material::MachineYellow);
                best = Some((h.time_of_impact, h.normal, m, false));
            }
        }
        let (toi, n, material, ground) = best?;
        let toi = toi as f64;
        let point = [origin[0] + dir[0] * toi, origin[1] + dir[1] * toi, origin[2] + dir[2] * toi];
        let mut normal = [n.x as f64, n.y as f64, n.z as f64];
        if normal[0] * dir[0] + normal[1] * dir[1] + normal[2] * dir[2] > 0.0 {
            normal = [-normal[0], -normal[1], -normal[2]];
        }
        Some(Hit { t: toi, point, normal, material, ground })
    }

    /// Whether the segment from `a` to `b` is free of the scene (ignoring the last `slack` metres,
    /// so a target point on a surface does not block itself).
    pub fn clear(&self, a: [f64; 3], b: [f64; 3], t: f64, slack: f64) -> bool {
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if len <= slack {
            return true;
        }
        let dir = [d[0] / len, d[1] / len, d[2] / len];
        self.cast(a, dir, len - slack, t).is_none()
    }

    /// [`Scene::clear`] against the terrain and static structures only.
    pub fn clear_static(&self, a: [f64; 3], b: [f64; 3], slack: f64) -> bool {
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if len <= slack {
            return true;
        }
        self.cast_static(a, [d[0] / len, d[1] / len, d[2] / len], len - slack).is_none()
    }

    /// Whether a walking worker may stand at (x, y): on the site and outside every obstacle.
    pub fn walkable(&self, x: f64, y: f64) -> bool {
        self.terrain.extent().grown(-2.0).contains(x, y) && !self.obstacles.iter().any(|o| o.contains(x, y))
    }
}

impl Default for Scene {
    fn default() -> Self {
        Self::new()
    }
}
