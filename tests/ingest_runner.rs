//! A site's live pipeline (`ingest::runner`) driven by the synthetic site through an in-memory
//! source: it must place people as well as the offline `fuse` path does on the same frames, pick up
//! after a restart from its ingest log without repeating or skipping steps, and survive a camera
//! that restarts its frame count. The stored history it revises is the offline smoother's, and the
//! live steps are those of a runner without smoothing.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use sitetwin::ingest::{IncomingFrame, LiveCamera, LiveMap, RunnerConfig, SiteSource, SiteState, StoredObject, runner};
use sitetwin::storage::ingest::{LoggedFrame, ReplayCursor};
use sitetwin::synth::{Scale, SynthConfig, generate};
use sitetwin::twin::{Changes, FusedStep, PipelineOutput};
use sitetwin_registration::geodesy::Geodetic;
use sitetwin_registration::io::read_file;
use sitetwin_tracking::camera::CamerasFile;
use sitetwin_tracking::io::objects::{self, FusedObject, ObjectSource, ObjectsLine};
use sitetwin_tracking::io::{FrameDetections, jsonl};
use sitetwin_tracking::metrics3d::{Eval3dConfig, evaluate};
use sitetwin_tracking::multiview::{CameraFrame, CameraSetup, Method, PipelineConfig, SitePipeline};
use sitetwin_tracking::surface::{SurfaceConfig, SurfaceMap};

struct Scenario {
    dir: PathBuf,
    cameras: Vec<LiveCamera>,
    map: Arc<SurfaceMap>,
    /// (camera id, frame, line) in file order.
    frames: Vec<(String, FrameDetections, String)>,
    truth: Vec<ObjectsLine>,
}

fn scenario() -> &'static Scenario {
    static S: OnceLock<Scenario> = OnceLock::new();
    S.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ingest-runner-seed2");
        let mut cfg = SynthConfig::for_scale(Scale::Small);
        cfg.seed = 2;
        generate(&cfg, &dir, true).expect("generate");
        let file = CamerasFile::parse(&std::fs::read_to_string(dir.join("cameras.json")).unwrap(), "cameras.json").unwrap();
        let cameras = file
            .cameras
            .iter()
            .map(|rec| LiveCamera {
                id: format!("cam_{}", rec.id),
                setup: CameraSetup {
                    name: rec.id.clone(),
                    camera: rec.camera().unwrap().expect("synthetic cameras carry extrinsics"),
                    homography: None,
                    tracker: None,
                },
                revision: 1,
            })
            .collect();
        let (cloud, _) = read_file(&dir.join("map.laz")).unwrap();
        let map = Arc::new(SurfaceMap::build(&cloud.points, SurfaceConfig::default()).unwrap());
        let text = std::fs::read_to_string(dir.join("detections.jsonl")).unwrap();
        let parsed = jsonl::parse_all(&text, "detections.jsonl").unwrap();
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        let frames = parsed.into_iter().zip(lines).map(|((cam, f), l)| (format!("cam_{cam}"), f, l.to_string())).collect();
        let truth = objects::parse(&std::fs::read_to_string(dir.join("truth.jsonl")).unwrap(), "truth.jsonl").unwrap();
        Scenario { dir, cameras, map, frames, truth }
    })
}

/// The server's view of the site, in memory: what the runner reads.
struct MemorySource {
    cameras: Mutex<Vec<LiveCamera>>,
    map: Arc<SurfaceMap>,
    log: Mutex<Vec<LoggedFrame>>,
    last_stored_us: Mutex<Option<i64>>,
    stored: Mutex<Vec<Arc<FusedStep>>>,
}

