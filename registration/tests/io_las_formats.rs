//! Every LAS version (1.0–1.4) and point format (0–10), with and without extra bytes, and as LAZ
//! where `laz` supports it, written by the `las` crate's own writer (an encoder independent of
//! ours) and read back by our reader: coordinates, intensity, GPS time and colour must equal what
//! the `las` crate reads.

mod io_common;

use las::point::Format as LasFormat;
use las::{Builder, Color, Point, Writer};
use sitetwin_registration::io::{Format, ScanLimits, read_file, scan_file};

fn formats_of(minor: u8) -> &'static [u8] {
    match minor {
        0 | 1 => &[0, 1],
        2 => &[0, 1, 2, 3],
        3 => &[0, 1, 2, 3, 4, 5],
        _ => &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
    }
}

#[test]
fn every_version_and_point_format() {
    let dir = io_common::tmp_dir("las-formats");
    let mut checked = 0;
    let mut laz_checked = 0;
    for minor in 0..=4u8 {
        for &f in formats_of(minor) {
            for extra in [0u16, 3] {
                for compressed in [false, true] {
                    let mut b = Builder::from((1, minor));
                    let mut fmt = LasFormat::new(f).unwrap();
                    fmt.extra_bytes = extra;
                    fmt.is_compressed = compressed;
                    b.point_format = fmt;
                    let Ok(header) = b.into_header() else { continue };
                    let path = dir.join(format!("v1{minor}-f{f}-e{extra}-{compressed}.las"));
                    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
                    let Ok(mut w) = Writer::new(file, header) else {
                        assert!(compressed, "uncompressed 1.{minor} format {f} must be writable");
                        continue; // laz does not compress this layout
                    };
                    for i in 0..300u32 {
                        let t = f64::from(i);
                        let p = Point {
                            x: 100.0 + t * 0.01,
                            y: -50.0 + (t * 0.3).sin(),
                            z: t * 0.001,
                            intensity: (i * 97 % 65536) as u16,
                            return_number: 1,
                            number_of_returns: 1,
                            gps_time: fmt.has_gps_time.then_some(1000.0 + t * 0.5),
                            color: fmt.has_color.then_some(Color { red: i as u16 * 3, green: 65535 - i as u16, blue: 7 }),
                            nir: fmt.has_nir.then_some(42),
                            waveform: fmt.has_waveform.then(Default::default),
                            extra_bytes: vec![9; usize::from(extra)],
                            ..Default::default()
                        };
                        if w.write_point(p).is_err() {
                            assert!(compressed);
                        }
                    }
                    if w.close().is_err() {
                        assert!(compressed);
                        continue;
                    }
                    drop(w);
                    let mut r = las::Reader::from_path(&path).unwrap();
                    let pd = r.read_all().unwrap();
                    let name = path.display().to_string();
                    let (cloud, s) = read_file(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
                    assert_eq!(s.format, if compressed { Format::Laz } else { Format::Las }, "{name}");
                    assert_eq!(s.point_format, Some(f), "{name}");
                    assert_eq!(s.format_version, Some(format!("{}.{}", r.header().version().major, r.header().version().minor)));
                    assert_eq!(cloud.len(), 300, "{name}");
                    for (k, ((x, y), z)) in pd.x().zip(pd.y()).zip(pd.z()).enumerate() {
                        assert_eq!([cloud.points[k].x, cloud.points[k].y, cloud.points[k].z], [x, y, z], "{name} point {k}");
                    }
                    assert_eq!(cloud.intensity.as_ref().unwrap(), &pd.intensity().collect::<Vec<_>>(), "{name}");
                    assert_eq!(cloud.gps_time.clone(), pd.gps_time().map(|g| g.collect::<Vec<_>>()), "{name}");
                    assert_eq!(cloud.colors.clone(), pd.rgb().map(|c| c.map(|(r, g, b)| [r, g, b]).collect::<Vec<_>>()), "{name}");
                    assert_eq!(scan_file(&path, &ScanLimits::default(), &mut |_, _| {}).unwrap(), s, "{name}");
                    checked += 1;
                    laz_checked += usize::from(compressed);
                }
            }
        }
    }
    // 1.0, 1.1: 2 formats; 1.2: 4; 1.3: 6; 1.4: 11 → 25 layouts × 2 (extra bytes), each uncompressed
    assert!(checked - laz_checked >= 50, "uncompressed layouts checked: {}", checked - laz_checked);
    assert!(laz_checked >= 30, "LAZ layouts checked: {laz_checked}");
    eprintln!("checked {checked} files ({laz_checked} LAZ)");
}
