//! Hand-made fixtures, generated here (not committed): PCD in all three encodings, PLY in all
//! three with list properties and faces before vertices, XYZ variants, and an E57 written with the
//! `e57` crate's writer. Expected values are written down independently of the readers.

mod io_common;

use io_common::{tmp_dir, write};
use sitetwin_registration::io::{Format, ScanLimits, read_file, scan_file, sniff};

// ---------- PCD ----------

const PTS: [[f32; 3]; 3] = [[1.0, 2.0, 3.0], [-4.5, 5.25, 6.0], [7.0, -8.0, 9.125]];
const RGB: [u32; 3] = [0x00ff_0000, 0x0000_ff00, 0x0012_3456];
const INT: [f32; 3] = [10.0, 200.0, 3000.0];

fn pcd_header(data: &str) -> String {
    format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb intensity extra\nSIZE 4 4 4 4 4 2\n\
         TYPE F F F F F U\nCOUNT 1 1 1 1 1 2\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA {data}\n"
    )
}

fn pcd_record(i: usize) -> Vec<u8> {
    let mut r = Vec::new();
    for v in PTS[i] {
        r.extend_from_slice(&v.to_le_bytes());
    }
    r.extend_from_slice(&RGB[i].to_le_bytes()); // float-typed rgb: its bits are the packed colour
    r.extend_from_slice(&INT[i].to_le_bytes());
    r.extend_from_slice(&[7, 0, 8, 0]); // extra: COUNT 2 of u16, skipped
    r
}

/// LZF with literal runs only (valid LZF; the back-reference path is unit-tested in `lzf.rs`).
fn lzf_literal(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    for c in data.chunks(32) {
        out.push((c.len() - 1) as u8);
        out.extend_from_slice(c);
    }
    out
}

fn check_pcd(path: &std::path::Path, version: &str) {
    let (c, s) = read_file(path).unwrap();
    assert_eq!(s.format, Format::Pcd);
    assert_eq!(s.format_version.as_deref(), Some(version));
    assert_eq!(s.points, 3);
    assert!(s.attributes.rgb && s.attributes.intensity && !s.attributes.normals);
    for i in 0..3 {
        for k in 0..3 {
            assert_eq!(c.points[i][k], f64::from(PTS[i][k]));
        }
    }
    assert_eq!(c.colors.unwrap(), vec![[65535, 0, 0], [0, 65535, 0], [0x12 * 257, 0x34 * 257, 0x56 * 257]]);
    assert_eq!(c.intensity.unwrap(), vec![10, 200, 3000]);
}

#[test]
fn pcd_ascii_binary_and_compressed() {
    let dir = tmp_dir("pcd");
    // ascii: PCL prints the packed colour as an integer
    let mut a = pcd_header("ascii");
    for i in 0..3 {
        a += &format!("{} {} {} {} {} 7 8\n", PTS[i][0], PTS[i][1], PTS[i][2], RGB[i], INT[i]);
    }
    check_pcd(&write(&dir, "a.pcd", a.as_bytes()), "0.7 ascii");

    let mut b = pcd_header("binary").into_bytes();
    for i in 0..3 {
        b.extend(pcd_record(i));
    }
    check_pcd(&write(&dir, "b.pcd", &b), "0.7 binary");

    // binary_compressed: column-major (all x, all y, ...), then LZF
    let recs: Vec<Vec<u8>> = (0..3).map(pcd_record).collect();
    let widths = [4, 4, 4, 4, 4, 4];
    let mut cols = Vec::new();
    let mut at = 0;
    for w in widths {
        for r in &recs {
            cols.extend_from_slice(&r[at..at + w]);
        }
        at += w;
    }
    let z = lzf_literal(&cols);
    let mut c = pcd_header("binary_compressed").into_bytes();
    c.extend_from_slice(&(z.len() as u32).to_le_bytes());
    c.extend_from_slice(&(cols.len() as u32).to_le_bytes());
    c.extend(z);
    check_pcd(&write(&dir, "c.pcd", &c), "0.7 binary_compressed");
}

