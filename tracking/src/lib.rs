//! `sitetwin-tracking`: from camera detections to tracks (being written).
#![deny(missing_docs)]
