//! `--cache DIR`: the passes every shard shares ([`Shared`]), stored once under
//! the SHA-256 of what produced them (the tool version, the settings, every input file's hash
//! and whether a GPU drew the RSMs). The first shard to miss takes a lock file and computes;
//! shards that miss while it holds the lock wait for its entry instead of computing it again.
//! Entries are written to a temporary name and renamed, so a reader never sees half of one.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, SystemTime};

use super::Shared;
use crate::error::{BakeError, Result};
use crate::scene::Scene;
use crate::settings::BakeSettings;

/// A lock older than this is taken to belong to a shard that died.
const STALE_LOCK: Duration = Duration::from_secs(30 * 60);

pub struct Cache {
    dir: PathBuf,
    /// The lock this process holds, removed once its entry is stored (or when it fails).
    held: Mutex<Option<PathBuf>>,
}

/// What the shared passes store, beyond the tool version: raised whenever an entry's content
/// changes meaning without the version changing (2: emitters' views record each pixel's
/// escape and cap grazing footprints, which an older entry would silently lack).
const FORMAT: u32 = 2;

/// The key of the shared passes of `scene` under `settings`.
pub fn key(scene: &Scene, settings: &BakeSettings, hardware: crate::settings::Hardware) -> String {
    let what = serde_json::json!({
        "tool": env!("CARGO_PKG_VERSION"),
        "format": FORMAT,
        "settings": settings,
        "inputs": scene.sources,
        "hardware": hardware,
    });
    crate::scene::sha256_hex(what.to_string().as_bytes())
}

impl Cache {
    pub fn new(dir: &Path) -> Result<Cache> {
        std::fs::create_dir_all(dir).map_err(|e| BakeError::output(dir, format!("cannot create the cache: {e}")))?;
        Ok(Cache {
            dir: dir.to_path_buf(),
            held: Mutex::new(None),
        })
    }

    fn entry(&self, key: &str) -> PathBuf {
        self.dir.join(format!("shared-{key}.bin"))
    }

    /// The entry for `key`; `None` when this process should compute it (and then `store` it).
    pub fn load(&self, key: &str) -> Result<Option<Shared>> {
        let entry = self.entry(key);
        let lock = self.dir.join(format!("shared-{key}.lock"));
        loop {
            if entry.exists() {
                return self.read(&entry).map(Some);
            }
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&lock) {
                Ok(_) => {
                    *self.held.lock().unwrap_or_else(|p| p.into_inner()) = Some(lock);
                    return Ok(None);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let age = std::fs::metadata(&lock)
                        .and_then(|m| m.modified())
                        .ok()
                        .and_then(|t| SystemTime::now().duration_since(t).ok());
                    if age.is_some_and(|a| a > STALE_LOCK) {
                        let _ = std::fs::remove_file(&lock);
                    } else {
                        std::thread::sleep(Duration::from_millis(100));
                    }
                }
                Err(e) => return Err(BakeError::output(&lock, format!("cannot lock the cache: {e}"))),
            }
        }
    }

    fn read(&self, entry: &Path) -> Result<Shared> {
        let bytes = std::fs::read(entry).map_err(|e| BakeError::input(entry, format!("cannot read the cache: {e}")))?;
        crate::encoding::decode(&bytes).map_err(|e| {
            BakeError::input(
                entry,
                format!("the cache entry is damaged ({e}); delete it to recompute"),
            )
        })
    }

    /// Stores `shared` under `key` and gives up the lock.
    pub fn store(&self, key: &str, shared: &Shared) -> Result<()> {
        let entry = self.entry(key);
        let bytes = crate::encoding::encode(shared)?;
        let tmp = self.dir.join(format!(".shared-{key}.{}.tmp", std::process::id()));
        std::fs::write(&tmp, &bytes).map_err(|e| BakeError::output(&tmp, e))?;
        std::fs::rename(&tmp, &entry).map_err(|e| BakeError::output(&entry, e))?;
        self.release();
        Ok(())
    }

    fn release(&self) {
        if let Some(lock) = self.held.lock().unwrap_or_else(|p| p.into_inner()).take() {
            let _ = std::fs::remove_file(lock);
        }
    }
}

impl Drop for Cache {
    fn drop(&mut self) {
        self.release();
    }
}
