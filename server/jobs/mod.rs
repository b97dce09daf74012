//! Background work on stored clouds (the LAZ copy now; site-frame conversion and level-of-detail tiles
//! later), run by a few workers off the async executor.
//!
//! The queue is in memory, but the truth is in the database: a cloud whose work is `pending` or
//! `running` when the server stops is queued again at the next start-up, so no work is silently lost.

pub mod registration_work;
pub mod registrations;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use tokio::sync::mpsc;

use crate::files::DataDir;
use crate::metrics::Metrics;
use crate::storage::Db;
use crate::storage::clouds::{self, WorkState};

/// One unit of background work.
#[derive(Debug)]
enum Job {
    LazCopy { cloud_id: String },
}

/// Handle to enqueue work (cheap to clone).
#[derive(Debug, Clone)]
pub struct Jobs {
    tx: mpsc::UnboundedSender<Job>,
}

impl Jobs {
    /// Starts `workers` workers; they stop when every `Jobs` handle is dropped.
    pub fn start(db: Db, files: DataDir, metrics: Arc<Metrics>, workers: usize, worker_exe: Option<PathBuf>) -> Jobs {
        let (tx, rx) = mpsc::unbounded_channel::<Job>();
        let rx = Arc::new(tokio::sync::Mutex::new(rx));
        for _ in 0..workers {
            let (rx, db, files, metrics, exe) = (rx.clone(), db.clone(), files.clone(), metrics.clone(), worker_exe.clone());
            tokio::spawn(async move {
                loop {
                    let job = { rx.lock().await.recv().await };
                    let Some(job) = job else { break };
                    metrics.jobs_running.fetch_add(1, Ordering::Relaxed);
                    let ok = run(&db, &files, exe.as_deref(), job).await;
                    metrics.jobs_running.fetch_sub(1, Ordering::Relaxed);
                    let counter = if ok { &metrics.jobs_succeeded } else { &metrics.jobs_failed };
                    counter.fetch_add(1, Ordering::Relaxed);
                }
            });
        }
        Jobs { tx }
    }

    /// Queues the LAZ copy of a cloud.
    pub fn enqueue_laz_copy(&self, cloud_id: String) {
        let _ = self.tx.send(Job::LazCopy { cloud_id });
    }

    /// Queues again whatever the database says is unfinished (at start-up).
    pub async fn resume(&self, db: &Db) -> Result<usize, crate::storage::StorageError> {
        let unfinished = clouds::unfinished_laz(db).await?;
        let n = unfinished.len();
        for c in unfinished {
            self.enqueue_laz_copy(c.id);
        }
        Ok(n)
    }
}

async fn run(db: &Db, files: &DataDir, exe: Option<&Path>, job: Job) -> bool {
    match job {
        Job::LazCopy { cloud_id } => laz_copy(db, files, exe, &cloud_id).await,
    }
}

/// Converts the original into `cloud.laz` (written under a temporary name, then renamed, so a reader
/// never sees half a file), and records the outcome.
async fn laz_copy(db: &Db, files: &DataDir, exe: Option<&Path>, cloud_id: &str) -> bool {
    let original = match clouds_original(db, files, cloud_id).await {
        Some(p) => p,
        None => return true, // deleted meanwhile: nothing to do
    };
    if clouds::set_laz_state(db, cloud_id, WorkState::Running, None, None).await.is_err() {
        return false;
    }
    let dst = files.laz_path(cloud_id);
    let tmp = dst.with_extension("laz.part");
    let started = std::time::Instant::now();
    let exe = exe.map(Path::to_path_buf);
    let outcome = tokio::task::spawn_blocking({
        let (tmp, dst) = (tmp.clone(), dst.clone());
        move || -> Result<u64, String> {
            match exe {
                Some(exe) => convert_in_child(&exe, &original, &tmp)?,
                None => {
                    sitetwin_registration::io::convert_to_laz(&original, &tmp, &mut |_, _| {}).map_err(|e| e.to_string())?;
                }
            }
            std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| e.to_string())?;
            std::fs::rename(&tmp, &dst).map_err(|e| e.to_string())?;
            std::fs::metadata(&dst).map(|m| m.len()).map_err(|e| e.to_string())
        }
    })
    .await
    .unwrap_or_else(|e| Err(format!("the conversion crashed: {e}")));
    match outcome {
        Ok(bytes) => {
            tracing::info!(cloud = %cloud_id, bytes, seconds = started.elapsed().as_secs_f64(), "LAZ copy ready");
            clouds::set_laz_state(db, cloud_id, WorkState::Ready, None, Some(bytes as i64)).await.is_ok()
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            tracing::warn!(cloud = %cloud_id, error = %e, "LAZ copy failed");
            let _ = clouds::set_laz_state(db, cloud_id, WorkState::Failed, Some(&e), None).await;
            false
        }
    }
}

async fn clouds_original(db: &Db, files: &DataDir, cloud_id: &str) -> Option<std::path::PathBuf> {
    let row = clouds::get_by_id(db, cloud_id).await.ok()??;
    Some(files.cloud_dir(cloud_id).join(row.file_name))
}

/// Runs `sitetwin convert SRC DST` and turns its exit into a reason a person can read.
fn convert_in_child(exe: &Path, src: &Path, dst: &Path) -> Result<(), String> {
    let out = std::process::Command::new(exe)
        .arg("convert")
        .arg(src)
        .arg(dst)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("cannot start the converter {}: {e}", exe.display()))?;
    if out.status.success() {
        return Ok(());
    }
    let _ = std::fs::remove_file(dst);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim();
    let reason = last.strip_prefix("sitetwin: ").unwrap_or(last);
    Err(match out.status.code() {
        Some(_) if !reason.is_empty() => reason.to_string(),
        Some(code) => format!("the converter failed (exit {code})"),
        None => "the decoder crashed on this file (it is probably corrupt); the original is kept as uploaded".to_string(),
    })
}