impl SiteSource for MemorySource {
    fn site(&self, _: &str) -> Result<SiteState, String> {
        Ok(SiteState::Origin(Geodetic { lat: 38.88, lon: -76.56, h: 0.0 }))
    }
    fn cameras(&self, _: &str) -> Result<Vec<LiveCamera>, String> {
        Ok(self.cameras.lock().unwrap().clone())
    }
    fn map(&self, _: &str) -> Result<Option<LiveMap>, String> {
        Ok(Some(LiveMap { version: 1, surface: self.map.clone() }))
    }
    fn last_stored_us(&self, _: &str) -> Result<Option<i64>, String> {
        Ok(*self.last_stored_us.lock().unwrap())
    }
    fn stored_at(&self, _: &str, t_us: i64) -> Result<Vec<StoredObject>, String> {
        let stored = self.stored.lock().unwrap();
        Ok(stored
            .iter()
            .filter(|s| s.t_micros() == t_us)
            .flat_map(|s| s.objects.iter())
            .map(|o| StoredObject { id: o.id.clone(), class: o.class.clone(), position: o.position })
            .collect())
    }
    fn replay(&self, _: &str, from_us: i64, after: Option<&ReplayCursor>, limit: usize) -> Result<Vec<LoggedFrame>, String> {
        let mut rows: Vec<LoggedFrame> = self.log.lock().unwrap().iter().filter(|f| f.t_us >= from_us).cloned().collect();
        rows.sort_by(|a, b| (a.t_us, &a.camera_id, a.frame).cmp(&(b.t_us, &b.camera_id, b.frame)));
        if let Some(c) = after {
            rows.retain(|f| (f.t_us, &f.camera_id, f.frame) > (c.t_us, &c.camera_id, c.frame));
        }
        rows.truncate(limit);
        Ok(rows)
    }
}

fn source(s: &Scenario) -> Arc<MemorySource> {
    Arc::new(MemorySource {
        cameras: Mutex::new(s.cameras.clone()),
        map: s.map.clone(),
        log: Mutex::new(Vec::new()),
        last_stored_us: Mutex::new(None),
        stored: Mutex::new(Vec::new()),
    })
}

fn logged(camera: &str, f: &FrameDetections, line: &str) -> LoggedFrame {
    LoggedFrame {
        site_id: "site_test".into(),
        camera_id: camera.into(),
        frame: f.frame,
        t_us: (f.t.unwrap() * 1e6).round() as i64,
        line: line.into(),
    }
}

/// What a runner emitted, in order: its live steps, and the smoothed revisions of them.
struct Emitted {
    live: Vec<Arc<FusedStep>>,
    smoothed: Vec<Arc<FusedStep>>,
    /// The frame rate the runner settled on.
    fps: Option<f64>,
}

/// Runs a runner over `frames` (logging each first, as the server does) in batches of `batch`
/// frames and returns what it emitted once it has been idle for a while.
async fn run_all(src: Arc<MemorySource>, frames: &[(String, FrameDetections, String)], config: RunnerConfig, batch: usize) -> Emitted {
    let changes = Changes::default();
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel(1 << 16);
    let handle = runner::spawn("site_test".into(), src.clone(), changes.watch("site_test"), config, out_tx);
    for chunk in frames.chunks(batch) {
        src.log.lock().unwrap().extend(chunk.iter().map(|(c, f, l)| logged(c, f, l)));
        let batch = chunk.iter().map(|(c, f, _)| IncomingFrame { camera_id: c.clone(), frame: f.clone() }).collect();
        handle.send(batch).await.unwrap();
    }
    let mut out = Emitted { live: Vec::new(), smoothed: Vec::new(), fps: None };
    // The runner flushes its re-ordering window once the input pauses, and revises the steps its
    // smoother holds once the input has been quiet for the lag (2 s).
    while let Ok(Some(step)) = tokio::time::timeout(std::time::Duration::from_secs(4), out_rx.recv()).await {
        match step {
            PipelineOutput::Live(s) => out.live.push(s),
            PipelineOutput::Smoothed(s) => out.smoothed.push(s),
        }
    }
    out.fps = handle.status.lock().unwrap().fps;
    drop(handle);
    out
}

/// Runs a runner over `frames` in batches of 50 and returns its live steps.
async fn run(src: Arc<MemorySource>, frames: &[(String, FrameDetections, String)], config: RunnerConfig) -> Vec<Arc<FusedStep>> {
    run_all(src, frames, config, 50).await.live
}

