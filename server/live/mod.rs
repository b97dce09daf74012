//! Live fan-out of fused steps to websocket clients.
//!
//! - [`hub`]: [`LiveHub`], one newest-value channel per site; the pipeline publishes into it and
//!   never waits for a client;
//! - [`filter`]: a client's class / area filter;
//! - [`session`]: one client connection: a snapshot, then each newer step it can take, with the
//!   number it skipped, keep-alive pings and a clean close.

pub mod filter;
pub mod hub;
pub mod session;

pub use filter::Filter;
pub use hub::{LiveHub, LiveReceiver, LiveStep, SessionTiming};
