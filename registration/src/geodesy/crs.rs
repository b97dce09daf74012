//! The coordinate reference systems we accept, and conversion of their coordinates to the site frame.
//!
//! Accepted: EPSG:4978 (WGS84 geocentric), EPSG:4326/4979 (WGS84 geographic; x = longitude,
//! y = latitude in degrees, z = ellipsoidal height, the LAS axis convention), EPSG:326zz/327zz (UTM
//! zone zz north/south on WGS84), and WKT (OGC WKT1 as LAS 1.4 stores it, or WKT2) describing a
//! Transverse Mercator projection on the WGS84 datum in any linear unit, or WGS84 geographic or
//! geocentric.
//!
//! Refused, each with a message naming what is missing: any other datum (NAD83, ETRS89, OSGB36, ...
//! — we carry no datum transformations, and NAD83 alone is 1–2 m from WGS84), any other projection,
//! and a compound CRS whose vertical datum is orthometric (no geoid model; treating such heights as
//! ellipsoidal would be tens of metres wrong). A horizontal-only CRS says nothing about its heights:
//! they are taken as ellipsoidal and [`Vertical::Unspecified`] says so, for the caller to surface.

use nalgebra::Point3;

use super::ecef::{ecef_to_enu_rotation, ecef_to_geodetic, geodetic_to_ecef, Geodetic};
use super::ellipsoid::{Ellipsoid, WGS84};
use super::tm::TransverseMercator;
use crate::error::{RegistrationError, Result};

/// What the heights of a CRS are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Vertical {
    /// Ellipsoidal heights (geocentric and 3-D geographic CRSs, or a vertical datum that says so).
    Ellipsoidal,
    /// The CRS has no vertical component; heights are taken as ellipsoidal.
    Unspecified,
}

/// The horizontal (or 3-D) kind of a CRS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CrsKind {
    /// WGS84 geocentric (ECEF), metres.
    Geocentric,
    /// WGS84 geographic: x longitude, y latitude (degrees), z height.
    Geographic,
    /// Transverse Mercator on WGS84; coordinates in `unit` metres each (heights too).
    TransverseMercator {
        /// The projection.
        tm: TransverseMercator,
        /// Metres per coordinate unit (1 for metres, 0.3048006096 for US survey feet).
        unit: f64,
    },
}

/// A supported CRS.
#[derive(Debug, Clone, PartialEq)]
pub struct Crs {
    /// What the coordinates are.
    pub kind: CrsKind,
    /// What the heights are.
    pub vertical: Vertical,
    /// A name for messages ("EPSG:32618", or the WKT's name).
    pub name: String,
}

impl Crs {
    /// A CRS by EPSG code.
    pub fn from_epsg(code: u32) -> Result<Crs> {
        let name = format!("EPSG:{code}");
        let kind = match code {
            4978 => CrsKind::Geocentric,
            4326 | 4979 => CrsKind::Geographic,
            32601..=32660 => CrsKind::TransverseMercator { tm: TransverseMercator::utm((code - 32600) as u8, true), unit: 1.0 },
            32701..=32760 => CrsKind::TransverseMercator { tm: TransverseMercator::utm((code - 32700) as u8, false), unit: 1.0 },
            26901..=26923 => {
                return Err(RegistrationError::UnsupportedCrs(format!(
                    "{name} is UTM on NAD83; we carry no NAD83→WGS84 datum transformation (1–2 m), reproject to EPSG:326xx first"
                )));
            }
            _ => return Err(RegistrationError::UnsupportedCrs(format!("{name}: only EPSG:4978, 4326, 4979, 32601–32660 and 32701–32760 are supported"))),
        };
        let vertical = match kind {
            CrsKind::TransverseMercator { .. } | CrsKind::Geographic if code != 4979 => Vertical::Unspecified,
            _ => Vertical::Ellipsoidal,
        };
        Ok(Crs { kind, vertical, name })
    }

