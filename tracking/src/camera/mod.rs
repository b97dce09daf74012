//! Cameras: the pinhole model with OpenCV distortion and the `cameras.json` file.
//!
//! - [`distortion`]: `[k1, k2, p1, p2, k3]`, its Jacobian, iterative undistortion, and the radius
//!   beyond which the polynomial folds back (projection refuses points there rather than putting a
//!   point from behind the lens's field of view into the image);
//! - [`model`]: [`Intrinsics`], [`Extrinsics`] (`x_cam = R · X_site + t`), [`Camera`] with
//!   project / undistort / pixel → site-frame ray; pixel origin at the top-left pixel's centre;
//! - [`file`]: the serde types of `cameras.json` with validation.

pub mod distortion;
pub mod file;
pub mod model;

pub use distortion::Distortion;
pub use file::{CameraRecord, CamerasFile, Correspondence, VideoSettings};
pub use model::{Camera, Extrinsics, Intrinsics};