/// The stored steps once the revisions are applied as the store applies them (a revision changes
/// only a position stored under its object and time), and how many positions no revision reached.
fn revised(stored: &[Arc<FusedStep>], revisions: &[Arc<FusedStep>]) -> (Vec<Arc<FusedStep>>, usize) {
    let mut by_key: HashMap<(String, i64), [[f64; 3]; 3]> = HashMap::new();
    for r in revisions {
        for o in &r.objects {
            by_key.insert((o.id.clone(), r.t_micros()), [o.position, o.wgs84, o.velocity]);
        }
    }
    let mut untouched = 0;
    let steps = stored
        .iter()
        .map(|s| {
            let mut s = (**s).clone();
            let t_us = s.t_micros();
            for o in &mut s.objects {
                match by_key.get(&(o.id.clone(), t_us)) {
                    Some([p, g, v]) => (o.position, o.wgs84, o.velocity) = (*p, *g, *v),
                    None => untouched += 1,
                }
            }
            Arc::new(s)
        })
        .collect();
    (steps, untouched)
}

/// The frames in time order with their times as the ingest log keeps them (µs), so a frame fused
/// live and one replayed from the log are the same frame.
fn as_logged(frames: &[(String, FrameDetections, String)]) -> Vec<(String, FrameDetections, String)> {
    let mut out: Vec<_> = frames
        .iter()
        .map(|(c, f, l)| {
            let mut f = f.clone();
            f.t = f.t.map(|t| (t * 1e6).round() / 1e6);
            (c.clone(), f, l.clone())
        })
        .collect();
    out.sort_by(|a, b| a.1.t.unwrap().total_cmp(&b.1.t.unwrap()));
    out
}

/// Each step's time and its objects' positions, in order (ids aside: every run draws its own).
fn positions(steps: &[Arc<FusedStep>]) -> Vec<(i64, Vec<[f64; 3]>)> {
    steps.iter().map(|s| (s.t_micros(), s.objects.iter().map(|o| o.position).collect())).collect()
}

fn as_lines(steps: &[Arc<FusedStep>]) -> Vec<ObjectsLine> {
    steps
        .iter()
        .map(|s| ObjectsLine {
            t: s.t,
            objects: s
                .objects
                .iter()
                .map(|o| FusedObject {
                    id: o.id.clone(),
                    class: o.class.clone(),
                    position: o.position,
                    covariance: Some(o.covariance),
                    velocity: Some(o.velocity),
                    method: o.method.clone(),
                    predicted: o.predicted,
                    degraded: o.degraded,
                    sources: o.sources.iter().map(|r| ObjectSource { camera: r.camera.clone(), track: r.track }).collect(),
                })
                .collect(),
        })
        .collect()
}

fn score(lines: &[ObjectsLine]) -> (f64, f64) {
    let cfg = Eval3dConfig { class: Some("person".into()), ..Eval3dConfig::default() };
    let r = evaluate(&scenario().truth, lines, &cfg).unwrap();
    (r.ate.mean, r.identity.idf1)
}