#[test]
fn pcd_without_comment_line_and_normals() {
    let dir = tmp_dir("pcd2");
    let t = "VERSION .7\nFIELDS x y z normal_x normal_y normal_z\nSIZE 8 8 8 4 4 4\nTYPE F F F F F F\nWIDTH 2\nHEIGHT 1\nDATA ascii\n\
             1.5 2.5 3.5 0 0 1\n4 5 6 1 0 0\n";
    assert_eq!(sniff(t.as_bytes()), Some(Format::Pcd));
    let (c, s) = read_file(&write(&dir, "n.pcd", t.as_bytes())).unwrap();
    assert_eq!(s.declared_points, Some(2));
    assert_eq!(c.points[0].coords.as_slice(), &[1.5, 2.5, 3.5]);
    assert_eq!(c.normals.unwrap(), vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]);
}

// ---------- PLY ----------

/// The vertices every PLY fixture holds: x, y, z, nx, ny, nz, r, g, b (8-bit), intensity (float).
const V: [[f64; 10]; 3] = [
    [1.0, 2.0, 3.0, 0.0, 0.0, 1.0, 255.0, 0.0, 10.0, 0.5],
    [-1.0, 20.0, 300.0, 1.0, 0.0, 0.0, 0.0, 128.0, 20.0, 1000.0],
    [4.0, -5.0, 6.0, 0.0, 1.0, 0.0, 1.0, 2.0, 3.0, 0.0],
];

fn ply_header(format: &str, xyz_type: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment faces come first\nelement face 2\nproperty list uchar int vertex_indices\n\
         property uchar flags\nelement vertex 3\nproperty {xyz_type} x\nproperty {xyz_type} y\nproperty {xyz_type} z\n\
         property list uchar float junk\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
         property uchar green\nproperty uchar blue\nproperty float scalar_intensity\nelement edge 1\n\
         property int vertex1\nproperty int vertex2\nend_header\n"
    )
}

fn check_ply(path: &std::path::Path, enc: &str) {
    let (c, s) = read_file(path).unwrap_or_else(|e| panic!("{enc}: {e}"));
    assert_eq!(s.format_version.as_deref(), Some(enc));
    assert_eq!(s.points, 3);
    assert!(s.attributes.rgb && s.attributes.normals && s.attributes.intensity);
    for (i, v) in V.iter().enumerate() {
        assert_eq!(c.points[i].coords.as_slice(), &v[..3], "{enc} vertex {i}");
        assert_eq!(c.normals.as_ref().unwrap()[i], [v[3] as f32, v[4] as f32, v[5] as f32]);
        assert_eq!(c.colors.as_ref().unwrap()[i], [v[6] as u16 * 257, v[7] as u16 * 257, v[8] as u16 * 257]);
    }
    // float intensity: 0–1 scales by 65535, larger values are rounded
    assert_eq!(c.intensity.unwrap(), vec![32768, 1000, 0]);
    let scan = scan_file(path, &ScanLimits::default(), &mut |_, _| {}).unwrap();
    assert_eq!(scan, s);
}

fn put(out: &mut Vec<u8>, ty: &str, v: f64, big: bool) {
    macro_rules! e {
        ($x:expr) => {
            if big { $x.to_be_bytes().to_vec() } else { $x.to_le_bytes().to_vec() }
        };
    }
    out.extend(match ty {
        "uchar" => vec![v as u8],
        "int" => e!(v as i32),
        "float" => e!(v as f32),
        "double" => e!(v),
        _ => unreachable!(),
    });
}

fn ply_binary(big: bool, xyz: &str) -> Vec<u8> {
    let mut b = ply_header(if big { "binary_big_endian" } else { "binary_little_endian" }, xyz).into_bytes();
    for face in [[0, 1, 2], [2, 1, 0]] {
        b.push(3);
        for i in face {
            put(&mut b, "int", i as f64, big);
        }
        b.push(9); // flags
    }
    for (i, v) in V.iter().enumerate() {
        for k in 0..3 {
            put(&mut b, xyz, v[k], big);
        }
        b.push(i as u8); // junk list of i floats
        for _ in 0..i {
            put(&mut b, "float", 42.0, big);
        }
        for k in 3..6 {
            put(&mut b, "float", v[k], big);
        }
        for k in 6..9 {
            b.push(v[k] as u8);
        }
        put(&mut b, "float", v[9], big);
    }
    put(&mut b, "int", 0.0, big);
    put(&mut b, "int", 1.0, big);
    b
}

