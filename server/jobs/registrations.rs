//! Running registration jobs: at most `registration_workers` at a time, each in a child
//! `sitetwin registration-worker` (or in-process when no worker executable is configured), with
//! progress fanned out to websocket listeners and persisted, cancellation that kills the child, and
//! recovery after a restart.
//!
//! Restart rule: at start-up a `queued` job is queued again; a `running` job was interrupted, so it
//! is restarted from scratch if it has been started fewer than [`MAX_ATTEMPTS`] times and marked
//! `failed` with a reason saying so otherwise. No job is left `running` without a worker.
//!
//! On success the source cloud gets a placement: the target's placement composed with the found
//! transform (a cloud with a CRS and no stored placement is placed by its CRS alone).

use std::collections::HashMap;
use std::io::BufRead;
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::Matrix4;
use tokio::sync::{Semaphore, broadcast, mpsc};

use super::registration_work::{WorkError, WorkOutcome, WorkSpec, execute};
use crate::files::DataDir;
use crate::storage::placements::{self, PlacementRow};
use crate::storage::registrations::{self as store, JobState, RegistrationRow};
use crate::storage::{Db, StorageError, clouds, sites};

/// A `running` job found at start-up is restarted until it has been started this many times.
pub const MAX_ATTEMPTS: i64 = 2;

/// Progress is written to the database at most this often (every event goes to listeners).
const PERSIST_EVERY: Duration = Duration::from_millis(500);

/// What listeners of a job hear.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The pipeline advanced.
    Progress {
        /// Stage name.
        stage: String,
        /// Overall fraction done, 0..1.
        progress: f64,
    },
    /// The job reached a terminal state (read it from the database).
    Finished,
}

#[derive(Default)]
struct Cancel {
    requested: AtomicBool,
    child: Mutex<Option<Arc<Mutex<Child>>>>,
}

impl Cancel {
    fn request(&self) {
        self.requested.store(true, Ordering::SeqCst);
        if let Some(c) = self.child.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            let _ = c.lock().unwrap_or_else(|e| e.into_inner()).kill();
        }
    }

    fn attach(&self, child: Arc<Mutex<Child>>) {
        let mut slot = self.child.lock().unwrap_or_else(|e| e.into_inner());
        if self.requested.load(Ordering::SeqCst) {
            let _ = child.lock().unwrap_or_else(|e| e.into_inner()).kill();
        }
        *slot = Some(child);
    }

    fn is_requested(&self) -> bool {
        self.requested.load(Ordering::SeqCst)
    }
}

struct Live {
    events: broadcast::Sender<Event>,
    cancel: Cancel,
}

/// The registration job runner (one per server, shared through `AppState`).
pub struct Registrations {
    db: Db,
    files: DataDir,
    exe: Option<PathBuf>,
    permits: Arc<Semaphore>,
    live: Mutex<HashMap<String, Arc<Live>>>,
    maps: Option<Arc<crate::map::SiteMaps>>,
}

/// How a cancel request ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CancelOutcome {
    /// The job was queued or running and is now cancelled (a running child was killed).
    Cancelled,
    /// The job had already finished.
    AlreadyFinished,
}

impl Registrations {
    /// A runner allowing `workers` concurrent jobs; `exe` is the `sitetwin` binary for child workers;
    /// `maps` (when given) gets a build request each time a job places a cloud.
    pub fn new(db: Db, files: DataDir, exe: Option<PathBuf>, workers: usize, maps: Option<Arc<crate::map::SiteMaps>>) -> Arc<Registrations> {
        let permits = Arc::new(Semaphore::new(workers.max(1)));
        Arc::new(Registrations { db, files, exe, permits, live: Mutex::new(HashMap::new()), maps })
    }

