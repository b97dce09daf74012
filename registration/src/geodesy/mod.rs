//! Geodesy: from GPS and projected coordinates to the site frame.
//!
//! - [`ellipsoid`]: WGS84 constants;
//! - [`ecef`]: geodetic (lat, lon, ellipsoidal h) ⇄ ECEF (EPSG:4978) ⇄ local ENU;
//! - [`tm`]: Transverse Mercator by Krüger's series to 6th order (Karney 2011), good to well under a
//!   millimetre within 4 000 km of the central meridian;
//! - [`crs`]: which CRSs we accept (EPSG codes for UTM WGS84 north/south, geographic and geocentric
//!   WGS84, and Transverse Mercator WKT from LAS files) and the one conversion to the site frame;
//!   anything else is refused with [`crate::RegistrationError::UnsupportedCrs`];
//! - [`georef`]: a 7-DoF similarity (Umeyama) in RANSAC from SfM camera centres to GPS positions.
//!
//! Heights are ellipsoidal (WGS84) in the site frame, as DESIGN.md fixes. We carry no geoid model,
//! so a CRS whose vertical datum is orthometric (NAVD88, EGM96, ...) is refused rather than treated
//! as ellipsoidal, which would be silently wrong by tens of metres.
//! All geodesy is `f64`.

pub mod crs;
pub mod ecef;
pub mod ellipsoid;
pub mod georef;
pub mod tm;

pub use crs::{Crs, SiteFrame};
pub use ecef::{ecef_to_geodetic, enu_to_ecef_matrix, geodetic_to_ecef, Geodetic};
pub use tm::TransverseMercator;