    /// A CRS from OGC WKT (WKT1 or WKT2).
    pub fn from_wkt(wkt: &str) -> Result<Crs> {
        let root = parse_wkt(wkt)?;
        let (horizontal, vertical) = match root.key.as_str() {
            "COMPD_CS" | "COMPOUNDCRS" => {
                let h = root.children().find(|c| !is_vertical(c)).ok_or_else(|| unsupported("compound CRS without a horizontal part"))?;
                let v = root.children().find(|c| is_vertical(c));
                let vertical = match v {
                    None => Vertical::Unspecified,
                    Some(v) => {
                        let name = v.name().unwrap_or_default().to_string();
                        let datum = v.find(&["VERT_DATUM", "VDATUM", "VERTICALDATUM"]).and_then(|d| d.name()).unwrap_or_default().to_string();
                        if (name + &datum).to_ascii_lowercase().contains("ellipsoid") {
                            Vertical::Ellipsoidal
                        } else {
                            return Err(unsupported(&format!(
                                "vertical datum {:?} is orthometric and we carry no geoid model to convert it to ellipsoidal heights",
                                if datum.is_empty() { v.name().unwrap_or("?") } else { &datum }
                            )));
                        }
                    }
                };
                (h.clone(), vertical)
            }
            _ => (root.clone(), Vertical::Unspecified),
        };
        let name = horizontal.name().unwrap_or("unnamed CRS").to_string();
        check_datum(&horizontal)?;
        let kind = match horizontal.key.as_str() {
            "GEOCCS" => CrsKind::Geocentric,
            "GEODCRS" | "GEOGCRS" if horizontal.find(&["CS"]).and_then(|c| c.args.first()).is_some_and(|a| a.as_word().is_some_and(|w| w.eq_ignore_ascii_case("cartesian"))) => {
                CrsKind::Geocentric
            }
            "GEOGCS" | "GEOGCRS" | "GEODCRS" => CrsKind::Geographic,
            "PROJCS" | "PROJCRS" => projected(&horizontal)?,
            other => return Err(unsupported(&format!("CRS type {other} in WKT"))),
        };
        let vertical = match (kind, vertical) {
            (CrsKind::Geocentric, _) => Vertical::Ellipsoidal,
            (_, v) => v,
        };
        Ok(Crs { kind, vertical, name })
    }

    /// The CRS a file declares, as the readers report it ([`crate::io::CrsInfo`]).
    pub fn from_info(info: &crate::io::CrsInfo) -> Result<Crs> {
        match info {
            crate::io::CrsInfo::Epsg(code) => Crs::from_epsg(*code),
            crate::io::CrsInfo::Wkt(wkt) => Crs::from_wkt(wkt),
        }
    }

    /// WGS84 geodetic position of a point in this CRS.
    pub fn to_geodetic(&self, p: &Point3<f64>) -> Geodetic {
        match self.kind {
            CrsKind::Geocentric => ecef_to_geodetic(p),
            CrsKind::Geographic => Geodetic { lat: p.y, lon: p.x, h: p.z },
            CrsKind::TransverseMercator { tm, unit } => {
                let (lat, lon) = tm.inverse(p.x * unit, p.y * unit);
                Geodetic { lat, lon, h: p.z * unit }
            }
        }
    }
}

/// The site frame: ENU at a geodetic origin (DESIGN.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiteFrame {
    /// The origin (WGS84, ellipsoidal height).
    pub origin: Geodetic,
}

impl SiteFrame {
    /// The site frame at `origin`.
    pub fn new(origin: Geodetic) -> Result<Self> {
        if !(origin.lat.abs() <= 90.0 && origin.lon.abs() <= 360.0 && origin.h.is_finite()) {
            return Err(RegistrationError::InvalidParameter(format!("site origin {origin:?} is not a valid WGS84 position")));
        }
        Ok(SiteFrame { origin })
    }

    /// Site-frame (ENU) coordinates of a geodetic position.
    pub fn from_geodetic(&self, g: &Geodetic) -> Point3<f64> {
        let o = geodetic_to_ecef(&self.origin);
        Point3::from(ecef_to_enu_rotation(&self.origin) * (geodetic_to_ecef(g) - o))
    }

