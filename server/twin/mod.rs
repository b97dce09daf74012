//! The twin's live state, as the rest of the server sees it: what one fusion step of a site produced
//! ([`FusedStep`]), and the notices that a site's cameras or map changed ([`Changes`]).
//!
//! These types are the seam between the parts of the live path: the per-site pipeline produces
//! `FusedStep`s, the object store persists them and the live hub fans them out, each holding the same
//! `Arc` so a step is built once however many consumers it has. [`refine`] refines the stored
//! cameras' poses from the people they saw together. [`camera_setup`] turns a posted
//! camera entry into the calibrated camera the pipeline uses.

pub mod camera_setup;
pub mod refine;
mod changes;
mod step;

pub use changes::{Changes, Generation};
pub use step::{FusedPosition, FusedStep, PipelineOutput, SourceRef};
