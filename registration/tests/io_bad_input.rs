//! Wrong input gives the right `IoError`, with an actionable message.

mod io_common;

use io_common::{shared_data, synthetic, tmp_dir, write};
use sitetwin_registration::IoError;
use sitetwin_registration::io::{ScanLimits, read_file, scan_file, write_las, write_ply};

fn scan(p: &std::path::Path) -> Result<sitetwin_registration::CloudSummary, IoError> {
    scan_file(p, &ScanLimits::default(), &mut |_, _| {})
}

/// Both entry points fail the same way; returns the scan's error.
fn both_fail(p: &std::path::Path) -> IoError {
    let e = scan(p).expect_err("scan_file must fail");
    let e2 = read_file(p).expect_err("read_file must fail");
    assert_eq!(e.to_string(), e2.to_string());
    assert!(e.is_bad_input(), "{e}");
    e
}

#[test]
fn truncated_las_is_a_count_mismatch_naming_both_counts() {
    let Some(root) = shared_data() else { return };
    let bytes = std::fs::read(root.join("las/autzen_trim.las")).unwrap();
    let dir = tmp_dir("bad-las");
    let p = write(&dir, "t.las", &bytes[..bytes.len() / 2]);
    let e = both_fail(&p);
    let IoError::CountMismatch { declared, found } = e else { panic!("{e}") };
    assert_eq!(declared, 110_000);
    let offset = u32::from_le_bytes(bytes[96..100].try_into().unwrap()) as usize;
    let rl = u16::from_le_bytes(bytes[105..107].try_into().unwrap()) as usize;
    assert_eq!(found as usize, (bytes.len() / 2 - offset) / rl);
    let msg = e.to_string();
    assert!(msg.contains("110000") && msg.contains(&found.to_string()) && msg.contains("truncated"), "{msg}");
    // a header cut inside
    let e = both_fail(&write(&dir, "h.las", &bytes[..100]));
    assert!(matches!(e, IoError::Truncated { .. }), "{e}");
}

#[test]
fn truncated_laz_fails() {
    let Some(root) = shared_data() else { return };
    let bytes = std::fs::read(root.join("las/autzen_trim.laz")).unwrap();
    let dir = tmp_dir("bad-laz");
    for cut in [bytes.len() / 2, bytes.len() - 100, 2000] {
        let e = both_fail(&write(&dir, "t.laz", &bytes[..cut]));
        assert!(matches!(e, IoError::CountMismatch { declared: 110_000, .. } | IoError::Truncated { .. } | IoError::Corrupt { .. }), "cut {cut}: {e}");
    }
    let e = both_fail(&write(&dir, "t.laz", &bytes[..bytes.len() / 2]));
    assert!(matches!(e, IoError::CountMismatch { declared: 110_000, found } if found < 110_000 && found > 10_000), "{e}");
}

#[test]
fn header_count_lies() {
    let dir = tmp_dir("bad-lie");
    let cloud = synthetic(1000);
    // LAS 1.4: the 64-bit count at 247
    let p = dir.join("a.las");
    write_las(&p, &cloud, None, false).unwrap();
    let mut b = std::fs::read(&p).unwrap();
    b[247..255].copy_from_slice(&5000u64.to_le_bytes());
    let e = both_fail(&write(&dir, "disagree.las", &b));
    assert!(matches!(e, IoError::Corrupt { .. }) && e.to_string().contains("disagree"), "legacy 1000 vs 5000: {e}");
    b[107..111].copy_from_slice(&5000u32.to_le_bytes());
    let e = both_fail(&write(&dir, "lie.las", &b));
    assert!(matches!(e, IoError::CountMismatch { declared: 5000, found: 1000 }), "{e}");
    // an absurd count must not allocate
    b[107..111].copy_from_slice(&0u32.to_le_bytes());
    b[247..255].copy_from_slice(&u64::MAX.to_le_bytes());
    let e = both_fail(&write(&dir, "huge.las", &b));
    assert!(matches!(e, IoError::CountMismatch { declared: u64::MAX, found: 1000 }), "{e}");
    // LAZ
    let p = dir.join("a.laz");
    write_las(&p, &cloud, None, true).unwrap();
    let mut b = std::fs::read(&p).unwrap();
    b[107..111].copy_from_slice(&5000u32.to_le_bytes());
    b[247..255].copy_from_slice(&5000u64.to_le_bytes());
    let e = both_fail(&write(&dir, "lie.laz", &b));
    assert!(matches!(e, IoError::CountMismatch { declared: 5000, .. } | IoError::Corrupt { .. }), "{e}");
    // PLY binary and ascii
    let p = dir.join("a.ply");
    write_ply(&p, &cloud, true).unwrap();
    let b = std::fs::read(&p).unwrap();
    let text = String::from_utf8_lossy(&b).replacen("element vertex 1000", "element vertex 1001", 1);
    let lie = write(&dir, "lie.ply", &[text.as_bytes()].concat());
    let lie_bytes = std::fs::read(&lie).unwrap();
    assert!(lie_bytes.len() > b.len() - 10, "header rewrite kept the body");
    let mut body = b.clone();
    let at = b.windows(19).position(|w| w == b"element vertex 1000").unwrap();
    body.splice(at..at + 19, b"element vertex 1001".iter().copied());
    let e = both_fail(&write(&dir, "lie.ply", &body));
    assert!(matches!(e, IoError::CountMismatch { declared: 1001, found: 1000 }), "{e}");
    let e = both_fail(&write(&dir, "lie_a.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n"));
    assert!(matches!(e, IoError::CountMismatch { declared: 3, found: 2 }), "{e}");
    // PCD
    let e = both_fail(&write(&dir, "lie.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 1\nDATA binary\n\0\0\0\0\0\0\0\0\0\0\0\0"));
    assert!(matches!(e, IoError::CountMismatch { declared: 3, found: 1 }), "{e}");
    let e = both_fail(&write(&dir, "lie_a.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 1\nDATA ascii\n1 2 3\n"));
    assert!(matches!(e, IoError::CountMismatch { declared: 3, found: 1 }), "{e}");
    let e = both_fail(&write(&dir, "wh.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\n"));
    assert!(matches!(e, IoError::Corrupt { .. }), "{e}");
}