    /// The geodetic (WGS84) position of a site-frame point: the inverse of [`SiteFrame::from_geodetic`].
    pub fn to_geodetic(&self, p: &Point3<f64>) -> Geodetic {
        ecef_to_geodetic(&super::ecef::enu_to_ecef(&self.origin, p))
    }

    /// Converts points from `crs` into the site frame. Errors on non-finite input.
    pub fn from_crs(&self, crs: &Crs, points: &[Point3<f64>]) -> Result<Vec<Point3<f64>>> {
        let o = geodetic_to_ecef(&self.origin);
        let r = ecef_to_enu_rotation(&self.origin);
        points
            .iter()
            .map(|p| {
                let ecef = match crs.kind {
                    CrsKind::Geocentric => *p,
                    _ => geodetic_to_ecef(&crs.to_geodetic(p)),
                };
                let q = Point3::from(r * (ecef - o));
                if q.iter().all(|v| v.is_finite()) {
                    Ok(q)
                } else {
                    Err(RegistrationError::InvalidInput(format!("point {p:?} has no position in the site frame")))
                }
            })
            .collect()
    }
}

fn unsupported(msg: &str) -> RegistrationError {
    RegistrationError::UnsupportedCrs(msg.to_string())
}

fn is_vertical(n: &WktNode) -> bool {
    matches!(n.key.as_str(), "VERT_CS" | "VERTCRS" | "VERTICALCRS")
}

fn check_datum(h: &WktNode) -> Result<()> {
    let datum = h.find(&["DATUM", "GEODETICDATUM", "TRF"]).ok_or_else(|| unsupported("WKT has no DATUM"))?;
    let dname = datum.name().unwrap_or_default().to_ascii_lowercase().replace(['_', ' '], "");
    let epsg = datum.find(&["AUTHORITY", "ID"]).and_then(|a| a.args.get(1)).and_then(|v| v.as_number());
    if !(dname.contains("wgs84") || dname.contains("wgs1984") || dname.contains("worldgeodeticsystem1984") || epsg == Some(6326.0)) {
        return Err(unsupported(&format!(
            "datum {:?}: only WGS84 is supported (no datum transformations are carried)",
            datum.name().unwrap_or("?")
        )));
    }
    if let Some(sph) = datum.find(&["SPHEROID", "ELLIPSOID"]) {
        let a = sph.args.get(1).and_then(|v| v.as_number());
        let rf = sph.args.get(2).and_then(|v| v.as_number());
        if let (Some(a), Some(rf)) = (a, rf)
            && ((a - WGS84.a).abs() > 1e-3 || (1.0 / rf - WGS84.f).abs() > 1e-12)
        {
            return Err(unsupported(&format!("ellipsoid a = {a}, 1/f = {rf} is not WGS84")));
        }
    }
    if let Some(g) = h.find(&["GEOGCS", "BASEGEOGCRS", "BASEGEODCRS"]).or(Some(h))
        && let Some(u) = g.children().find(|c| c.key == "UNIT" || c.key == "ANGLEUNIT")
        && (h.key == "GEOGCS" || h.key == "GEOGCRS" || g.key != h.key)
        && let Some(f) = u.args.get(1).and_then(|v| v.as_number())
        && (f - 1f64.to_radians()).abs() > 1e-9
    {
        return Err(unsupported(&format!("angular unit {:?} (only degrees)", u.name().unwrap_or("?"))));
    }
    Ok(())
}

