//! `sitetwin-registration`: point clouds and how they come to share one frame.
//!
//! The crate is split by role, in the manner of Open3D's `pipelines/registration` and small_gicp:
//! - [`cloud`]: the one point-cloud type every reader returns and every stage consumes;
//! - [`io`]: readers and writers for LAS/LAZ, PLY, PCD, E57 and XYZ text, format sniffing from the
//!   bytes, and a streaming scan that validates a file without holding it in memory.
//!
//! Coordinates are `f64` throughout: uploaded files may carry projected (UTM) or geocentric (ECEF)
//! coordinates, which `f32` cannot hold to the millimetre. The crate knows nothing of HTTP or
//! databases; the server glues it in.
#![deny(missing_docs)]

pub mod cloud;
pub mod io;

pub use cloud::{Bounds, PointCloud};
