//! `sitetwin`: the construction-site digital twin server.
//!
//! This crate glues the libraries (`sitetwin-registration`, `sitetwin-tracking`) to the outside world:
//! the command line ([`cli`]), and (as it lands) configuration, storage, the HTTP API and background
//! jobs. The libraries know nothing of HTTP or databases; everything that does lives here.

pub mod cli;
