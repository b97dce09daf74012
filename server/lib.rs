//! `sitetwin`: the construction-site digital twin server.
//!
//! This crate glues the libraries (`sitetwin-registration`, `sitetwin-tracking`) to the outside world:
//! the command line ([`cli`]), configuration ([`config`]), storage over SQLite or PostgreSQL
//! ([`storage`]), the HTTP API ([`api`]) and background work ([`jobs`]). The libraries know nothing of
//! HTTP or databases; everything that does lives here.

pub mod api;
pub mod app;
pub mod cli;
pub mod config;
pub mod files;
pub mod ids;
pub mod ingest;
pub mod jobs;
pub mod live;
pub mod map;
pub mod metrics;
pub mod objects;
pub mod storage;
pub mod synth;
pub mod timestamps;
pub mod twin;
pub mod video;
pub mod vision;
