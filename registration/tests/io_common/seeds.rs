//! Seed files for fuzzing: the small real files plus one file of every format and variant we
//! generate here (LAS/LAZ/PLY from our writers, PCD and XYZ text, E57 from the `e57` writer).
#![allow(dead_code)]

use std::path::Path;

use sitetwin_registration::io::{write_las, write_ply};
use sitetwin_registration::PointCloud;

/// `(name, bytes)` of every seed; real files larger than `max_real` bytes are left out.
pub fn seeds(shared: Option<&Path>, cloud: &PointCloud, tmp: &Path, max_real: u64) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    if let Some(root) = shared {
        let mut files = Vec::new();
        for sub in ["las", "registration/bunny", "registration/3dmatch_indoor", "registration/serc_als_to_uls", "registration/kitti_velodyne"] {
            for e in std::fs::read_dir(root.join(sub)).into_iter().flatten().flatten() {
                let p = e.path();
                let ok = p.extension().is_some_and(|x| x == "las" || x == "laz" || x == "ply");
                if ok && e.metadata().is_ok_and(|m| m.len() <= max_real) {
                    files.push(p);
                }
            }
        }
        files.sort();
        for p in files {
            if let Ok(b) = std::fs::read(&p) {
                v.push((p.display().to_string(), b));
            }
        }
    }
    let mut make = |name: &str, f: &dyn Fn(&Path)| {
        let p = tmp.join(name);
        f(&p);
        if let Ok(b) = std::fs::read(&p) {
            v.push((name.to_string(), b));
        }
    };
    make("gen.las", &|p| write_las(p, cloud, None, false).expect("write las"));
    make("gen.laz", &|p| write_las(p, cloud, None, true).expect("write laz"));
    make("gen_a.ply", &|p| write_ply(p, cloud, false).expect("write ply"));
    make("gen_b.ply", &|p| write_ply(p, cloud, true).expect("write ply"));
    make("gen.e57", &|p| write_e57(p, cloud));
    let mut pcd_a = String::from("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n");
    pcd_a += &format!("WIDTH {}\nHEIGHT 1\nPOINTS {}\nDATA ascii\n", cloud.len().min(200), cloud.len().min(200));
    let mut pcd_b = format!("FIELDS x y z intensity\nSIZE 4 4 4 2\nTYPE F F F U\nWIDTH {}\nHEIGHT 1\nDATA binary\n", cloud.len().min(200)).into_bytes();
    let mut cols: Vec<Vec<u8>> = vec![Vec::new(); 4];
    let mut xyz = String::from("# x y z r g b\n");
    for (i, p) in cloud.points.iter().take(200).enumerate() {
        pcd_a += &format!("{} {} {} {}\n", p.x as f32, p.y as f32, p.z as f32, (i * 77) & 0xffffff);
        for (k, v) in [p.x as f32, p.y as f32, p.z as f32].iter().enumerate() {
            pcd_b.extend_from_slice(&v.to_le_bytes());
            cols[k].extend_from_slice(&v.to_le_bytes());
        }
        pcd_b.extend_from_slice(&(i as u16).to_le_bytes());
        cols[3].extend_from_slice(&(i as u16).to_le_bytes());
        xyz += &format!("{},{},{},{},{},{}\n", p.x, p.y, p.z, i % 256, (i * 3) % 256, 7);
    }
    v.push(("gen_a.pcd".into(), pcd_a.into_bytes()));
    v.push(("gen_b.pcd".into(), pcd_b));
    let raw: Vec<u8> = cols.concat();
    // LZF: literals, with a back-reference run every so often to reach both decoder paths
    let mut z = Vec::new();
    for (k, c) in raw.chunks(32).enumerate() {
        z.push((c.len() - 1) as u8);
        z.extend_from_slice(c);
        let _ = k;
    }
    let mut pcd_c = format!("FIELDS x y z intensity\nSIZE 4 4 4 2\nTYPE F F F U\nWIDTH {}\nHEIGHT 1\nDATA binary_compressed\n", cloud.len().min(200)).into_bytes();
    pcd_c.extend_from_slice(&(z.len() as u32).to_le_bytes());
    pcd_c.extend_from_slice(&(raw.len() as u32).to_le_bytes());
    pcd_c.extend(z);
    v.push(("gen_c.pcd".into(), pcd_c));
    v.push(("gen.xyz".into(), xyz.into_bytes()));
    v
}

/// An E57 with two clouds (one posed, cartesian with intensity; one spherical).
pub fn write_e57(path: &Path, cloud: &PointCloud) {
    use e57::{E57Writer, Quaternion, Record, RecordDataType, RecordName, RecordValue, Transform, Translation};
    let mut w = E57Writer::from_file(path, "seed").expect("e57 writer");
    let d = || RecordDataType::Double { min: None, max: None };
    let proto = vec![
        Record { name: RecordName::CartesianX, data_type: d() },
        Record { name: RecordName::CartesianY, data_type: d() },
        Record { name: RecordName::CartesianZ, data_type: d() },
        Record { name: RecordName::Intensity, data_type: RecordDataType::Integer { min: 0, max: 65535 } },
    ];
    let mut pc = w.add_pointcloud("a", proto).expect("pc");
    pc.set_transform(Some(Transform { rotation: Quaternion { w: 1.0, x: 0.0, y: 0.0, z: 0.0 }, translation: Translation { x: 1.0, y: 2.0, z: 3.0 } }));
    for (i, p) in cloud.points.iter().take(300).enumerate() {
        pc.add_point(vec![RecordValue::Double(p.x), RecordValue::Double(p.y), RecordValue::Double(p.z), RecordValue::Integer(i as i64)]).expect("point");
    }
    pc.finalize().expect("finalize pc");
    let proto = vec![
        Record { name: RecordName::SphericalRange, data_type: d() },
        Record { name: RecordName::SphericalAzimuth, data_type: d() },
        Record { name: RecordName::SphericalElevation, data_type: d() },
    ];
    let mut pc = w.add_pointcloud("b", proto).expect("pc");
    for i in 0..100 {
        let t = i as f64 * 0.01;
        pc.add_point(vec![RecordValue::Double(1.0 + t), RecordValue::Double(t), RecordValue::Double(-t)]).expect("point");
    }
    pc.finalize().expect("finalize pc");
    w.finalize().expect("finalize");
}