    fn live_map(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<Live>>> {
        self.live.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Starts working on a queued job (it waits for a free worker).
    pub fn submit(self: &Arc<Self>, job_id: String) {
        let live = Arc::new(Live { events: broadcast::channel(256).0, cancel: Cancel::default() });
        self.live_map().insert(job_id.clone(), live.clone());
        let this = self.clone();
        tokio::spawn(async move {
            this.run(&job_id, &live).await;
            let _ = live.events.send(Event::Finished);
            this.live_map().remove(&job_id);
        });
    }

    /// Listens to a job this server is working on; `None` when it is not (it is finished, or
    /// belongs to no one).
    pub fn subscribe(&self, job_id: &str) -> Option<broadcast::Receiver<Event>> {
        self.live_map().get(job_id).map(|l| l.events.subscribe())
    }

    /// Cancels a queued or running job: the state is written first, then the child is killed.
    pub async fn cancel(&self, job_id: &str, detail: &str) -> Result<CancelOutcome, StorageError> {
        if !store::finish(&self.db, job_id, JobState::Cancelled, Some(detail), None).await? {
            return Ok(CancelOutcome::AlreadyFinished);
        }
        let live = self.live_map().get(job_id).cloned();
        if let Some(live) = live {
            live.cancel.request();
            let _ = live.events.send(Event::Finished);
        }
        Ok(CancelOutcome::Cancelled)
    }

    /// True when jobs run in a child process (a cancel then really stops the computation).
    pub fn in_child(&self) -> bool {
        self.exe.is_some()
    }

    /// Recovers after a restart (see the module docs): returns (queued again, marked failed).
    pub async fn resume(self: &Arc<Self>) -> Result<(usize, usize), StorageError> {
        let (mut again, mut failed) = (0, 0);
        for job in store::unfinished(&self.db).await? {
            if job.state == JobState::Running {
                if job.attempts >= MAX_ATTEMPTS {
                    let reason = format!(
                        "interrupted by a server stop during attempt {} of {MAX_ATTEMPTS}; not restarted again",
                        job.attempts
                    );
                    store::finish(&self.db, &job.id, JobState::Failed, Some(&reason), None).await?;
                    tracing::warn!(job = %job.id, attempts = job.attempts, "registration interrupted too often; failed");
                    failed += 1;
                    continue;
                }
                store::requeue(&self.db, &job.id).await?;
                tracing::info!(job = %job.id, attempts = job.attempts, "registration interrupted by a restart; starting it again");
            }
            self.submit(job.id);
            again += 1;
        }
        Ok((again, failed))
    }

    async fn run(&self, job_id: &str, live: &Arc<Live>) {
        let Ok(_permit) = self.permits.clone().acquire_owned().await else { return };
        if live.cancel.is_requested() {
            return;
        }
        match store::start(&self.db, job_id).await {
            Ok(true) => {}
            Ok(false) => return, // cancelled while queued
            Err(e) => {
                tracing::warn!(job = %job_id, error = %e, "cannot start a registration");
                return;
            }
        }
        let started = Instant::now();
        let outcome = match self.prepare(job_id).await {
            Ok((row, spec)) => self.compute(&row, spec, live).await.map(|o| (row, o)),
            Err(e) => Err(e),
        };
        if live.cancel.is_requested() {
            tracing::info!(job = %job_id, "registration cancelled");
            return;
        }
        let stored = match outcome {
            Ok((row, outcome)) => self.record(&row, outcome).await,
            Err(e) => store::finish(&self.db, job_id, JobState::Failed, Some(&e.to_string()), None).await.map(|_| ()),
        };
        if let Err(e) = stored {
            tracing::warn!(job = %job_id, error = %e, "cannot record a registration's outcome");
        }
        tracing::info!(job = %job_id, seconds = started.elapsed().as_secs_f64(), "registration finished");
    }

    /// The job's row and its worker specification.
    async fn prepare(&self, job_id: &str) -> Result<(RegistrationRow, WorkSpec), WorkError> {
        let db_err = |e: StorageError| WorkError::Failed(e.to_string());
        let row = store::get(&self.db, job_id).await.map_err(db_err)?.ok_or_else(|| WorkError::Failed("the job vanished".into()))?;
        let params: serde_json::Value = serde_json::from_str(&row.params).map_err(|e| WorkError::Failed(format!("stored parameters: {e}")))?;
        let cloud = |id: String| async move {
            let c = clouds::get_by_id(&self.db, &id).await.map_err(db_err)?;
            c.ok_or_else(|| WorkError::BadInput(format!("cloud `{id}` was deleted")))
        };
        let source = cloud(row.source_id.clone()).await?;
        let target = match &row.target_id {
            Some(t) => Some(cloud(t.clone()).await?),
            None => None,
        };
        let site = sites::get(&self.db, &row.site_id).await.map_err(db_err)?.ok_or_else(|| WorkError::BadInput("the site was deleted".into()))?;
        let path = |c: &clouds::CloudRow| self.files.cloud_dir(&c.id).join(&c.file_name);
        let spec = WorkSpec {
            kind: row.kind.clone(),
            source: path(&source),
            source_crs: source.crs.clone(),
            target: target.as_ref().map(path),
            target_crs: target.as_ref().and_then(|t| t.crs.clone()),
            origin: site.origin.map(|o| [o.lat, o.lon, o.h]),
            voxel: params["voxel"].as_f64(),
            init: serde_json::from_value(params["init"].clone()).ok(),
            prior_rot_deg: params["prior"]["rot_deg"].as_f64(),
            prior_trans_m: params["prior"]["trans_m"].as_f64(),
            thresholds: serde_json::from_value(params["thresholds"].clone()).ok(),
            cameras_csv: params["cameras_csv"].as_str().map(str::to_string),
        };
        Ok((row, spec))
    }

    /// Runs the computation off the executor, forwarding and persisting progress.
    async fn compute(&self, row: &RegistrationRow, spec: WorkSpec, live: &Arc<Live>) -> Result<WorkOutcome, WorkError> {
        let (tx, mut rx) = mpsc::unbounded_channel::<(String, f64)>();
        let exe = self.exe.clone();
        let tmp = self.files.tmp_dir();
        let job_id = row.id.clone();
        let blocking_live = live.clone();
        let handle = tokio::task::spawn_blocking(move || match exe {
            Some(exe) => run_child(&exe, &tmp, &job_id, &spec, &blocking_live.cancel, &tx),
            None => execute(&spec, &mut |stage: &str, f: f64| {
                let _ = tx.send((stage.to_string(), f));
            }),
        });
        let mut last_write: Option<(String, Instant)> = None;
        while let Some((stage, progress)) = rx.recv().await {
            let _ = live.events.send(Event::Progress { stage: stage.clone(), progress });
            let due = last_write.as_ref().is_none_or(|(s, t)| *s != stage || t.elapsed() >= PERSIST_EVERY);
            if due {
                let _ = store::set_progress(&self.db, &row.id, &stage, progress).await;
                last_write = Some((stage, Instant::now()));
            }
        }
        handle.await.unwrap_or_else(|e| Err(WorkError::Failed(format!("the registration worker crashed: {e}"))))
    }

    /// Stores a computed outcome: a trusted one succeeds and places the source; an untrusted one
    /// fails with its result kept.
    async fn record(&self, row: &RegistrationRow, outcome: WorkOutcome) -> Result<(), StorageError> {
        let mut result = outcome.result;
        if !outcome.converged {
            let status = result["status"].as_str().unwrap_or("not converged").to_string();
            let reason = format!("the registration did not converge ({status}); the source was not placed");
            store::finish(&self.db, &row.id, JobState::Failed, Some(&reason), Some(&result.to_string())).await?;
            return Ok(());
        }
        let t = Matrix4::from_fn(|r, c| outcome.transform[r][c]);
        let placement = self.placement_for(row, &t).await?;
        result["placement"] = match &placement {
            Some(p) => serde_json::json!({"by_crs": p.by_crs, "transform": placements::matrix_rows(&p.transform)}),
            None => serde_json::Value::Null,
        };
        if store::finish(&self.db, &row.id, JobState::Succeeded, None, Some(&result.to_string())).await?
            && let Some(p) = placement
        {
            placements::upsert(&self.db, &p).await?;
            if let Some(maps) = &self.maps {
                maps.request_build(&row.site_id, &format!("{} placed cloud {}", row.id, p.cloud_id)).await?;
            }
        }
        Ok(())
    }

    /// Where a succeeded job puts its source; `None` when the target is not placed itself.
    async fn placement_for(&self, row: &RegistrationRow, t: &Matrix4<f64>) -> Result<Option<PlacementRow>, StorageError> {
        let Some(source) = clouds::get_by_id(&self.db, &row.source_id).await? else { return Ok(None) };
        let base = |transform: Matrix4<f64>, by_crs: bool| PlacementRow {
            cloud_id: source.id.clone(),
            site_id: row.site_id.clone(),
            via: if row.kind == "georef" { "georef" } else { "registration" }.to_string(),
            job_id: row.id.clone(),
            by_crs,
            transform,
            updated_us: 0,
        };
        if row.kind == "georef" {
            return Ok(Some(base(*t, false)));
        }
        let Some(target_id) = &row.target_id else { return Ok(None) };
        let Some(target) = clouds::get_by_id(&self.db, target_id).await? else { return Ok(None) };
        Ok(placements::effective(&self.db, &target).await?.map(|p| base(p.transform * t, source.crs.is_some())))
    }
}

/// Runs `sitetwin registration-worker SPEC` and relays its lines (blocking).
fn run_child(
    exe: &std::path::Path,
    tmp: &std::path::Path,
    job_id: &str,
    spec: &WorkSpec,
    cancel: &Cancel,
    progress: &mpsc::UnboundedSender<(String, f64)>,
) -> Result<WorkOutcome, WorkError> {
    let spec_path = tmp.join(format!("{job_id}.spec.json"));
    let err_path = tmp.join(format!("{job_id}.stderr"));
    let text = serde_json::to_vec(spec).map_err(|e| WorkError::Failed(e.to_string()))?;
    std::fs::write(&spec_path, text).map_err(|e| WorkError::Failed(format!("cannot write the job specification: {e}")))?;
    let cleanup = || {
        let _ = std::fs::remove_file(&spec_path);
        let _ = std::fs::remove_file(&err_path);
    };
    let stderr = std::fs::File::create(&err_path).map(Stdio::from).unwrap_or_else(|_| Stdio::null());
    let spawned = std::process::Command::new(exe)
        .arg("registration-worker")
        .arg(&spec_path)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn();
    let mut child = match spawned {
        Ok(c) => c,
        Err(e) => {
            cleanup();
            return Err(WorkError::Failed(format!("cannot start the registration worker {}: {e}", exe.display())));
        }
    };
    let Some(stdout) = child.stdout.take() else {
        let _ = child.kill();
        let _ = child.wait();
        cleanup();
        return Err(WorkError::Failed("the registration worker has no output pipe".into()));
    };
    let child = Arc::new(Mutex::new(child));
    cancel.attach(child.clone());
    let mut answer: Option<Result<WorkOutcome, WorkError>> = None;
    for line in std::io::BufReader::new(stdout).lines() {
        let Ok(line) = line else { break };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else { continue };
        match v["type"].as_str() {
            Some("progress") => {
                if let (Some(stage), Some(f)) = (v["stage"].as_str(), v["progress"].as_f64()) {
                    let _ = progress.send((stage.to_string(), f));
                }
            }
            Some("outcome") => {
                answer = Some(serde_json::from_value(v).map_err(|e| WorkError::Failed(format!("unreadable worker answer: {e}"))));
            }
            Some("error") => {
                let reason = v["reason"].as_str().unwrap_or("the registration failed").to_string();
                answer = Some(Err(if v["bad_input"].as_bool() == Some(true) { WorkError::BadInput(reason) } else { WorkError::Failed(reason) }));
            }
            _ => {}
        }
    }
    let status = child.lock().unwrap_or_else(|e| e.into_inner()).wait();
    let last_stderr = std::fs::read_to_string(&err_path).ok().and_then(|s| s.lines().rev().find(|l| !l.trim().is_empty()).map(str::to_string));
    cleanup();
    match (answer, status) {
        (Some(a), _) => a,
        (None, Ok(s)) if s.code().is_none() => Err(WorkError::Failed("the registration worker was killed or crashed".into())),
        (None, s) => Err(WorkError::Failed(format!(
            "the registration worker ended without an answer ({}){}",
            s.map(|s| s.to_string()).unwrap_or_else(|e| e.to_string()),
            last_stderr.map(|l| format!(": {l}")).unwrap_or_default()
        ))),
    }
}
