//! The CRS a real file declares: SERC's drone lidar carries a WKT2 "WGS 84 / UTM zone 18N", its
//! airborne lidar a GeoTIFF EPSG:32618. Both must give the same geodetic positions as our UTM.

mod common;

use nalgebra::Point3;
use sitetwin_registration::geodesy::{Crs, SiteFrame};
use sitetwin_registration::io::read_file;

#[test]
fn serc_files_declare_utm_18n_and_convert_consistently() {
    let Some(root) = common::shared_data() else { return };
    let dir = root.join("registration/serc_als_to_uls");
    let (tgt, summary) = read_file(&dir.join("target.laz")).expect("read target");
    let info = summary.crs.expect("target declares a CRS");
    let from_file = Crs::from_info(&info).expect("supported CRS");
    let utm = Crs::from_epsg(32618).unwrap();
    let p = tgt.points[0];
    let (a, b) = (from_file.to_geodetic(&p), utm.to_geodetic(&p));
    assert!((a.lat - b.lat).abs() < 1e-12 && (a.lon - b.lon).abs() < 1e-12, "{a:?} vs {b:?}");
    // Maryland: ~38.9°N, ~76.6°W.
    assert!((a.lat - 38.88).abs() < 0.1 && (a.lon + 76.56).abs() < 0.1, "{a:?}");
    let (_, s2) = read_file(&dir.join("source.laz")).expect("read source");
    if let Some(i) = s2.crs {
        assert_eq!(Crs::from_info(&i).unwrap().kind, utm.kind);
    }
    // The site frame at the first point: that point maps to (0, 0, 0), and distances are preserved to
    // the scale error of UTM (k ≈ 0.9997 here, so 100 m of easting is ≈ 100.03 m on the ground).
    let site = SiteFrame::new(a).unwrap();
    let q = Point3::new(p.x + 100.0, p.y, p.z);
    let e = site.from_crs(&utm, &[p, q]).unwrap();
    assert!(e[0].coords.norm() < 1e-6);
    let d = (e[1] - e[0]).norm();
    assert!((d - 100.0).abs() < 0.1, "{d}");
}
