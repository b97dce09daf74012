//! Receiving a large request body onto disk: never whole in memory, hashed on the way, limited in size.
//!
//! The async side only gathers frames into ~4 MiB blocks; a blocking thread hashes and writes them
//! (SHA-256 and `write` are CPU and disk work that must not stall the executor). A bounded channel of
//! four blocks caps the memory an upload can use at ~16 MiB, whatever its size, and gives TCP
//! back-pressure to a client that sends faster than the disk writes.

use std::io::Write;
use std::path::{Path, PathBuf};

use axum::body::Body;
use bytes::{Bytes, BytesMut};
use http_body_util::BodyExt;
use sha2::{Digest, Sha256};
use sitetwin_registration::io::{Format, sniff};

use super::error::ApiError;

const BLOCK: usize = 4 << 20;
/// Bytes needed before the format can be recognised (or refused early).
const SNIFF_BYTES: usize = 64 << 10;

/// A body safely on disk.
#[derive(Debug)]
pub struct Received {
    /// The temporary file (the caller moves or removes it).
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// SHA-256, hex.
    pub sha256: String,
    /// The format recognised from its first bytes.
    pub format: Format,
}

/// Removes a temporary file when dropped unless disarmed: every early return cleans up.
pub struct TempFile {
    path: Option<PathBuf>,
}

impl TempFile {
    /// Guards `path`.
    pub fn new(path: PathBuf) -> Self {
        TempFile { path: Some(path) }
    }
    /// Keeps the file.
    pub fn keep(mut self) -> PathBuf {
        self.path.take().unwrap_or_default()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if let Some(p) = self.path.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Streams `body` into a new file in `dir`, refusing it once it passes `limit` bytes or when its first
/// bytes are no format we read. The file is fsynced before this returns. On error the file is gone.
pub async fn receive(body: Body, dir: &Path, limit: u64, counter: &std::sync::atomic::AtomicU64) -> Result<(Received, TempFile), ApiError> {
    let path = dir.join(format!("{}.upload", crate::ids::new_id("up")));
    let file = std::fs::File::create(&path).map_err(ApiError::internal)?;
    let guard = TempFile::new(path.clone());
    let (tx, rx) = tokio::sync::mpsc::channel::<Bytes>(4);
    let writer = tokio::task::spawn_blocking(move || write_blocks(file, rx));

    let mut body = body;
    let mut pending = BytesMut::with_capacity(BLOCK);
    let mut total: u64 = 0;
    let mut format: Option<Format> = None;
    let outcome: Result<(), ApiError> = async {
        while let Some(frame) = body.frame().await {
            let frame = frame.map_err(|e| ApiError::bad_request(format!("the upload was interrupted: {e}")))?;
            let Ok(data) = frame.into_data() else { continue };
            total += data.len() as u64;
            counter.fetch_add(data.len() as u64, std::sync::atomic::Ordering::Relaxed);
            if total > limit {
                return Err(ApiError::too_large(format!(
                    "the upload is larger than this server's limit of {limit} bytes (--max-upload-bytes)"
                )));
            }
            pending.extend_from_slice(&data);
            if format.is_none() && pending.len() >= SNIFF_BYTES {
                format = Some(recognise(&pending)?);
            }
            if pending.len() >= BLOCK {
                let block = pending.split().freeze();
                pending.reserve(BLOCK);
                if tx.send(block).await.is_err() {
                    return Err(ApiError::internal("the upload writer stopped"));
                }
            }
        }
        if format.is_none() {
            format = Some(recognise(&pending)?);
        }
        if !pending.is_empty() && tx.send(pending.split().freeze()).await.is_err() {
            return Err(ApiError::internal("the upload writer stopped"));
        }
        Ok(())
    }
    .await;
    drop(tx);
    let written = writer.await.map_err(ApiError::internal)?;
    outcome?;
    let (bytes, sha256) = written.map_err(|e| ApiError::internal(format!("writing the upload to disk: {e}")))?;
    if bytes == 0 {
        return Err(ApiError::unprocessable("the request body is empty: send the cloud file as the body"));
    }
    let format = format.ok_or_else(|| ApiError::internal("format not recognised"))?;
    Ok((Received { path, bytes, sha256, format }, guard))
}

fn recognise(head: &[u8]) -> Result<Format, ApiError> {
    if head.is_empty() {
        return Err(ApiError::unprocessable("the request body is empty: send the cloud file as the body"));
    }
    sniff(head).ok_or_else(|| {
        ApiError::unsupported_media(
            "the body is not a point-cloud format sitetwin reads (LAS/LAZ 1.0–1.4, PLY, PCD, E57, XYZ text); \
             send the file's bytes unchanged, e.g. `curl --data-binary @scan.laz`",
        )
    })
}

fn write_blocks(mut file: std::fs::File, mut rx: tokio::sync::mpsc::Receiver<Bytes>) -> std::io::Result<(u64, String)> {
    let mut hasher = Sha256::new();
    let mut n = 0u64;
    while let Some(block) = rx.blocking_recv() {
        hasher.update(&block);
        file.write_all(&block)?;
        n += block.len() as u64;
    }
    file.sync_all()?;
    Ok((n, crate::ids::to_hex(&hasher.finalize())))
}
