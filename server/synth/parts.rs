//! Scene parts: a shape, its pose and its material, and the builders of the building, the
//! scaffolding, the equipment and the material stacks as lists of parts. Everything is built from
//! cuboids and cylinders, which parry ray-casts exactly.

use parry3d::math::{Pose, Rotation, Vector};
use parry3d::shape::SharedShape;

use super::layout::{Rect, BUILDING, STOREY};
use super::material::Material;

/// One solid of the scene.
#[derive(Clone)]
pub struct Part {
    /// Pose of the shape (in its parent's frame).
    pub pose: Pose,
    /// The shape.
    pub shape: SharedShape,
    /// What it is made of.
    pub material: Material,
}

/// An axis-aligned box from its min and max corners.
pub fn aabox(min: [f64; 3], max: [f64; 3], material: Material) -> Part {
    let h = |i: usize| ((max[i] - min[i]) * 0.5).max(1e-3) as f32;
    let c = |i: usize| ((max[i] + min[i]) * 0.5) as f32;
    Part { pose: Pose::from_translation(Vector::new(c(0), c(1), c(2))), shape: SharedShape::cuboid(h(0), h(1), h(2)), material }
}

/// A box of half extents `half` centred at `centre`, yawed by `yaw` radians about z.
pub fn yawed_box(centre: [f64; 3], half: [f64; 3], yaw: f64, material: Material) -> Part {
    Part {
        pose: Pose::from_parts(Vector::new(centre[0] as f32, centre[1] as f32, centre[2] as f32), Rotation::from_rotation_z(yaw as f32)),
        shape: SharedShape::cuboid(half[0] as f32, half[1] as f32, half[2] as f32),
        material,
    }
}

/// A wheel: a cylinder whose axis is the vehicle's lateral y (parry cylinders are along local y).
fn wheel(centre: [f64; 3], radius: f64, half_width: f64, material: Material) -> Part {
    Part {
        pose: Pose::from_translation(Vector::new(centre[0] as f32, centre[1] as f32, centre[2] as f32)),
        shape: SharedShape::cylinder(half_width as f32, radius as f32),
        material,
    }
}

/// A wall along x (`along_x`) or y at a fixed other coordinate, from `a0` to `a1`, bottom `z0` to
/// top `z1`, `thick` metres thick towards the inside, with rectangular openings
/// `(a_start, a_end, z_bottom, z_top)`.
pub fn wall(along_x: bool, fixed: f64, inward: f64, a0: f64, a1: f64, z0: f64, z1: f64, openings: &[(f64, f64, f64, f64)], material: Material) -> Vec<Part> {
    let mut parts = Vec::new();
    let f0 = fixed.min(fixed + inward);
    let f1 = fixed.max(fixed + inward);
    let mk = |a0: f64, a1: f64, z0: f64, z1: f64| {
        if along_x { aabox([a0, f0, z0], [a1, f1, z1], material) } else { aabox([f0, a0, z0], [f1, a1, z1], material) }
    };
    let mut cursor = a0;
    let mut ops: Vec<_> = openings.iter().copied().filter(|o| o.0 >= a0 && o.1 <= a1).collect();
    ops.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (s, e, zb, zt) in ops {
        if s > cursor {
            parts.push(mk(cursor, s, z0, z1));
        }
        if zb > z0 {
            parts.push(mk(s, e, z0, zb));
        }
        if zt < z1 {
            parts.push(mk(s, e, zt, z1));
        }
        cursor = e;
    }
    if cursor < a1 {
        parts.push(mk(cursor, a1, z0, z1));
    }
    parts
}

/// Openings every 6 m along a wall from `a0`: windows 2 m wide from 1.0 to 2.4 m above `z0`, and a
/// door 2.5 m wide, 2.5 m high at `door` when given.
fn openings(a0: f64, a1: f64, z0: f64, door: Option<f64>) -> Vec<(f64, f64, f64, f64)> {
    let mut v = Vec::new();
    let mut a = a0 + 2.0;
    while a + 2.0 <= a1 - 1.0 {
        match door {
            Some(d) if (a + 1.0 - d).abs() <= 3.0 => v.push((d - 1.25, d + 1.25, z0, z0 + 2.5)),
            _ => v.push((a, a + 2.0, z0 + 1.0, z0 + 2.4)),
        }
        a += 6.0;
    }
    v.dedup();
    v
}

