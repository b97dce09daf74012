//! `sitetwin eval-3d` and `sitetwin wildtrack` as a user runs them: table and JSON output, exit 2
//! with one line on bad input, and the importer's files read back by our own readers.

mod common;

use std::process::Command;

use common::tempdir::TempDir;

fn sitetwin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sitetwin"))
}

const TRUTH: &str = r#"{"t":0,"objects":[{"id":"a","class":"person","position":[0,0,0],"method":"truth"}]}
{"t":1,"objects":[{"id":"a","class":"person","position":[1,0,0],"method":"truth"}]}
"#;
const OBJECTS: &str = r#"{"t":0.5,"objects":[{"id":"7","class":"person","position":[0.5,0.3,0],"method":"raymarch"}]}
{"t":1,"objects":[{"id":"7","class":"person","position":[1,0.3,0],"method":"raymarch","predicted":true}]}
"#;

#[test]
fn eval_3d_prints_a_table_and_stable_json_and_refuses_bad_files() {
    let dir = TempDir::new("eval3d-cli");
    let (t, o) = (dir.path().join("truth.jsonl"), dir.path().join("objects.jsonl"));
    std::fs::write(&t, TRUTH).unwrap();
    std::fs::write(&o, OBJECTS).unwrap();
    let out = sitetwin().args(["eval-3d", "--truth"]).arg(&t).arg("--objects").arg(&o).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("MOTA 100.0") && text.contains("mean   0.300"), "{text}");

    let out = sitetwin().args(["eval-3d", "--json", "--gate", "0.5", "--truth"]).arg(&t).arg("--objects").arg(&o).output().unwrap();
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["gate"], 0.5);
    assert_eq!(j["counts"]["steps"], 2);
    assert_eq!(j["counts"]["predicted_hypotheses"], 1);
    assert!((j["ate"]["mean"].as_f64().unwrap() - 0.3).abs() < 1e-9);
    assert!((j["path"]["mean"].as_f64().unwrap() - 0.3).abs() < 1e-9);
    assert_eq!(j["identity"]["idf1"], 1.0);
    assert_eq!(j["ate_predicted"]["count"], 1);
    assert!(j["ate_degraded"]["mean"].is_null());

    let out = sitetwin().args(["eval-3d", "--truth"]).arg(&t).arg("--objects").arg(&o).args(["--class", "truck"]).output().unwrap();
    assert!(out.status.success(), "an unknown class is just nothing to score");

    let bad = dir.path().join("bad.jsonl");
    for (content, gate) in [("{\"t\":1,\"objects\":[{\"id\":\"a\"}]}\n", "1"), ("", "1"), (TRUTH, "NaN"), (TRUTH, "-1")] {
        std::fs::write(&bad, content).unwrap();
        let out = sitetwin().args(["eval-3d", &format!("--gate={gate}"), "--truth"]).arg(&bad).arg("--objects").arg(&o).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{content:?} gate {gate}");
        assert_eq!(String::from_utf8_lossy(&out.stderr).trim().lines().count(), 1);
    }
    let out = sitetwin().args(["eval-3d", "--truth"]).arg(dir.path().join("missing")).arg("--objects").arg(&o).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn wildtrack_writes_files_our_readers_accept() {
    let data = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/wildtrack");
    if !data.join("annotations_positions").is_dir() {
        eprintln!("NOTICE: no WILDTRACK data at {}; skipping", data.display());
        return;
    }
    let out_dir = TempDir::new("wildtrack-cli");
    let out = sitetwin()
        .args(["wildtrack", "--drop", "0.2", "--jitter", "5", "--seed", "1", "--map-spacing", "0.25", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(out_dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    let p = out_dir.path();
    let cams = sitetwin_tracking::camera::CamerasFile::parse(&std::fs::read_to_string(p.join("cameras.json")).unwrap(), "cameras.json").unwrap();
    assert_eq!(cams.cameras.len(), 7);
    let dets = std::fs::read_to_string(p.join("detections.jsonl")).unwrap();
    let one = sitetwin_tracking::io::jsonl::parse(&dets, "detections.jsonl", Some("IDIAP3")).unwrap();
    assert_eq!(one.len(), 200);
    let truth = sitetwin_tracking::io::objects::parse(&std::fs::read_to_string(p.join("truth.jsonl")).unwrap(), "truth.jsonl").unwrap();
    assert_eq!(truth.len(), 200);
    let (map, _) = sitetwin_registration::io::read_file(&p.join("map.ply")).unwrap();
    assert!(map.len() > 10_000);
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["settings"]["drop"], 0.2);
    assert_eq!(manifest["calibration_check"].as_array().unwrap().len(), 7);
    // The truth scores perfectly against itself.
    let out = sitetwin().args(["eval-3d", "--truth"]).arg(p.join("truth.jsonl")).arg("--objects").arg(p.join("truth.jsonl")).arg("--json").output().unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((j["identity"]["mota"].as_f64(), j["ate"]["max"].as_f64()), (Some(1.0), Some(0.0)));

    let bad = TempDir::new("wildtrack-bad");
    let out = sitetwin().args(["wildtrack", "--data"]).arg(bad.path()).arg("--out").arg(bad.path().join("o")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&out.stderr).trim().lines().count(), 1);
}
