//! FPFH against Open3D 0.20 on a known configuration (fixture recorded by
//! `scripts/reg_record_fpfh.py`: points on an analytic surface with analytic normals).

use nalgebra::{Point3, Vector3};
use sitetwin_registration::features::{compute_fpfh, FpfhParams};
use sitetwin_registration::search::{KdTree, Neighbourhoods};

#[test]
fn fpfh_matches_open3d() {
    let text = include_str!("fixtures/fpfh_open3d.txt");
    let (mut pts, mut nrm, mut want) = (Vec::new(), Vec::new(), Vec::new());
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), 39);
        pts.push(Point3::new(v[0], v[1], v[2]));
        nrm.push(Vector3::new(v[3], v[4], v[5]));
        want.push(v[6..].to_vec());
    }
    assert_eq!(pts.len(), 120);
    let params = FpfhParams { radius: 0.45, max_nn: 30 };
    // Neighbours from the column grid (the pipeline's search) and from the k-d tree.
    let grid = Neighbourhoods::new(&pts, params.radius, params.max_nn).unwrap();
    let tree = Neighbourhoods::from_tree(&pts, &KdTree::new(&pts), params.radius, params.max_nn);
    for (search, neighbourhoods) in [("grid", grid), ("tree", tree)] {
        let got = compute_fpfh(&pts, &nrm, &neighbourhoods, &params).unwrap();
        assert_eq!(got.len(), want.len());
        let mut worst = 0.0f64;
        for (g, w) in got.iter().zip(&want) {
            for (a, b) in g.iter().zip(w) {
                worst = worst.max((*a as f64 - b).abs());
            }
        }
        // Open3D prints 6 significant digits; bins are in [0, 200].
        assert!(worst < 1e-3, "{search}: largest bin difference from Open3D: {worst}");
    }
}
