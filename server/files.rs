//! The data directory's layout for cloud files, and the clean-up that keeps it consistent with the
//! database after a crash.
//!
//! ```text
//! DATA_DIR/sitetwin.db            (SQLite, when embedded)
//! DATA_DIR/tmp/                   uploads in flight; emptied at start-up
//! DATA_DIR/clouds/<cloud id>/     original.<ext> (the file as uploaded), cloud.laz (derived)
//! DATA_DIR/maps/<site id>/        v<N>.laz, v<N>.lod<k>.bin (site map versions; written once)
//! ```
//! A cloud's directory is put in place before its database row is written and removed after the row
//! is deleted, so a crash can leave an orphaned directory but never a row without its file; start-up
//! removes the orphans.

use std::collections::HashSet;
use std::io;
use std::path::{Path, PathBuf};

/// Paths inside the data directory.
#[derive(Debug, Clone)]
pub struct DataDir {
    root: PathBuf,
}

impl DataDir {
    /// Creates the directory tree if needed.
    pub fn open(root: impl Into<PathBuf>) -> io::Result<DataDir> {
        let d = DataDir { root: root.into() };
        std::fs::create_dir_all(d.tmp_dir())?;
        std::fs::create_dir_all(d.root.join("clouds"))?;
        Ok(d)
    }

    /// The data directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where uploads are received.
    pub fn tmp_dir(&self) -> PathBuf {
        self.root.join("tmp")
    }

    /// A cloud's directory.
    pub fn cloud_dir(&self, cloud_id: &str) -> PathBuf {
        self.root.join("clouds").join(cloud_id)
    }

    /// A site's map versions (`v<N>.laz`, `v<N>.lod<k>.bin`).
    pub fn map_dir(&self, site_id: &str) -> PathBuf {
        self.root.join("maps").join(site_id)
    }

    /// The LAZ copy of a cloud.
    pub fn laz_path(&self, cloud_id: &str) -> PathBuf {
        self.cloud_dir(cloud_id).join("cloud.laz")
    }

    /// Removes leftovers of interrupted work: everything in `tmp/`, and cloud directories the database
    /// does not know. Returns how many entries were removed.
    pub fn sweep(&self, known_clouds: &HashSet<String>) -> io::Result<usize> {
        let mut removed = 0;
        for entry in std::fs::read_dir(self.tmp_dir())? {
            let p = entry?.path();
            let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
            if r.is_ok() {
                removed += 1;
            }
        }
        for entry in std::fs::read_dir(self.root.join("clouds"))? {
            let entry = entry?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if !known_clouds.contains(&name) && std::fs::remove_dir_all(entry.path()).is_ok() {
                tracing::warn!(cloud = %name, "removed an orphaned cloud directory left by an interrupted upload or delete");
                removed += 1;
            }
        }
        Ok(removed)
    }
}

/// Flushes a directory entry to disk so a rename into it survives a crash.
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}