#[test]
fn truncated_ply_and_pcd() {
    let dir = tmp_dir("bad-trunc");
    let cloud = synthetic(100);
    let p = dir.join("a.ply");
    write_ply(&p, &cloud, true).unwrap();
    let b = std::fs::read(&p).unwrap();
    let e = both_fail(&write(&dir, "t.ply", &b[..b.len() - 5]));
    assert!(matches!(e, IoError::CountMismatch { declared: 100, found: 99 }), "{e}");
    let e = both_fail(&write(&dir, "h.ply", &b[..30]));
    assert!(matches!(e, IoError::Truncated { .. }), "{e}");
    // faces after the vertices, cut in the faces: still caught (the scan reads the whole body)
    let mut f = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    f.extend_from_slice(&[0u8; 12]);
    f.extend_from_slice(&[3, 0, 0, 0, 0, 0, 0, 0, 0]);
    let e = both_fail(&write(&dir, "tf.ply", &f));
    assert!(matches!(e, IoError::Truncated { .. }), "{e}");
    let pcd = b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nDATA binary_compressed\n\x10\0\0\0\x18\0\0\0\x05";
    let e = both_fail(&write(&dir, "t.pcd", pcd));
    assert!(matches!(e, IoError::Truncated { .. }), "{e}");
}

#[test]
fn non_finite_coordinates() {
    let dir = tmp_dir("bad-nan");
    let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in [1.0f32, 2.0, 3.0, 4.0, f32::NAN, 6.0, 7.0, 8.0, 9.0] {
        ply.extend_from_slice(&v.to_le_bytes());
    }
    let e = both_fail(&write(&dir, "nan.ply", &ply));
    assert!(matches!(e, IoError::NonFinite { index: 1 }), "{e}");
    let e = both_fail(&write(&dir, "nan.xyz", b"1 2 3\n4 5 6\n7 inf 9\n"));
    assert!(matches!(e, IoError::NonFinite { index: 2 }), "{e}");
    let e = both_fail(&write(&dir, "nan.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nDATA ascii\nnan nan nan\n1 2 3\n"));
    assert!(matches!(e, IoError::NonFinite { index: 0 }), "{e}");
    let e = both_fail(&write(&dir, "nan_a.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\nNaN 0 0\n"));
    assert!(matches!(e, IoError::NonFinite { index: 0 }), "{e}");
}

#[test]
fn unknown_empty_and_garbage() {
    let dir = tmp_dir("bad-misc");
    assert!(matches!(both_fail(&write(&dir, "e.las", b"")), IoError::Empty));
    assert!(matches!(both_fail(&write(&dir, "u.las", b"PK\x03\x04 this is a zip")), IoError::UnknownFormat));
    assert!(matches!(both_fail(&write(&dir, "u2", &[0xffu8; 4096])), IoError::UnknownFormat));
    assert!(matches!(both_fail(&write(&dir, "text", b"hello world\nthis is prose\n")), IoError::UnknownFormat));
    // garbage after a valid ascii PLY header
    let e = both_fail(&write(&dir, "g.ply", b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x01\x02garbage here\n"));
    assert!(matches!(e, IoError::Corrupt { .. }), "{e}");
    // garbage after a valid binary PLY header: too few bytes for the vertices
    let e = both_fail(&write(&dir, "g2.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\ngarbage"));
    assert!(matches!(e, IoError::CountMismatch { declared: 2, found: 0 }), "{e}");
    let e = both_fail(&write(&dir, "nov.ply", b"ply\nformat ascii 1.0\nelement face 0\nend_header\n"));
    assert!(e.to_string().contains("vertex"), "{e}");
    // a missing file is our problem, not the input's
    let e = scan(&dir.join("missing.las")).unwrap_err();
    assert!(matches!(e, IoError::Io(_)) && !e.is_bad_input());
}

#[test]
fn las_header_fields_out_of_range() {
    let dir = tmp_dir("bad-hdr");
    let p = dir.join("a.las");
    write_las(&p, &synthetic(10), None, false).unwrap();
    let good = std::fs::read(&p).unwrap();
    let edit = |at: usize, bytes: &[u8]| {
        let mut b = good.clone();
        b[at..at + bytes.len()].copy_from_slice(bytes);
        b
    };
    for (what, b) in [
        ("scale 0", edit(131, &0f64.to_le_bytes())),
        ("scale NaN", edit(139, &f64::NAN.to_le_bytes())),
        ("offset inf", edit(155, &f64::INFINITY.to_le_bytes())),
        ("record length too small", edit(105, &10u16.to_le_bytes())),
        ("offset to points inside header", edit(96, &100u32.to_le_bytes())),
        ("VLR count past the points", edit(100, &1000u32.to_le_bytes())),
    ] {
        let e = both_fail(&write(&dir, "h.las", &b));
        assert!(matches!(e, IoError::Corrupt { .. }), "{what}: {e}");
    }
    let e = both_fail(&write(&dir, "v.las", &edit(24, &[2, 0])));
    assert!(matches!(e, IoError::Unsupported(_)), "{e}");
    let e = both_fail(&write(&dir, "f.las", &edit(104, &[11])));
    assert!(matches!(e, IoError::Unsupported(_)), "{e}");
}
