//! One writer per checkpoint: a lock file next to it, held while a run may write it.
//!
//! The lock is an operating-system file lock (`File::try_lock`) on `.<name>.lock` in the
//! checkpoint's directory, so it goes away with the process that held it, however it ended: a
//! lock file left by a killed process is taken over at once. While holding it, a writer removes
//! the temporary files (`.<name>.tmp-<pid>`) that a killed writer of the same checkpoint left.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::CheckpointError;

/// Exclusive hold on a checkpoint path. While it lives, no other `CheckpointLock` on the same
/// path can be taken, in this process or another: [`CheckpointLock::acquire`] fails with
/// [`CheckpointError::Locked`]. [`crate::PolicyNet::save`] takes one for the duration of the
/// write; a run that writes a checkpoint at its end (`cavenav train`) should take one when it
/// starts, so that a second run on the same output fails before it trains, and save with
/// [`crate::PolicyNet::save_locked`]. Dropping it removes the lock file.
#[derive(Debug)]
pub struct CheckpointLock {
    path: PathBuf,
    lock_path: PathBuf,
    file: File,
}

/// Attempts at taking a lock file that another process removed in between.
const ATTEMPTS: usize = 8;

impl CheckpointLock {
    /// Takes the lock of the checkpoint `path` (which need not exist yet), then removes stale
    /// temporary files of that checkpoint.
    ///
    /// Errors: [`CheckpointError::Locked`] when another holder has it (naming its process id
    /// when the lock file tells it); [`CheckpointError::Io`] when the lock file cannot be made.
    pub fn acquire(path: impl AsRef<Path>) -> Result<Self, CheckpointError> {
        let path = path.as_ref().to_path_buf();
        let io = |error| CheckpointError::Io { path: path.clone(), error };
        let name = path.file_name().ok_or_else(|| io(std::io::Error::other("the path names no file")))?;
        let lock_path = path.with_file_name(format!(".{}.lock", name.to_string_lossy()));
        let lock_io = |error| CheckpointError::Io { path: lock_path.clone(), error };
        for _ in 0..ATTEMPTS {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&lock_path)
                .map_err(lock_io)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let mut text = String::new();
                    let _ = file.take(32).read_to_string(&mut text);
                    let holder = text.trim().parse().ok();
                    return Err(CheckpointError::Locked { path, lock: lock_path, holder });
                }
                Err(fs::TryLockError::Error(e)) => return Err(lock_io(e)),
            }
            // Between our open and our lock the holder may have removed the file: then the
            // lock is on a file nobody else will look at. Take the one at the path instead.
            if !cavenav_core::same_file(&file, &lock_path) {
                continue;
            }
            file.set_len(0).and_then(|()| writeln!(file, "{}", std::process::id())).map_err(lock_io)?;
            let lock = Self { path, lock_path, file };
            lock.remove_stale_temporaries()?;
            return Ok(lock);
        }
        Err(lock_io(std::io::Error::other("the lock file kept disappearing")))
    }

    /// The checkpoint path this lock holds.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary-file prefix of this checkpoint's writes.
    pub(crate) fn temporary_prefix(&self) -> String {
        let name = self.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        format!(".{name}.tmp-")
    }

    /// Removes `.<name>.tmp-*` files: with the lock held, no live process is writing them.
    fn remove_stale_temporaries(&self) -> Result<(), CheckpointError> {
        let dir = match self.path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let io = |error| CheckpointError::Io { path: dir.to_path_buf(), error };
        let prefix = self.temporary_prefix();
        for entry in fs::read_dir(dir).map_err(io)? {
            let entry = entry.map_err(io)?;
            if entry.file_name().to_string_lossy().starts_with(&prefix) {
                let stale = entry.path();
                tracing::info!("removing {}, left by a writer that did not finish", stale.display());
                fs::remove_file(&stale).map_err(|error| CheckpointError::Io { path: stale.clone(), error })?;
            }
        }
        Ok(())
    }
}

impl Drop for CheckpointLock {
    fn drop(&mut self) {
        // Removed while still locked; a process that opened it meanwhile sees that it is no
        // longer the file at the path (`same_file`) and takes a new one.
        let _ = fs::remove_file(&self.lock_path);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_until_the_first_lets_go() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.safetensors");
        let first = CheckpointLock::acquire(&path).unwrap();
        assert_eq!(first.path(), path);
        let err = CheckpointLock::acquire(&path).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, CheckpointError::Locked { holder: Some(pid), .. } if pid == std::process::id()), "{msg}");
        assert!(msg.contains("p.safetensors") && msg.contains(&std::process::id().to_string()), "{msg}");
        // Another checkpoint in the same directory is free.
        drop(CheckpointLock::acquire(dir.path().join("q.safetensors")).unwrap());
        drop(first);
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0, "the lock files are gone");
        drop(CheckpointLock::acquire(&path).unwrap());
    }

    #[test]
    fn a_lock_file_left_behind_is_taken_over_and_stale_temporaries_go() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.safetensors");
        fs::write(dir.path().join(".p.safetensors.lock"), "99999999\n").unwrap();
        fs::write(dir.path().join(".p.safetensors.tmp-4242"), vec![0u8; 1000]).unwrap();
        fs::write(dir.path().join(".q.safetensors.tmp-4242"), b"another checkpoint's").unwrap();
        let lock = CheckpointLock::acquire(&path).unwrap();
        assert!(!dir.path().join(".p.safetensors.tmp-4242").exists());
        assert!(dir.path().join(".q.safetensors.tmp-4242").exists());
        let pid = fs::read_to_string(dir.path().join(".p.safetensors.lock")).unwrap();
        assert_eq!(pid.trim(), std::process::id().to_string());
        drop(lock);
    }
}
