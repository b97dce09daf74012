//! Local shape descriptors for global (feature-based) registration.
//!
//! Only FPFH for now ([`fpfh`]): one 33-bin histogram per point, computed as Open3D does.

pub mod fpfh;

pub use fpfh::{compute_fpfh, FpfhParams};

/// Number of bins of an FPFH descriptor: three angle features, eleven bins each.
pub const FPFH_BINS: usize = 33;

/// One FPFH descriptor.
pub type Fpfh = [f32; FPFH_BINS];
