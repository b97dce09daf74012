//! Surface materials: the colour the UAV camera sees and the reflectivity the laser returns.

use super::rng::hash01;

/// What a surface is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// Topsoil.
    Soil,
    /// Excavated clay.
    Clay,
    /// Gravel.
    Gravel,
    /// Cast concrete (slabs, columns, walls).
    Concrete,
    /// Blockwork infill walls.
    Masonry,
    /// Galvanised scaffold tube.
    Scaffold,
    /// Timber boards and pallets.
    Timber,
    /// Construction-machine yellow paint.
    MachineYellow,
    /// Truck white paint.
    TruckWhite,
    /// Tyres, tracks, rubber.
    Rubber,
    /// Steel rebar bundles.
    Rebar,
    /// Site office container.
    Container,
}

impl Material {
    /// Base colour, 0–1 per channel.
    pub fn base_rgb(self) -> [f64; 3] {
        match self {
            Material::Soil => [0.45, 0.36, 0.25],
            Material::Clay => [0.60, 0.45, 0.30],
            Material::Gravel => [0.55, 0.54, 0.50],
            Material::Concrete => [0.70, 0.70, 0.68],
            Material::Masonry => [0.62, 0.58, 0.55],
            Material::Scaffold => [0.75, 0.76, 0.78],
            Material::Timber => [0.72, 0.58, 0.38],
            Material::MachineYellow => [0.93, 0.72, 0.10],
            Material::TruckWhite => [0.90, 0.90, 0.92],
            Material::Rubber => [0.12, 0.12, 0.12],
            Material::Rebar => [0.45, 0.30, 0.22],
            Material::Container => [0.20, 0.40, 0.65],
        }
    }

    /// Laser reflectivity at the scanner's wavelength, 0–1.
    pub fn reflectivity(self) -> f64 {
        match self {
            Material::Soil => 0.30,
            Material::Clay => 0.40,
            Material::Gravel => 0.45,
            Material::Concrete => 0.60,
            Material::Masonry => 0.50,
            Material::Scaffold => 0.80,
            Material::Timber => 0.55,
            Material::MachineYellow => 0.70,
            Material::TruckWhite => 0.85,
            Material::Rubber => 0.05,
            Material::Rebar => 0.25,
            Material::Container => 0.50,
        }
    }

    /// The colour seen at a point: base colour with a stable texture and Lambert shading from a high
    /// sun, as 16-bit LAS values (8-bit values × 257).
    pub fn shade(self, p: [f64; 3], normal: [f64; 3]) -> [u16; 3] {
        let sun = [0.3, -0.4, 0.866];
        let lambert = (normal[0] * sun[0] + normal[1] * sun[1] + normal[2] * sun[2]).abs();
        let tex = 0.85 + 0.3 * hash01(p[0], p[1], p[2]);
        let k = (0.45 + 0.55 * lambert) * tex;
        let b = self.base_rgb();
        let c = |v: f64| ((v * k).clamp(0.0, 1.0) * 255.0).round() as u16 * 257;
        [c(b[0]), c(b[1]), c(b[2])]
    }
}