/// The building under construction on a pad at height `base`: three slabs, columns on a 6 m grid
/// up to the third level, perimeter walls with windows on the ground floor, north and west walls
/// on the first floor, a partial roof slab.
pub fn building(base: f64) -> Vec<Part> {
    let b = BUILDING;
    let t = 0.3; // slab thickness
    let mut p = Vec::new();
    for k in 0..3 {
        let z = base + k as f64 * STOREY;
        p.push(aabox([b.x0, b.y0, z - t], [b.x1, b.y1, z], Material::Concrete));
    }
    // Partial slab on level 3 (west half): under construction.
    let z3 = base + 3.0 * STOREY;
    p.push(aabox([b.x0, b.y0, z3 - t], [0.5 * (b.x0 + b.x1), b.y1, z3], Material::Concrete));
    // Columns.
    for k in 0..3 {
        let z0 = base + k as f64 * STOREY;
        let z1 = z0 + STOREY - t;
        let mut x = b.x0 + 0.25;
        while x <= b.x1 {
            let mut y = b.y0 + 0.25;
            while y <= b.y1 {
                p.push(aabox([x - 0.25, y - 0.25, z0], [x + 0.25, y + 0.25, z1], Material::Concrete));
                y += 6.0;
            }
            x += 6.0;
        }
    }
    let wt = 0.25;
    let g0 = base;
    let g1 = base + STOREY - t;
    let door = Some(-25.0);
    // Ground floor: all four walls.
    p.extend(wall(true, b.y0, wt, b.x0, b.x1, g0, g1, &openings(b.x0, b.x1, g0, door), Material::Masonry));
    p.extend(wall(true, b.y1, -wt, b.x0, b.x1, g0, g1, &openings(b.x0, b.x1, g0, None), Material::Masonry));
    p.extend(wall(false, b.x0, wt, b.y0 + wt, b.y1 - wt, g0, g1, &openings(b.y0, b.y1, g0, None), Material::Masonry));
    p.extend(wall(false, b.x1, -wt, b.y0 + wt, b.y1 - wt, g0, g1, &openings(b.y0, b.y1, g0, Some(25.0)), Material::Masonry));
    // First floor: north and west.
    let f0 = base + STOREY;
    let f1 = f0 + STOREY - t;
    p.extend(wall(true, b.y1, -wt, b.x0, b.x1, f0, f1, &openings(b.x0, b.x1, f0, None), Material::Concrete));
    p.extend(wall(false, b.x0, wt, b.y0 + wt, b.y1 - wt, f0, f1, &openings(b.y0, b.y1, f0, None), Material::Concrete));
    p.extend(scaffold(base));
    p
}

/// Scaffolding along the south face: standards every 2 m on two lines, ledgers and boarded lifts
/// every 2 m up to 10 m.
fn scaffold(base: f64) -> Vec<Part> {
    let b = BUILDING;
    let r = 0.024; // tube half-width (48 mm tube)
    let lines = [b.y0 - 1.3, b.y0 - 0.3];
    let top = base + 10.5;
    let mut p = Vec::new();
    let mut x = b.x0;
    while x <= b.x1 + 1e-9 {
        for y in lines {
            p.push(aabox([x - r, y - r, base], [x + r, y + r, top], Material::Scaffold));
        }
        x += 2.0;
    }
    let mut z = base + 2.0;
    while z < top {
        for y in lines {
            p.push(aabox([b.x0, y - r, z - r], [b.x1, y + r, z + r], Material::Scaffold));
        }
        p.push(aabox([b.x0, lines[0] + 0.05, z + r], [b.x1, lines[1] - 0.05, z + r + 0.04], Material::Timber));
        z += 2.0;
    }
    p
}