fn projected(h: &WktNode) -> Result<CrsKind> {
    let method = h
        .find(&["PROJECTION", "METHOD", "CONVERSION"])
        .and_then(|p| if p.key == "CONVERSION" { p.find(&["METHOD"]) } else { Some(p) })
        .and_then(|p| p.name())
        .unwrap_or_default()
        .to_string();
    let m = method.to_ascii_lowercase().replace(['_', ' '], "");
    if m != "transversemercator" {
        return Err(unsupported(&format!("projection {method:?}: only Transverse Mercator is supported")));
    }
    let mut params = std::collections::HashMap::new();
    h.visit(&mut |n| {
        if n.key == "PARAMETER"
            && let (Some(name), Some(v)) = (n.name(), n.args.get(1).and_then(|v| v.as_number()))
        {
            params.insert(name.to_ascii_lowercase().replace([' ', '_'], ""), v);
        }
    });
    let get = |names: &[&str], default: Option<f64>| -> Result<f64> {
        names.iter().find_map(|k| params.get(*k).copied()).or(default).ok_or_else(|| unsupported(&format!("Transverse Mercator WKT lacks {}", names[0])))
    };
    let lat0 = get(&["latitudeoforigin", "latitudeofnaturalorigin"], Some(0.0))?;
    let lon0 = get(&["centralmeridian", "longitudeofnaturalorigin"], None)?;
    let k0 = get(&["scalefactor", "scalefactoratnaturalorigin"], Some(1.0))?;
    let fe = get(&["falseeasting"], Some(0.0))?;
    let fn_ = get(&["falsenorthing"], Some(0.0))?;
    // The CRS's linear unit: the UNIT/LENGTHUNIT that is a direct child of the projected CRS (WKT1)
    // or of its coordinate system axes (WKT2).
    let unit_of = |u: &WktNode| u.args.get(1).and_then(|v| v.as_number());
    let mut unit = h.children().find(|c| c.key == "UNIT" || c.key == "LENGTHUNIT").and_then(unit_of);
    if unit.is_none() {
        h.visit(&mut |n| {
            if unit.is_none() && n.key == "AXIS" {
                unit = n.children().find(|c| c.key == "LENGTHUNIT").and_then(unit_of);
            }
        });
    }
    let unit = unit.unwrap_or(1.0);
    if !(unit > 0.0 && unit.is_finite()) {
        return Err(unsupported("linear unit is not a positive number of metres"));
    }
    // WKT1 gives false easting/northing in the CRS unit; the projection works in metres.
    let tm = TransverseMercator::new(Ellipsoid { a: WGS84.a, f: WGS84.f }, lat0, lon0, k0, fe * unit, fn_ * unit);
    Ok(CrsKind::TransverseMercator { tm, unit })
}

/// A WKT node: `KEY[arg, arg, ...]`.
#[derive(Debug, Clone, PartialEq)]
struct WktNode {
    key: String,
    args: Vec<WktArg>,
}

#[derive(Debug, Clone, PartialEq)]
enum WktArg {
    Text(String),
    Number(f64),
    Word(String),
    Node(WktNode),
}

impl WktArg {
    fn as_number(&self) -> Option<f64> {
        match self {
            WktArg::Number(v) => Some(*v),
            _ => None,
        }
    }
    fn as_word(&self) -> Option<&str> {
        match self {
            WktArg::Word(w) => Some(w),
            _ => None,
        }
    }
}

impl WktNode {
    fn name(&self) -> Option<&str> {
        match self.args.first() {
            Some(WktArg::Text(s)) => Some(s),
            _ => None,
        }
    }
    fn children(&self) -> impl Iterator<Item = &WktNode> {
        self.args.iter().filter_map(|a| if let WktArg::Node(n) = a { Some(n) } else { None })
    }
    /// First descendant (depth-first) with one of `keys`.
    fn find(&self, keys: &[&str]) -> Option<&WktNode> {
        for c in self.children() {
            if keys.contains(&c.key.as_str()) {
                return Some(c);
            }
            if let Some(f) = c.find(keys) {
                return Some(f);
            }
        }
        None
    }
    fn visit(&self, f: &mut dyn FnMut(&WktNode)) {
        f(self);
        for c in self.children() {
            c.visit(f);
        }
    }
}

fn parse_wkt(s: &str) -> Result<WktNode> {
    let bytes: Vec<char> = s.trim_end_matches('\0').chars().collect();
    let mut pos = 0;
    let node = parse_node(&bytes, &mut pos, 0)?;
    Ok(node)
}

