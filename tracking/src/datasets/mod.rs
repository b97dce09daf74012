//! Public datasets turned into our interchange formats (DESIGN.md), so the whole pipeline —
//! `calibrate`, `fuse`, `eval-3d` — runs on real data with no dataset-specific code of its own.
//!
//! - [`wildtrack`]: WILDTRACK (Chavdarova et al. 2018), 7 calibrated HD cameras of one square with
//!   per-view boxes, ground positions and global person ids.

pub mod wildtrack;