/// The offline path on the same frames (what `sitetwin fuse` does).
fn offline(s: &Scenario) -> Vec<ObjectsLine> {
    let index: HashMap<&str, usize> = s.cameras.iter().enumerate().map(|(i, c)| (c.id.as_str(), i)).collect();
    let mut p =
        SitePipeline::new(s.cameras.iter().map(|c| c.setup.clone()).collect(), Some(s.map.clone()), PipelineConfig::new(Method::Raymarch, 10.0))
            .unwrap();
    let mut steps = Vec::new();
    for (cam, f, _) in &s.frames {
        steps.extend(p.push(CameraFrame { camera: index[cam.as_str()], frame: f.frame, t: f.t.unwrap(), detections: f.detections.clone(), motion: f.motion }).unwrap());
    }
    steps.extend(p.finish().unwrap());
    steps
        .iter()
        .map(|st| ObjectsLine {
            t: st.t,
            objects: st
                .objects
                .iter()
                .map(|o| FusedObject::at(o.id.to_string(), o.class.clone(), [o.position.x, o.position.y, o.position.z], o.method))
                .collect(),
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_pipeline_places_people_as_well_as_offline_fuse() {
    let s = scenario();
    let steps = run(source(s), &s.frames, RunnerConfig::default()).await;
    assert!(!steps.is_empty());
    assert!(steps.windows(2).all(|w| w[0].t < w[1].t), "steps strictly in time order");
    assert!(steps.iter().all(|st| st.map_version == Some(1)));
    let ids: std::collections::HashSet<&str> = steps.iter().flat_map(|st| st.objects.iter().map(|o| o.id.as_str())).collect();
    assert!(ids.iter().all(|id| id.starts_with("obj_")));
    let (ate, idf1) = score(&as_lines(&steps));
    let (ate_off, idf1_off) = score(&offline(s));
    eprintln!("live: ATE {ate:.3} m, IDF1 {idf1:.3}; offline fuse: ATE {ate_off:.3} m, IDF1 {idf1_off:.3} ({})", s.dir.display());
    assert!(ate <= ate_off + 0.03, "live ATE {ate} vs offline {ate_off}");
    assert!(idf1 >= idf1_off - 0.05, "live IDF1 {idf1} vs offline {idf1_off}");
    // WGS84 agrees with the site frame at the origin's scale (1e-5° is about a metre).
    let o = &steps[steps.len() / 2].objects[0];
    assert!((o.wgs84[0] - 38.88).abs() < 0.01 && (o.wgs84[1] + 76.56).abs() < 0.01);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_runner_replays_its_log_and_continues_without_gaps_or_repeats() {
    let s = scenario();
    let cut = s.frames.len() / 2;
    let src = source(s);
    let first = run(src.clone(), &s.frames[..cut], RunnerConfig::default()).await;
    let stored_until = first.last().unwrap().t_micros();
    // The server died after storing `first`; a new runner starts from the log.
    *src.last_stored_us.lock().unwrap() = Some(stored_until);
    *src.stored.lock().unwrap() = first.clone();
    let second = run(src.clone(), &s.frames[cut..], RunnerConfig::default()).await;
    assert!(second.first().unwrap().t_micros() > stored_until, "no step is emitted twice");
    let all: Vec<Arc<FusedStep>> = first.iter().chain(&second).cloned().collect();
    assert!(all.windows(2).all(|w| w[0].t < w[1].t));
    let gaps = all.windows(2).filter(|w| w[1].t - w[0].t > 0.15).count();
    assert_eq!(gaps, 0, "steps every 0.1 s across the restart");
    let (ate, idf1) = score(&as_lines(&all));
    let (ate_once, idf1_once) = score(&as_lines(&run(source(s), &s.frames, RunnerConfig::default()).await));
    eprintln!("across a restart: ATE {ate:.3} m, IDF1 {idf1:.3}; uninterrupted ATE {ate_once:.3} m, IDF1 {idf1_once:.3}");
    assert!(ate <= ate_once + 0.03);
    // The replayed objects took their stored ids back: identities survive the restart.
    assert!(idf1 >= idf1_once - 0.05, "IDF1 {idf1} across the restart vs {idf1_once}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_camera_that_restarts_its_frame_count_keeps_being_fused() {
    let s = scenario();
    let cam = &s.cameras[0].id;
    // From half way, cam 0 counts frames from 0 again.
    let half_t = s.frames[s.frames.len() / 2].1.t.unwrap();
    let frames: Vec<_> = s
        .frames
        .iter()
        .map(|(c, f, l)| {
            let mut f = f.clone();
            if c == cam && f.t.unwrap() >= half_t {
                f.frame -= (half_t * 10.0).round() as u64 - 1;
            }
            (c.clone(), f, l.clone())
        })
        .collect();
    let steps = run(source(s), &frames, RunnerConfig::default()).await;
    let late_sources = steps
        .iter()
        .filter(|st| st.t > half_t + 2.0)
        .flat_map(|st| st.objects.iter())
        .flat_map(|o| &o.sources)
        .filter(|r| &r.camera_id == cam)
        .count();
    let mut per_camera = std::collections::BTreeMap::new();
    for r in steps.iter().filter(|st| st.t > half_t + 2.0).flat_map(|st| st.objects.iter()).flat_map(|o| &o.sources) {
        *per_camera.entry(r.camera.clone()).or_insert(0) += 1;
    }
    assert!(late_sources > 0, "camera 0 ({cam}) still contributes after its restart: {per_camera:?}, {} steps after", steps.iter().filter(|st| st.t > half_t).count());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_long_pause_in_the_input_skips_the_ticks_in_between() {
    let s = scenario();
    // Half way the cameras go quiet for ten minutes, then carry on (frame numbers too).
    let half_t = s.frames[s.frames.len() / 2].1.t.unwrap();
    let frames: Vec<_> = s
        .frames
        .iter()
        .map(|(c, f, l)| {
            let mut f = f.clone();
            if f.t.unwrap() >= half_t {
                f.t = Some(f.t.unwrap() + 600.0);
                f.frame += 6000;
            }
            (c.clone(), f, l.clone())
        })
        .collect();
    let steps = run(source(s), &frames, RunnerConfig::default()).await;
    let in_gap = steps.iter().filter(|st| st.t > half_t + 5.5 && st.t < half_t + 599.0).count();
    assert_eq!(in_gap, 0, "no steps for the ticks of the pause beyond the fill limit");
    let first_after = steps.iter().find(|st| st.t >= half_t + 600.0).expect("steps resume after the pause");
    assert!(!first_after.objects.is_empty() || steps.iter().any(|st| st.t > half_t + 601.0 && !st.objects.is_empty()));
    assert!(steps.len() < 300, "{} steps for 20 s of frames and a 5 s fill", steps.len());
}

/// The runner's own pipeline settings at `fps`, smoothed as offline `fuse` smooths, over `frames`
/// in order: what the stored history should be once every revision is in.
fn smoothed_offline(s: &Scenario, frames: &[(String, FrameDetections, String)], fps: f64) -> Vec<(i64, Vec<[f64; 3]>)> {
    let index: HashMap<&str, usize> = s.cameras.iter().enumerate().map(|(i, c)| (c.id.as_str(), i)).collect();
    let mut config = RunnerConfig::default().pipeline_config(fps);
    config.smoothing_lag = RunnerConfig::default().smoothing_lag;
    let mut p = SitePipeline::new(s.cameras.iter().map(|c| c.setup.clone()).collect(), Some(s.map.clone()), config).unwrap();
    let mut steps = Vec::new();
    for (cam, f, _) in frames {
        steps.extend(p.push(CameraFrame { camera: index[cam.as_str()], frame: f.frame, t: f.t.unwrap(), detections: f.detections.clone(), motion: f.motion }).unwrap());
    }
    steps.extend(p.finish().unwrap());
    steps.iter().map(|st| ((st.t * 1e6).round() as i64, st.objects.iter().map(|o| [o.position.x, o.position.y, o.position.z]).collect())).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stored_history_is_the_offline_smoothed_one_and_the_live_steps_stay_filtered() {
    let s = scenario();
    let frames = as_logged(&s.frames);
    // One batch: the runner sees no pause before the end, so the runs can be compared bit for bit.
    let filtered = run_all(source(s), &frames, RunnerConfig { smoothing_lag: None, ..RunnerConfig::default() }, frames.len()).await;
    assert!(filtered.smoothed.is_empty(), "no revisions without a smoothing lag");
    let smoothed = run_all(source(s), &frames, RunnerConfig::default(), frames.len()).await;
    assert_eq!(positions(&smoothed.live), positions(&filtered.live), "the live steps are those of a runner without smoothing");

    let (history, untouched) = revised(&smoothed.live, &smoothed.smoothed);
    assert_eq!(untouched, 0, "every stored position was revised, the last seconds' too (the idle flush)");
    assert!(smoothed.smoothed.iter().all(|r| r.t_micros() <= smoothed.live.last().unwrap().t_micros()), "revisions name stored steps only");
    let want = smoothed_offline(s, &frames, smoothed.fps.unwrap());
    let got = positions(&history);
    assert_eq!(got.len(), want.len());
    for ((t, a), (t_off, b)) in got.iter().zip(&want) {
        assert_eq!((t, a.len()), (t_off, b.len()));
        for (p, q) in a.iter().zip(b) {
            assert!((0..3).all(|i| (p[i] - q[i]).abs() < 1e-9), "at {t}: stored {p:?}, offline smoothed {q:?}");
        }
    }
    let (ate_live, _) = score(&as_lines(&smoothed.live));
    let (ate, idf1) = score(&as_lines(&history));
    eprintln!("stored history ATE {ate:.3} m (IDF1 {idf1:.3}); live steps ATE {ate_live:.3} m; {} revisions", smoothed.smoothed.len());
    assert!(ate < ate_live - 0.005, "smoothed history ATE {ate} vs live {ate_live}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_re_smooths_the_held_steps_as_an_uninterrupted_run_does() {
    let s = scenario();
    let frames = as_logged(&s.frames);
    let cut = frames.len() / 2;
    let once = run_all(source(s), &frames, RunnerConfig::default(), frames.len()).await;
    let (once, _) = revised(&once.live, &once.smoothed);

    let src = source(s);
    let first = run_all(src.clone(), &frames[..cut], RunnerConfig::default(), cut).await;
    let (stored, _) = revised(&first.live, &first.smoothed);
    let stored_until = stored.last().unwrap().t_micros();
    // The server stopped after storing `first` and its revisions (those of the last seconds made
    // with the frames up to the stop only); a new runner replays the log, then the frames go on.
    *src.last_stored_us.lock().unwrap() = Some(stored_until);
    *src.stored.lock().unwrap() = stored.clone();
    let second = run_all(src.clone(), &frames[cut..], RunnerConfig::default(), frames.len() - cut).await;
    let all: Vec<Arc<FusedStep>> = first.live.iter().chain(&second.live).cloned().collect();
    let revisions: Vec<Arc<FusedStep>> = first.smoothed.iter().chain(&second.smoothed).cloned().collect();
    let (restarted, untouched) = revised(&all, &revisions);
    assert_eq!(untouched, 0, "every position stored across the restart is smoothed");
    let lag_us = (RunnerConfig::default().smoothing_lag.unwrap() * 1e6) as i64;
    let warmup_us = (RunnerConfig::default().warmup * 1e6) as i64;
    assert!(second.smoothed.iter().any(|r| r.t_micros() <= stored_until), "the steps held at the stop were revised after it");
    assert!(warmup_us > 2 * lag_us && second.smoothed.iter().all(|r| r.t_micros() > stored_until - 2 * lag_us), "only the steps that may have been held at the stop are revised again");

    // The steps held at the stop, against the uninterrupted run: each object matched to the
    // nearest one of its step there (ids differ between runs).
    let gap = |steps: &[Arc<FusedStep>]| -> (f64, usize) {
        let (mut sum, mut n) = (0.0, 0);
        for st in steps.iter().filter(|st| st.t_micros() > stored_until - lag_us && st.t_micros() <= stored_until) {
            let Some(other) = once.iter().find(|o| o.t_micros() == st.t_micros()) else { continue };
            for o in &st.objects {
                let d = other.objects.iter().map(|p| (0..3).map(|i| (p.position[i] - o.position[i]).powi(2)).sum::<f64>().sqrt()).fold(f64::INFINITY, f64::min);
                if d < 1.0 {
                    sum += d;
                    n += 1;
                }
            }
        }
        (sum / n.max(1) as f64, n)
    };
    let (before, n_before) = gap(&stored);
    let (after, n_after) = gap(&restarted);
    eprintln!("held steps at the stop: {before:.4} m from the uninterrupted history before the restart ({n_before} positions), {after:.4} m after ({n_after})");
    assert!(n_after > 0 && after < 0.5 * before, "the restart re-smoothed the held steps with the frames after it: {after} vs {before} m");
    let (ate, _) = score(&as_lines(&restarted));
    let (ate_once, _) = score(&as_lines(&once));
    assert!(ate <= ate_once + 0.01, "history across the restart ATE {ate} vs uninterrupted {ate_once}");
}
