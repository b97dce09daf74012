//! `synth`: a synthetic construction site with ground truth, for demos, tests and benchmarks.
//!
//! One call, [`generate`], writes a scenario directory that exercises every stage at a chosen scale:
//! a UAV photogrammetry cloud in a random SfM frame with its images' GPS fixes (and a UTM copy),
//! TLS stations georeferenced with GPS-level error, the true fused map, CCTV cameras with noisy
//! calibration clicks, workers and machines moving over uneven ground, and what a detector would
//! report for each camera frame — with the exact truth for all of it. `manifest.json` lists and
//! describes every file.
//!
//! # Decisions
//! - One world, one ray cast: the scene is parry3d shapes (a heightfield terrain, a compound of
//!   every static structure, one compound per machine) and every sensor — UAV pixels, laser beams,
//!   camera visibility, correspondence clicks — samples it through [`scene::Scene::cast`]. So an
//!   occlusion shadow in the TLS cloud, a hole under the truck in the UAV cloud and a worker hidden
//!   by a wall in a camera all come from the same geometry.
//! - Determinism: every random decision draws from a stream named by (seed, purpose, index)
//!   ([`rng::stream`]); parallel work is split into fixed chunks concatenated in order
//!   ([`sampling::chunks`]). Same seed → same bytes, whatever the thread count.
//! - The default noise levels are a contract ([`NoiseConfig`]); the manifest records them.
//! - Units and frames follow DESIGN.md: site frame ENU at [`frames::ORIGIN`], metres, ellipsoidal
//!   heights; georeferenced files in WGS 84 / UTM 52N (WKT in the LAS header).

pub mod body;
pub mod cctv;
pub mod config;
pub mod detect;
pub mod error;
pub mod frames;
pub mod layout;
pub mod material;
pub mod movers;
pub mod output;
pub mod parts;
pub mod progress;
pub mod rng;
pub mod sampling;
pub mod scenario;
pub mod scene;
pub mod stats;
pub mod terrain;
pub mod tls;
pub mod truth;
pub mod uav;

pub use config::{NoiseConfig, Scale, SynthConfig};
pub use error::SynthError;
pub use scenario::{generate, Report};
