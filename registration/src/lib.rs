//! `sitetwin-registration`: point clouds and how they come to share one frame.
//!
//! The crate is split by role, in the manner of Open3D's `pipelines/registration` and small_gicp:
//! - [`cloud`]: the one point-cloud type every reader returns and every stage consumes;
//! - [`io`]: readers and writers for LAS/LAZ, PLY, PCD, E57 and XYZ text, format sniffing from the
//!   bytes, and a streaming scan that validates a file without holding it in memory;
//! - registration, one concept per module: [`geodesy`] (WGS84/ECEF/ENU/UTM, georeferencing),
//!   [`search`] (k-d trees), [`voxel`], [`normals`], [`features`] (FPFH), [`correspondence`]
//!   (matching and pre-checks), [`estimation`] (Umeyama, point-to-plane), [`robust_kernel`],
//!   [`ransac`], [`icp`], [`fine`] (the fine target: points or a plane map), [`metrics`], [`pose`] (pose error, prior, 4×4 text), and [`pipeline`] which
//!   composes them behind one `align()` call. Their errors are [`RegistrationError`].
//!
//! Coordinates are `f64` throughout: uploaded files may carry projected (UTM) or geocentric (ECEF)
//! coordinates, which `f32` cannot hold to the millimetre. The crate knows nothing of HTTP or
//! databases; the server glues it in.
#![deny(missing_docs)]

pub mod cloud;
pub mod correspondence;
pub mod error;
pub mod estimation;
pub mod features;
pub mod fine;
pub mod geodesy;
pub mod icp;
pub mod io;
pub mod metrics;
pub mod normals;
pub mod pipeline;
pub mod pose;
pub mod ransac;
pub mod residual_scale;
pub mod rng;
pub mod robust_kernel;
pub mod search;
pub mod voxel;

pub use cloud::{Bounds, PointCloud};
pub use error::RegistrationError;
pub use io::{CloudSummary, Format, IoError};
pub use pipeline::{align, Convergence, RegistrationResult, Settings, VoxelSize};