fn bad_wkt(msg: &str) -> RegistrationError {
    RegistrationError::InvalidInput(format!("malformed WKT: {msg}"))
}

fn skip_ws(c: &[char], pos: &mut usize) {
    while *pos < c.len() && c[*pos].is_whitespace() {
        *pos += 1;
    }
}

fn parse_node(c: &[char], pos: &mut usize, depth: usize) -> Result<WktNode> {
    if depth > 64 {
        return Err(bad_wkt("nested too deeply"));
    }
    skip_ws(c, pos);
    let start = *pos;
    while *pos < c.len() && (c[*pos].is_ascii_alphanumeric() || c[*pos] == '_') {
        *pos += 1;
    }
    let key: String = c[start..*pos].iter().collect::<String>().to_ascii_uppercase();
    if key.is_empty() {
        return Err(bad_wkt("expected a keyword"));
    }
    skip_ws(c, pos);
    if *pos >= c.len() || !(c[*pos] == '[' || c[*pos] == '(') {
        return Err(bad_wkt(&format!("expected '[' after {key}")));
    }
    let close = if c[*pos] == '[' { ']' } else { ')' };
    *pos += 1;
    let mut args = Vec::new();
    loop {
        skip_ws(c, pos);
        if *pos >= c.len() {
            return Err(bad_wkt(&format!("unterminated {key}")));
        }
        let ch = c[*pos];
        if ch == close {
            *pos += 1;
            break;
        }
        if ch == ',' {
            *pos += 1;
            continue;
        }
        if ch == '"' {
            *pos += 1;
            let mut t = String::new();
            loop {
                if *pos >= c.len() {
                    return Err(bad_wkt("unterminated string"));
                }
                if c[*pos] == '"' {
                    if *pos + 1 < c.len() && c[*pos + 1] == '"' {
                        t.push('"');
                        *pos += 2;
                        continue;
                    }
                    *pos += 1;
                    break;
                }
                t.push(c[*pos]);
                *pos += 1;
            }
            args.push(WktArg::Text(t));
        } else if ch == '-' || ch == '+' || ch == '.' || ch.is_ascii_digit() {
            let st = *pos;
            while *pos < c.len() && (c[*pos].is_ascii_digit() || "+-.eE".contains(c[*pos])) {
                *pos += 1;
            }
            let t: String = c[st..*pos].iter().collect();
            args.push(WktArg::Number(t.parse().map_err(|_| bad_wkt(&format!("bad number {t:?}")))?));
        } else {
            // A nested node or a bare word (WKT2 enums such as `east`, `Cartesian`).
            let st = *pos;
            let mut look = *pos;
            while look < c.len() && (c[look].is_ascii_alphanumeric() || c[look] == '_') {
                look += 1;
            }
            let mut after = look;
            skip_ws(c, &mut after);
            if after < c.len() && (c[after] == '[' || c[after] == '(') {
                args.push(WktArg::Node(parse_node(c, pos, depth + 1)?));
            } else if look > st {
                args.push(WktArg::Word(c[st..look].iter().collect()));
                *pos = look;
            } else {
                return Err(bad_wkt(&format!("unexpected {ch:?}")));
            }
        }
    }
    Ok(WktNode { key, args })
}

#[cfg(test)]
mod tests {
    use super::*;

    const UTM18N_WKT1: &str = r#"PROJCS["WGS 84 / UTM zone 18N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],AUTHORITY["EPSG","4326"]],PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",-75],PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],AUTHORITY["EPSG","32618"]]"#;

    #[test]
    fn wkt_utm_equals_epsg_utm() {
        let a = Crs::from_wkt(UTM18N_WKT1).unwrap();
        let b = Crs::from_epsg(32618).unwrap();
        let p = Point3::new(373_000.0, 4_300_000.0, 10.0);
        let (ga, gb) = (a.to_geodetic(&p), b.to_geodetic(&p));
        assert!((ga.lat - gb.lat).abs() < 1e-12 && (ga.lon - gb.lon).abs() < 1e-12);
        assert_eq!(a.vertical, Vertical::Unspecified);
    }