#[test]
fn ply_all_encodings_faces_first_and_lists() {
    let dir = tmp_dir("ply");
    let mut a = ply_header("ascii", "double");
    a += "3 0 1 2 9\n3 2 1 0 9\n";
    for (i, v) in V.iter().enumerate() {
        let junk = std::iter::repeat_n("42", i).collect::<Vec<_>>().join(" ");
        a += &format!("{} {} {} {i} {junk} {} {} {} {} {} {} {}\n", v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9]);
    }
    a += "0 1\n";
    check_ply(&write(&dir, "a.ply", a.as_bytes()), "ascii");
    for xyz in ["float", "double", "int"] {
        check_ply(&write(&dir, "le.ply", &ply_binary(false, xyz)), "binary_little_endian");
        check_ply(&write(&dir, "be.ply", &ply_binary(true, xyz)), "binary_big_endian");
    }
}

#[test]
fn ply_with_zero_vertices_is_an_empty_cloud() {
    let dir = tmp_dir("ply0");
    let p = write(&dir, "e.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
    let s = scan_file(&p, &ScanLimits::default(), &mut |_, _| {}).unwrap();
    assert_eq!(s.points, 0);
    assert!(s.bounds.is_empty());
    assert_eq!(s.density_per_m2, None);
}

// ---------- XYZ ----------

fn xyz(text: &str) -> (sitetwin_registration::PointCloud, sitetwin_registration::CloudSummary) {
    let dir = tmp_dir("xyz");
    assert_eq!(sniff(text.as_bytes()), Some(Format::Xyz), "{text:?}");
    read_file(&write(&dir, "p.xyz", text.as_bytes())).unwrap_or_else(|e| panic!("{text:?}: {e}"))
}

#[test]
fn xyz_separators_comments_and_headers() {
    for t in [
        "1 2 3\n4 5 6\n",
        "1\t2\t3\r\n4\t5\t6\r\n",
        "1,2,3\n4,5,6\n",
        "1;2;3\n4;5;6",
        "# exported\n// also a comment\nX Y Z\n1 2 3\n\n4 5 6\n",
        "//X,Y,Z\n1, 2, 3\n4, 5, 6\n",
    ] {
        let (c, s) = xyz(t);
        assert_eq!(s.points, 2, "{t:?}");
        assert_eq!(c.points[1].coords.as_slice(), &[4.0, 5.0, 6.0]);
        assert_eq!(s.attributes, Default::default(), "{t:?}");
        assert_eq!(s.declared_points, None);
    }
}

#[test]
fn xyz_extra_columns_follow_the_documented_rule() {
    let (c, s) = xyz("1 2 3 100\n4 5 6 65535\n");
    assert!(s.attributes.intensity && !s.attributes.rgb);
    assert_eq!(c.intensity.unwrap(), vec![100, 65535]);

    let (c, _) = xyz("1 2 3 0.5\n4 5 6 1\n");
    assert_eq!(c.intensity.unwrap(), vec![32768, 65535]);

    let (c, s) = xyz("1 2 3 255 0 10\n4 5 6 1 2 3\n");
    assert!(s.attributes.rgb && !s.attributes.normals);
    assert_eq!(c.colors.unwrap(), vec![[65535, 0, 2570], [257, 514, 771]]);

    let (c, s) = xyz("1 2 3 0 0 1\n4 5 6 1 0 0\n"); // unit vectors, but also valid 8-bit RGB
    assert!(s.attributes.rgb && !s.attributes.normals, "integers 0–255 read as RGB first");
    assert!(c.normals.is_none());
    let (c, s) = xyz("1 2 3 0.6 0.8 0\n4 5 6 0 0.6 -0.8\n");
    assert!(s.attributes.normals && !s.attributes.rgb);
    assert_eq!(c.normals.unwrap()[1], [0.0, 0.6, -0.8]);

    let (c, s) = xyz("1 2 3 1.5 -2.5 7.25\n"); // neither colour nor unit normal: ignored
    assert_eq!(s.attributes, Default::default());
    assert_eq!(c.len(), 1);

    let (c, s) = xyz("2\n1 2 3 100 10 20 30\n4 5 6 200 40 50 60\n"); // Leica PTS
    assert!(s.attributes.intensity && s.attributes.rgb);
    assert_eq!(c.intensity.unwrap(), vec![100, 200]);
    assert_eq!(c.colors.unwrap()[1], [40 * 257, 50 * 257, 60 * 257]);

    let (c, s) = xyz("x y z nx ny nz\n1 2 3 0 0 1\n");
    assert!(s.attributes.normals && !s.attributes.rgb, "a header decides by name");
    assert_eq!(c.normals.unwrap()[0], [0.0, 0.0, 1.0]);
}

// ---------- E57 ----------

#[test]
fn e57_clouds_with_poses_cartesian_and_spherical() {
    use e57::{E57Writer, Quaternion, Record, RecordDataType, RecordName, RecordValue, Transform, Translation};
    let dir = tmp_dir("e57");
    let path = dir.join("s.e57");
    {
        let mut w = E57Writer::from_file(&path, "guid-file").unwrap();
        let d = || RecordDataType::Double { min: None, max: None };
        let proto = vec![
            Record { name: RecordName::CartesianX, data_type: d() },
            Record { name: RecordName::CartesianY, data_type: d() },
            Record { name: RecordName::CartesianZ, data_type: d() },
            Record { name: RecordName::Intensity, data_type: RecordDataType::Integer { min: 0, max: 100 } },
        ];
        let mut pc = w.add_pointcloud("guid-a", proto).unwrap();
        // 90° about z (w = cos 45°, z = sin 45°), then +10 in x
        let h = std::f64::consts::FRAC_1_SQRT_2;
        pc.set_transform(Some(Transform {
            rotation: Quaternion { w: h, x: 0.0, y: 0.0, z: h },
            translation: Translation { x: 10.0, y: 0.0, z: 0.0 },
        }));
        for (p, i) in [([1.0, 0.0, 0.0], 0), ([0.0, 2.0, 3.0], 100)] {
            pc.add_point(vec![RecordValue::Double(p[0]), RecordValue::Double(p[1]), RecordValue::Double(p[2]), RecordValue::Integer(i)])
                .unwrap();
        }
        pc.finalize().unwrap();
        let proto = vec![
            Record { name: RecordName::SphericalRange, data_type: d() },
            Record { name: RecordName::SphericalAzimuth, data_type: d() },
            Record { name: RecordName::SphericalElevation, data_type: d() },
        ];
        let mut pc = w.add_pointcloud("guid-b", proto).unwrap();
        // range 2 at azimuth 90°, elevation 0 → (0, 2, 0); range 1 straight up → (0, 0, 1)
        for (r, az, el) in [(2.0, std::f64::consts::FRAC_PI_2, 0.0), (1.0, 0.0, std::f64::consts::FRAC_PI_2)] {
            pc.add_point(vec![RecordValue::Double(r), RecordValue::Double(az), RecordValue::Double(el)]).unwrap();
        }
        pc.finalize().unwrap();
        w.finalize().unwrap();
    }
    let (c, s) = read_file(&path).unwrap();
    assert_eq!(s.format, Format::E57);
    assert_eq!(s.points, 4);
    assert_eq!(s.declared_points, Some(4));
    assert!(s.attributes.intensity && !s.attributes.rgb);
    let expect = [[10.0, 1.0, 0.0], [8.0, 0.0, 3.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]];
    for (p, e) in c.points.iter().zip(expect) {
        for k in 0..3 {
            assert!((p[k] - e[k]).abs() < 1e-9, "{p:?} vs {e:?}");
        }
    }
    assert_eq!(&c.intensity.unwrap()[..2], &[0, 65535]);
    assert_eq!(scan_file(&path, &ScanLimits::default(), &mut |_, _| {}).unwrap(), s);
}
