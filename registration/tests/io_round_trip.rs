//! Writers round-trip through the readers, and `convert_to_laz` of every real file re-reads to the
//! same points (within the quantisation it chose) and attributes.

mod io_common;

use io_common::{max_diff, real_files, synthetic, tmp_dir};
use sitetwin_registration::io::{CrsInfo, Format, ScanLimits, convert_to_laz, read_file, scan_file, write_las, write_ply};

#[test]
fn las_and_laz_round_trip_points_and_attributes() {
    let dir = tmp_dir("rt-las");
    let cloud = synthetic(70_001); // more than one LAZ chunk (50,000)
    for compressed in [false, true] {
        let p = dir.join(if compressed { "a.laz" } else { "a.las" });
        let wkt = CrsInfo::Wkt("PROJCS[\"WGS 84 / UTM zone 18N\"]".into());
        write_las(&p, &cloud, Some(&wkt), compressed).unwrap();
        let (back, s) = read_file(&p).unwrap();
        assert_eq!(s.format, if compressed { Format::Laz } else { Format::Las });
        assert_eq!(s.point_format, Some(7));
        assert_eq!(s.format_version.as_deref(), Some("1.4"));
        assert_eq!(s.crs, Some(wkt));
        assert!(max_diff(&cloud, &back) <= 0.0005 + 1e-9, "within half the 1 mm scale");
        assert_eq!(back.colors, cloud.colors);
        assert_eq!(back.intensity, cloud.intensity);
        assert_eq!(back.gps_time, cloud.gps_time);
        assert!(back.normals.is_none(), "LAS has no normals");
        // the las crate reads our file too
        let mut r = las::Reader::from_path(&p).unwrap();
        assert_eq!(r.header().number_of_points(), 70_001);
        assert_eq!(r.read_all().unwrap().len(), 70_001);
    }
    let p = dir.join("epsg.las");
    write_las(&p, &cloud, Some(&CrsInfo::Epsg(32618)), false).unwrap();
    assert_eq!(scan_file(&p, &ScanLimits::default(), &mut |_, _| {}).unwrap().crs, Some(CrsInfo::Epsg(32618)));
}

#[test]
fn ply_round_trips_exactly() {
    let dir = tmp_dir("rt-ply");
    let cloud = synthetic(5000);
    for binary in [false, true] {
        let p = dir.join(format!("a{binary}.ply"));
        write_ply(&p, &cloud, binary).unwrap();
        let (back, s) = read_file(&p).unwrap();
        assert_eq!(s.format_version.as_deref(), Some(if binary { "binary_little_endian" } else { "ascii" }));
        assert_eq!(back, cloud, "PLY keeps f64 positions and every attribute exactly");
    }
    // 16-bit colours are kept as ushort
    let mut c16 = synthetic(10);
    c16.colors.as_mut().unwrap()[3] = [1, 2, 65535];
    let p = dir.join("c16.ply");
    write_ply(&p, &c16, true).unwrap();
    assert_eq!(read_file(&p).unwrap().0.colors, c16.colors);
}

#[test]
fn convert_to_laz_of_every_real_file_rereads_the_same() {
    let dir = tmp_dir("rt-convert");
    for src in real_files() {
        let name = src.display().to_string();
        let dst = dir.join("out.laz");
        let (orig, s0) = read_file(&src).unwrap();
        let mut calls = 0;
        let n = convert_to_laz(&src, &dst, &mut |d, t| {
            calls += 1;
            assert!(d <= t);
        })
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(calls >= 2);
        assert_eq!(n, orig.len() as u64, "{name}");
        let (back, s1) = read_file(&dst).unwrap();
        assert_eq!(s1.format, Format::Laz);
        assert_eq!(s1.point_format, Some(if s0.attributes.rgb { 7 } else { 6 }), "{name}");
        assert_eq!(s1.crs, s0.crs, "{name}: CRS kept");
        // LAS sources at 0.01 m are re-quantised at 1 mm (exact up to float noise); finer sources
        // (serc at 0.01 mm) keep their own scale and offsets, losslessly.
        let tol = match s0.format {
            Format::Las | Format::Laz => 1e-6,
            _ => 0.0005 + 1e-9,
        };
        let d = max_diff(&orig, &back);
        assert!(d <= tol, "{name}: points moved by {d}");
        if s0.attributes.rgb {
            assert_eq!(back.colors, orig.colors, "{name}");
        }
        if s0.attributes.intensity {
            assert_eq!(back.intensity, orig.intensity, "{name}");
        }
        if s0.attributes.gps_time {
            assert_eq!(back.gps_time, orig.gps_time, "{name}");
        }
        assert!(!dir.join("out.laz.partial").exists());
    }
}

#[test]
fn failed_conversion_leaves_no_output() {
    let dir = tmp_dir("rt-convert-fail");
    let src = io_common::write(&dir, "bad.xyz", b"1 2 3\n4 5 nan\n");
    let dst = dir.join("out.laz");
    assert!(convert_to_laz(&src, &dst, &mut |_, _| {}).is_err());
    assert!(!dst.exists() && !dir.join("out.laz.partial").exists());
}