    #[test]
    fn unsupported_crs_are_refused() {
        assert!(matches!(Crs::from_epsg(26918), Err(RegistrationError::UnsupportedCrs(_))));
        assert!(matches!(Crs::from_epsg(2056), Err(RegistrationError::UnsupportedCrs(_))));
        let nad83 = UTM18N_WKT1.replace("WGS_1984", "North_American_Datum_1983").replace("\"6326\"", "\"6269\"").replace("298.257223563", "298.257222101");
        assert!(matches!(Crs::from_wkt(&nad83), Err(RegistrationError::UnsupportedCrs(_))));
        let lcc = UTM18N_WKT1.replace("Transverse_Mercator", "Lambert_Conformal_Conic_2SP");
        assert!(matches!(Crs::from_wkt(&lcc), Err(RegistrationError::UnsupportedCrs(_))));
        let compound = format!(r#"COMPD_CS["UTM 18N + NAVD88",{UTM18N_WKT1},VERT_CS["NAVD88 height",VERT_DATUM["North American Vertical Datum 1988",2005],UNIT["metre",1]]]"#);
        let e = Crs::from_wkt(&compound).unwrap_err();
        assert!(e.to_string().contains("geoid"), "{e}");
        assert!(Crs::from_wkt("PROJCS[\"x\"").is_err());
    }

    #[test]
    fn us_survey_feet_are_scaled() {
        let ft = UTM18N_WKT1.replace(r#"UNIT["metre",1,AUTHORITY["EPSG","9001"]]"#, r#"UNIT["US survey foot",0.3048006096012192]"#).replace("500000]", "1640416.6666666667]");
        let a = Crs::from_wkt(&ft).unwrap();
        let b = Crs::from_epsg(32618).unwrap();
        let k = 0.3048006096012192;
        let pm = Point3::new(373_000.0, 4_300_000.0, 10.0);
        let pf = Point3::new(pm.x / k, pm.y / k, pm.z / k);
        let (ga, gb) = (a.to_geodetic(&pf), b.to_geodetic(&pm));
        assert!((ga.lat - gb.lat).abs() < 1e-9 && (ga.lon - gb.lon).abs() < 1e-9 && (ga.h - gb.h).abs() < 1e-9);
    }

    #[test]
    fn site_frame_from_utm_and_ecef_agree() {
        let origin = Geodetic { lat: 38.88, lon: -76.56, h: 0.0 };
        let site = SiteFrame::new(origin).unwrap();
        let utm = Crs::from_epsg(32618).unwrap();
        let p = Point3::new(364_700.0, 4_304_500.0, 15.0);
        let a = site.from_crs(&utm, &[p]).unwrap()[0];
        let g = utm.to_geodetic(&p);
        let ecef = geodetic_to_ecef(&g);
        let b = site.from_crs(&Crs::from_epsg(4978).unwrap(), &[ecef]).unwrap()[0];
        assert!((a - b).norm() < 1e-6);
        assert!(a.coords.norm() < 5_000.0);
    }

    #[test]
    fn site_frame_to_geodetic_inverts_from_geodetic() {
        let site = SiteFrame::new(Geodetic { lat: 38.88, lon: -76.56, h: 12.0 }).unwrap();
        for p in [Point3::new(0.0, 0.0, 0.0), Point3::new(150.0, -200.0, 8.5), Point3::new(-3_000.0, 2_500.0, -40.0)] {
            let back = site.from_geodetic(&site.to_geodetic(&p));
            assert!((back - p).norm() < 1e-6, "{p} -> {back}");
        }
        let g = site.to_geodetic(&Point3::origin());
        assert!((g.lat - 38.88).abs() < 1e-12 && (g.lon + 76.56).abs() < 1e-12 && (g.h - 12.0).abs() < 1e-6);
    }
}