/// Material stacks in `area` on ground at height `ground(x, y)`: pallets of blocks, rebar bundles
/// and formwork panels.
pub fn stacks(area: Rect, ground: &dyn Fn(f64, f64) -> f64) -> Vec<Part> {
    let mut p = Vec::new();
    // Pallet stacks along the west side.
    for k in 0..4 {
        let (x, y) = (area.x0 + 1.0, area.y0 + 1.5 + 3.5 * k as f64);
        let z = ground(x, y);
        p.push(aabox([x - 0.6, y - 0.5, z], [x + 0.6, y + 0.5, z + 0.15], Material::Timber));
        p.push(aabox([x - 0.6, y - 0.5, z + 0.15], [x + 0.6, y + 0.5, z + 1.2 + 0.2 * k as f64], Material::Masonry));
    }
    // Rebar bundles on timber sleepers.
    for k in 0..3 {
        let (x, y) = (area.x0 + 6.5, area.y0 + 2.0 + 1.5 * k as f64);
        let z = ground(x, y);
        p.push(aabox([x - 3.0, y - 0.3, z + 0.1], [x + 3.0, y + 0.3, z + 0.5], Material::Rebar));
    }
    // Formwork panel stack.
    let (x, y) = (area.x0 + 7.0, area.y1 - 4.0);
    let z = ground(x, y);
    p.push(aabox([x - 1.5, y - 1.2, z], [x + 1.5, y + 1.2, z + 1.6], Material::Timber));
    p
}

/// An excavator in its local frame (origin at ground centre, x forward): tracks, upper house, cab,
/// boom and arm reaching forward, bucket on the ground.
pub fn excavator() -> Vec<Part> {
    let mut p = vec![
        aabox([-2.3, -1.6, 0.0], [2.3, -0.8, 0.9], Material::Rubber),
        aabox([-2.3, 0.8, 0.0], [2.3, 1.6, 0.9], Material::Rubber),
        aabox([-1.0, -0.8, 0.3], [1.0, 0.8, 0.9], Material::MachineYellow),
        aabox([-2.0, -1.4, 0.9], [1.4, 1.4, 2.1], Material::MachineYellow),
        aabox([0.2, 0.3, 2.1], [1.4, 1.4, 3.1], Material::MachineYellow),
    ];
    // Boom rising forward, arm coming down to the bucket.
    let boom = Part {
        pose: Pose::from_parts(Vector::new(2.6, -0.4, 2.7), Rotation::from_rotation_y(-0.45)),
        shape: SharedShape::cuboid(1.6, 0.25, 0.3),
        material: Material::MachineYellow,
    };
    let arm = Part {
        pose: Pose::from_parts(Vector::new(4.6, -0.4, 2.0), Rotation::from_rotation_y(1.1)),
        shape: SharedShape::cuboid(1.3, 0.2, 0.2),
        material: Material::MachineYellow,
    };
    p.push(boom);
    p.push(arm);
    p.push(aabox([4.6, -1.0, 0.0], [5.6, 0.2, 0.8], Material::MachineYellow));
    p
}

/// A dump truck in its local frame (origin at ground centre, x forward): cab, chassis, bed, wheels.
/// The chassis stands 0.9 m off the ground, so there is real space under it.
pub fn truck() -> Vec<Part> {
    let mut p = vec![
        aabox([2.0, -1.2, 0.9], [3.8, 1.2, 3.2], Material::TruckWhite),
        aabox([-3.8, -1.1, 0.9], [3.8, 1.1, 1.3], Material::Rubber),
        aabox([-3.8, -1.25, 1.3], [1.8, 1.25, 2.9], Material::TruckWhite),
    ];
    for x in [-2.6, -1.2, 2.8] {
        for y in [-1.05, 1.05] {
            p.push(wheel([x, y, 0.55], 0.55, 0.2, Material::Rubber));
        }
    }
    p
}

/// The site office container (6 × 2.5 × 2.6 m) centred at (x, y) on ground `z`.
pub fn container(x: f64, y: f64, z: f64) -> Vec<Part> {
    vec![aabox([x - 3.0, y - 1.25, z], [x + 3.0, y + 1.25, z + 2.6], Material::Container)]
}
