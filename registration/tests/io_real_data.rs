//! Every real file scans and reads; counts and bounds agree with an independent decoder (the `las`
//! crate's own reader for LAS/LAZ, a hand decode of the binary float PLYs), and `scan_file` agrees
//! with `read_file`.

mod io_common;

use std::path::Path;

use io_common::real_files;
use sitetwin_registration::io::{Format, ScanLimits, read_file, scan_file};

/// Points of a LAS/LAZ file by the `las` crate's own decoder.
fn las_reference(path: &Path) -> (las::Header, Vec<[f64; 3]>) {
    let mut r = las::Reader::from_path(path).expect("las crate opens it");
    let header = r.header().clone();
    let pd = r.read_all().expect("las crate reads it");
    let pts = pd.x().zip(pd.y()).zip(pd.z()).map(|((x, y), z)| [x, y, z]).collect();
    (header, pts)
}

/// x, y, z of a binary little-endian PLY whose vertex has exactly `float x, y, z`.
fn ply_reference(path: &Path) -> Vec<[f64; 3]> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let head = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(head.contains("binary_little_endian"));
    let n: usize = head.lines().find_map(|l| l.strip_prefix("element vertex ")).unwrap().trim().parse().unwrap();
    let props: Vec<&str> = head.lines().filter(|l| l.starts_with("property")).collect();
    assert_eq!(props, ["property float x", "property float y", "property float z"], "{}", path.display());
    (0..n)
        .map(|i| {
            let f = |k: usize| {
                let at = end + 12 * i + 4 * k;
                f64::from(f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()))
            };
            [f(0), f(1), f(2)]
        })
        .collect()
}

#[test]
fn real_files_scan_and_read_like_an_independent_decoder() {
    let files = real_files();
    if files.is_empty() {
        return;
    }
    assert!(files.len() >= 18, "expected the 10 LAS files and 8 registration files, got {}", files.len());
    for path in &files {
        let name = path.display().to_string();
        let mut last = (0, 0);
        let scan = scan_file(path, &ScanLimits::default(), &mut |d, t| last = (d, t)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (cloud, summary) = read_file(path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(last.0, last.1, "{name}: progress ends at the total");
        assert_eq!(scan.points, cloud.len() as u64, "{name}");
        assert_eq!(scan, summary, "{name}: scan_file and read_file disagree");
        cloud.validate().unwrap();
        let reference: Vec<[f64; 3]> = match scan.format {
            Format::Las | Format::Laz => {
                let (header, pts) = las_reference(path);
                assert_eq!(scan.points, header.number_of_points(), "{name}");
                assert_eq!(scan.declared_points, Some(header.number_of_points()));
                // our bounds are the points' own; the header's must agree within scale/2
                let hb = header.bounds();
                let t = header.transforms();
                let tol = [t.x.scale / 2.0 + 1e-9, t.y.scale / 2.0 + 1e-9, t.z.scale / 2.0 + 1e-9];
                let hmin = [hb.min.x, hb.min.y, hb.min.z];
                let hmax = [hb.max.x, hb.max.y, hb.max.z];
                for i in 0..3 {
                    assert!((scan.bounds.min[i] - hmin[i]).abs() <= tol[i], "{name}: min[{i}] {} vs header {}", scan.bounds.min[i], hmin[i]);
                    assert!((scan.bounds.max[i] - hmax[i]).abs() <= tol[i], "{name}: max[{i}] {} vs header {}", scan.bounds.max[i], hmax[i]);
                }
                assert_eq!(scan.point_format, Some(header.point_format().to_u8().unwrap()));
                pts
            }
            Format::Ply => {
                let pts = ply_reference(path);
                assert_eq!(scan.declared_points, Some(pts.len() as u64));
                pts
            }
            other => panic!("{name}: unexpected format {other}"),
        };
        assert_eq!(reference.len(), cloud.len(), "{name}");
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for (p, q) in cloud.points.iter().zip(&reference) {
            for i in 0..3 {
                assert!((p[i] - q[i]).abs() <= 1e-9 * q[i].abs().max(1.0), "{name}: point differs {p:?} vs {q:?}");
                lo[i] = lo[i].min(q[i]);
                hi[i] = hi[i].max(q[i]);
            }
        }
        for i in 0..3 {
            assert!((scan.bounds.min[i] - lo[i]).abs() <= 1e-9 * lo[i].abs().max(1.0), "{name}: min");
            assert!((scan.bounds.max[i] - hi[i]).abs() <= 1e-9 * hi[i].abs().max(1.0), "{name}: max");
        }
    }
}

#[test]
fn las_attributes_match_the_las_crate() {
    let Some(root) = io_common::shared_data() else { return };
    for name in ["autzen_trim.las", "autzen_trim.laz", "vegetation_1_3.las", "plane.laz"] {
        let path = root.join("las").join(name);
        let (cloud, s) = read_file(&path).unwrap();
        let mut r = las::Reader::from_path(&path).unwrap();
        let pd = r.read_all().unwrap();
        let intensity: Vec<u16> = pd.intensity().collect();
        assert_eq!(cloud.intensity.as_ref().unwrap(), &intensity, "{name}");
        match pd.gps_time() {
            Some(g) => assert_eq!(cloud.gps_time.as_ref().unwrap(), &g.collect::<Vec<f64>>(), "{name}"),
            None => assert!(cloud.gps_time.is_none()),
        }
        match pd.rgb() {
            Some(c) => {
                let c: Vec<[u16; 3]> = c.map(|(r, g, b)| [r, g, b]).collect();
                assert_eq!(cloud.colors.as_ref().unwrap(), &c, "{name}");
                assert!(s.attributes.rgb);
            }
            None => assert!(cloud.colors.is_none() && !s.attributes.rgb),
        }
    }
}

#[test]
fn crs_is_what_the_file_declares() {
    let Some(root) = io_common::shared_data() else { return };
    let serc = root.join("registration/serc_als_to_uls");
    let s = scan_file(&serc.join("source.laz"), &ScanLimits::default(), &mut |_, _| {}).unwrap();
    assert_eq!(s.crs, Some(sitetwin_registration::io::CrsInfo::Epsg(32618)), "GeoTIFF ProjectedCSTypeGeoKey");
    let t = scan_file(&serc.join("target.laz"), &ScanLimits::default(), &mut |_, _| {}).unwrap();
    match t.crs {
        Some(sitetwin_registration::io::CrsInfo::Wkt(w)) => assert!(w.contains("UTM zone 18N"), "{w}"),
        other => panic!("expected WKT, got {other:?}"),
    }
    let p = scan_file(&root.join("registration/bunny/source.ply"), &ScanLimits::default(), &mut |_, _| {}).unwrap();
    assert_eq!(p.crs, None);
    assert_eq!(p.format_version.as_deref(), Some("binary_little_endian"));
}

#[test]
fn limits_refuse_big_files_early() {
    let Some(root) = io_common::shared_data() else { return };
    let path = root.join("las/autzen_trim.las");
    let e = scan_file(&path, &ScanLimits::default().with_max_points(1000), &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, sitetwin_registration::IoError::TooManyPoints { limit: 1000 }), "{e}");
    let ply = root.join("registration/kitti_velodyne/source.ply");
    let e = scan_file(&ply, &ScanLimits::default().with_max_points(69_791), &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, sitetwin_registration::IoError::TooManyPoints { .. }));
    assert!(scan_file(&ply, &ScanLimits::default().with_max_points(69_792), &mut |_, _| {}).is_ok());
}
