//! Where things are on the synthetic site: one place for the numbers the scene, the movers and the
//! cameras must agree on. Site frame (ENU), metres; the site spans 150 m east × 200 m north.

/// An axis-aligned rectangle in x, y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// West edge.
    pub x0: f64,
    /// South edge.
    pub y0: f64,
    /// East edge.
    pub x1: f64,
    /// North edge.
    pub y1: f64,
}

impl Rect {
    /// A rectangle from its edges.
    pub const fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Rect { x0, y0, x1, y1 }
    }
    /// Whether (x, y) is inside.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }
    /// Distance from (x, y) to the rectangle (0 inside).
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        let dx = (self.x0 - x).max(0.0).max(x - self.x1);
        let dy = (self.y0 - y).max(0.0).max(y - self.y1);
        dx.hypot(dy)
    }
    /// Grown by `m` on every side.
    pub fn grown(&self, m: f64) -> Rect {
        Rect::new(self.x0 - m, self.y0 - m, self.x1 + m, self.y1 + m)
    }
    /// Area, m².
    pub fn area(&self) -> f64 {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }
    /// Centre.
    pub fn centre(&self) -> (f64, f64) {
        (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))
    }
}

/// The whole site.
pub const SITE: Rect = Rect::new(-75.0, -100.0, 75.0, 100.0);
/// The building's footprint (outer faces of the perimeter walls).
pub const BUILDING: Rect = Rect::new(-43.0, 13.0, -7.0, 37.0);
/// The flat pad the building stands on (footprint + 6 m).
pub const PAD_MARGIN: f64 = 6.0;
/// The excavation pit's floor.
pub const PIT_FLOOR: Rect = Rect::new(20.0, -50.0, 50.0, -30.0);
/// Depth of the pit floor below the surrounding ground, metres.
pub const PIT_DEPTH: f64 = 4.0;
/// The ramp out of the pit: a strip rising east from the floor's east edge to the surface.
pub const RAMP: Rect = Rect::new(50.0, -45.0, 70.0, -40.0);
/// The haul road along the north of the site.
pub const ROAD: Rect = Rect::new(-75.0, 72.0, 75.0, 78.0);
/// Storey height of the building, metres.
pub const STOREY: f64 = 3.5;
/// Material laydown area east of the building.
pub const LAYDOWN: Rect = Rect::new(3.0, 16.0, 15.0, 32.0);
/// Parked excavator position and heading (degrees from east).
pub const PARKED_EXCAVATOR: (f64, f64, f64) = (-58.0, -35.0, 30.0);
/// Site office container centre.
pub const CONTAINER: (f64, f64) = (-60.0, 58.0);
/// Where the working excavator in the pit stands.
pub const PIT_EXCAVATOR: (f64, f64) = (28.0, -35.5);

/// Spoil mounds: (x, y, height, sigma).
pub const MOUNDS: [(f64, f64, f64, f64); 3] = [(58.0, 45.0, 3.0, 6.0), (-52.0, -70.0, 2.5, 5.0), (12.0, -82.0, 2.0, 4.0)];

/// Areas where workers walk (they avoid obstacles inside them).
pub const WORK_ZONES: [Rect; 4] = [
    Rect::new(-45.0, -20.0, 10.0, 7.0),  // yard south of the building
    Rect::new(24.0, -48.0, 48.0, -39.0), // pit floor, south of the excavator
    Rect::new(-4.0, 4.0, 18.0, 40.0),    // around the laydown area
    Rect::new(14.0, -26.0, 68.0, -12.0), // north rim of the pit
];
