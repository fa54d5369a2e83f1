//! One service per state directory: `flowtwin serve` holds an advisory lock on
//! `STATE_DIR/serve.lock` for its whole life. A second service on the same directory would publish
//! every measurement twice, leave a retained `offline` while the first runs and write the same totals
//! files from two processes (material lost when one overwrites the other), so it stops at once,
//! naming the holder. The lock is the kernel's (`flock`): it ends with the process, however it ends,
//! and a stale file from a killed service locks nothing.
//!
//! Taking the lock also proves the directory writable (the holder's pid is written and synced),
//! before anything else starts.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The lock file's name in the state directory.
pub const LOCK_FILE: &str = "serve.lock";

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "{}: the state directory is in use by another flowtwin serve ({holder}); stop it first, \
         or give this one its own state_dir (`flowtwin serve --check` checks a site file without starting it)",
        dir.display()
    )]
    Held { dir: PathBuf, holder: String },
    #[error("{}: the state directory cannot be written: {source}", path.display())]
    NotWritable {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The held lock: released when dropped (or when the process ends).
#[derive(Debug)]
pub struct StateLock {
    _file: File,
    path: PathBuf,
}

impl StateLock {
    /// Creates `dir` if needed and takes its lock, writing this process's pid into it.
    pub fn acquire(dir: &Path) -> Result<StateLock, LockError> {
        let path = dir.join(LOCK_FILE);
        let not_writable = |source| LockError::NotWritable {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(|e| LockError::NotWritable {
            path: dir.to_owned(),
            source: e,
        })?;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(not_writable)?;
        // `serve --check` may hold a shared lock for a moment to see who holds it: wait that out once.
        let mut locked = file.try_lock();
        if matches!(locked, Err(TryLockError::WouldBlock)) {
            std::thread::sleep(std::time::Duration::from_millis(100));
            locked = file.try_lock();
        }
        match locked {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                return Err(LockError::Held {
                    dir: dir.to_owned(),
                    holder: holder(&mut file),
                });
            }
            Err(TryLockError::Error(e)) => return Err(not_writable(e)),
        }
        let pid = format!("pid {}\n", std::process::id());
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(pid.as_bytes()))
            .and_then(|()| file.sync_all())
            .map_err(not_writable)?;
        Ok(StateLock { _file: file, path })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Who holds `dir`'s lock now (`None`: nobody).
    pub fn holder_of(dir: &Path) -> Option<String> {
        let mut file = File::open(dir.join(LOCK_FILE)).ok()?;
        match file.try_lock_shared() {
            Ok(()) => None,
            Err(TryLockError::WouldBlock) => Some(holder(&mut file)),
            Err(TryLockError::Error(_)) => None,
        }
    }
}

/// The holder as its lock file names it.
fn holder(file: &mut File) -> String {
    let mut text = String::new();
    let _ = file.read_to_string(&mut text);
    match text.trim() {
        "" => "its pid is not written yet".into(),
        t => t.chars().take(40).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_with_the_first_ones_pid_until_it_lets_go() {
        let dir = tempfile::tempdir().expect("tmp");
        let state = dir.path().join("state");
        let first = StateLock::acquire(&state).expect("the first takes it");
        let pid = format!("pid {}", std::process::id());
        assert_eq!(StateLock::holder_of(&state).as_deref(), Some(pid.as_str()));
        // flock locks belong to the open file: a second open in this process is refused too.
        match StateLock::acquire(&state) {
            Err(LockError::Held { holder, .. }) => assert_eq!(holder, pid),
            other => panic!("a second holder: {other:?}"),
        }
        drop(first);
        assert_eq!(StateLock::holder_of(&state), None);
        let again = StateLock::acquire(&state).expect("free again");
        assert!(again.path().ends_with(LOCK_FILE));
    }

    #[test]
    fn a_directory_that_cannot_be_written_is_refused() {
        let dir = tempfile::tempdir().expect("tmp");
        // A file where the directory should be: nothing can be created under it, even as root.
        let blocked = dir.path().join("state");
        std::fs::write(&blocked, "not a directory").expect("file");
        match StateLock::acquire(&blocked) {
            Err(LockError::NotWritable { .. }) => {}
            other => panic!("{other:?}"),
        }
    }
}
