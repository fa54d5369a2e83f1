//! Output files that are never left half-written.
//!
//! Each output is written to a hidden sibling (`.NAME.tmp`), locked so that a second run cannot write
//! the same file, fsynced and renamed into place when it is finished ([`OutputFile::commit`]). A run
//! that dies leaves the previous good file (or none) at the final path, and its `.NAME.tmp` behind,
//! which the next run reuses. [`check_outputs`] refuses, before the first frame, outputs that collide
//! with each other or with the input, that lie in a missing directory or have an unknown extension.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{self, Write};
use std::path::{Component, Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: another run is writing it (its lock {tmp} is held)")]
    Busy { path: PathBuf, tmp: PathBuf },
    #[error("{path}: cannot create: {}", describe(source))]
    Create { path: PathBuf, source: io::Error },
    #[error("{path}: cannot write: {}", describe(source))]
    Write { path: PathBuf, source: io::Error },
    #[error(
        "{path}: cannot finish (fsync and rename into place): {}",
        describe(source)
    )]
    Commit { path: PathBuf, source: io::Error },
    #[error("{flag} {path}: {reason}")]
    Refused {
        flag: String,
        path: PathBuf,
        reason: String,
    },
}

/// The OS's reason, naming a full disk plainly.
pub fn describe(e: &io::Error) -> String {
    if e.kind() == io::ErrorKind::StorageFull || e.raw_os_error() == Some(28) {
        "no space left on device".to_owned()
    } else {
        e.to_string()
    }
}

/// Below this much free space, a failed write is put down to a full disk.
pub const LOW_SPACE_BYTES: u64 = 16 << 20;

/// The space left to an unprivileged writer on the file system that holds `path`'s directory.
pub fn free_bytes(path: &Path) -> Option<u64> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    #[cfg(unix)]
    {
        rustix::fs::statvfs(dir)
            .ok()
            .map(|s| s.f_bavail.saturating_mul(s.f_frsize))
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        None
    }
}

/// The hidden sibling an output is written to: `dir/.NAME.tmp`.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.tmp"))
}

/// An output being written: its temporary sibling, locked, until [`OutputFile::commit`] renames it
/// into place. Dropped without a commit (an error path), the temporary file is removed.
#[derive(Debug)]
pub struct OutputFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<File>,
}

impl OutputFile {
    /// Creates (or reuses, truncated) `.NAME.tmp` beside `path` and locks it; [`OutputError::Busy`]
    /// when another run holds the lock.
    pub fn create(path: &Path) -> Result<OutputFile, OutputError> {
        let tmp = temp_path(path);
        let create = |source| OutputError::Create {
            path: path.to_owned(),
            source,
        };
        if path.is_dir() {
            return Err(create(io::Error::other("it is a directory")));
        }
        // Opened without truncating: a file another run is writing must not be touched before the
        // lock says it is ours.
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&tmp)
            .map_err(create)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                return Err(OutputError::Busy {
                    path: path.to_owned(),
                    tmp,
                });
            }
            Err(TryLockError::Error(e)) => return Err(create(e)),
        }
        file.set_len(0).map_err(create)?;
        Ok(OutputFile {
            path: path.to_owned(),
            tmp,
            file: Some(file),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where the data goes until the commit (for writers that open the file themselves).
    pub fn temp(&self) -> &Path {
        &self.tmp
    }

    /// Flushes the data to the disk and renames the file into place (then syncs the directory, so
    /// the rename survives a power cut too). Returns the file's size.
    pub fn commit(mut self) -> Result<u64, OutputError> {
        let err = |source| OutputError::Commit {
            path: self.path.clone(),
            source,
        };
        let Some(file) = self.file.take() else {
            return Err(err(io::Error::other("already finished")));
        };
        file.sync_all().map_err(err)?;
        let bytes = file.metadata().map_err(err)?.len();
        std::fs::rename(&self.tmp, &self.path).map_err(err)?;
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = File::open(dir)
        {
            // Not every file system can sync a directory; the rename is done either way.
            let _ = d.sync_all();
        }
        drop(file);
        Ok(bytes)
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match &mut self.file {
            Some(f) => f.write(buf),
            None => Err(io::Error::other("the output is finished")),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for OutputFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` through an [`OutputFile`]: the old file stays until the new one is whole.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<u64, OutputError> {
    let mut out = OutputFile::create(path)?;
    out.write_all(bytes).map_err(|source| OutputError::Write {
        path: path.to_owned(),
        source,
    })?;
    out.commit()
}

/// What an output must be called.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    Recording,
    Csv,
    Mesh,
    Toml,
}

impl OutputKind {
    fn extensions(self) -> &'static [&'static str] {
        match self {
            OutputKind::Recording => &["rrd"],
            OutputKind::Csv => &["csv"],
            OutputKind::Mesh => &["ply", "obj"],
            OutputKind::Toml => &["toml"],
        }
    }
}

/// One output a command will write: the flag that named it, the path, what it must be.
#[derive(Debug, Clone)]
pub struct PlannedOutput {
    pub flag: String,
    pub path: PathBuf,
    pub kind: OutputKind,
    /// Create a missing parent directory instead of refusing (the default `recordings/`).
    pub create_dir: bool,
}

impl PlannedOutput {
    pub fn new(flag: &str, path: &Path, kind: OutputKind) -> PlannedOutput {
        PlannedOutput {
            flag: flag.to_owned(),
            path: path.to_owned(),
            kind,
            create_dir: false,
        }
    }
}

/// `path` made absolute and free of `.` and `..`, without following links (the file may not exist).
fn normalized(path: &Path) -> PathBuf {
    let abs = if path.is_absolute() {
        path.to_owned()
    } else {
        std::env::current_dir()
            .unwrap_or_else(|_| PathBuf::from("/"))
            .join(path)
    };
    // Resolve the directory where it exists, so that two spellings of one place compare equal.
    let (dir, name) = (abs.parent().map(Path::to_owned), abs.file_name());
    let dir = dir.map(|d| std::fs::canonicalize(&d).unwrap_or(d));
    let joined = match (dir, name) {
        (Some(d), Some(n)) => d.join(n),
        _ => abs,
    };
    let mut out = PathBuf::new();
    for c in joined.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// Checks a command's outputs before its first frame: each has a known extension and a parent
/// directory (created for the default recording directory), no two are the same file, and none is one
/// of the `inputs` or lies inside `input_dir` (the frame sequence, which must not be written into).
pub fn check_outputs(
    outputs: &[PlannedOutput],
    inputs: &[&Path],
    input_dir: Option<&Path>,
) -> Result<(), OutputError> {
    let refuse = |o: &PlannedOutput, reason: String| OutputError::Refused {
        flag: o.flag.clone(),
        path: o.path.clone(),
        reason,
    };
    let inputs: Vec<PathBuf> = inputs.iter().map(|p| normalized(p)).collect();
    let input_dir = input_dir.map(|d| std::fs::canonicalize(d).unwrap_or_else(|_| normalized(d)));
    let mut seen: Vec<(PathBuf, &PlannedOutput)> = Vec::new();
    for o in outputs {
        let ext = o
            .path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let known = o.kind.extensions();
        if !ext.as_deref().is_some_and(|e| known.contains(&e)) {
            return Err(refuse(
                o,
                format!("unknown extension (expected .{})", known.join(" or .")),
            ));
        }
        if o.path.is_dir() {
            return Err(refuse(o, "is a directory".into()));
        }
        let dir = o
            .path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if !dir.is_dir() {
            if o.create_dir {
                std::fs::create_dir_all(dir).map_err(|e| {
                    refuse(
                        o,
                        format!("cannot create the directory {}: {e}", dir.display()),
                    )
                })?;
            } else {
                return Err(refuse(
                    o,
                    format!("the directory {} does not exist", dir.display()),
                ));
            }
        }
        let abs = normalized(&o.path);
        if let Some((_, other)) = seen.iter().find(|(p, _)| *p == abs) {
            return Err(refuse(o, format!("{} writes the same file", other.flag)));
        }
        if inputs.contains(&abs) {
            return Err(refuse(o, "is an input of this run".into()));
        }
        if let Some(d) = &input_dir
            && abs.starts_with(d)
        {
            return Err(refuse(
                o,
                format!(
                    "lies inside the input {}, which is not written to",
                    d.display()
                ),
            ));
        }
        seen.push((abs, o));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_commit_replaces_the_old_file_and_a_drop_keeps_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.csv");
        std::fs::write(&path, "old").unwrap();
        {
            let mut out = OutputFile::create(&path).unwrap();
            out.write_all(b"half").unwrap();
            // Not committed (an error path): the old file stays, the temporary one goes.
        }
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert!(!temp_path(&path).exists());
        let mut out = OutputFile::create(&path).unwrap();
        out.write_all(b"new").unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "old",
            "until the commit"
        );
        assert_eq!(out.commit().unwrap(), 3);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        assert!(!temp_path(&path).exists());
    }

    #[test]
    fn a_second_writer_of_one_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.rrd");
        let first = OutputFile::create(&path).unwrap();
        let second = OutputFile::create(&path).unwrap_err();
        assert!(matches!(second, OutputError::Busy { .. }), "{second}");
        assert!(second.to_string().contains("another run is writing it"));
        drop(first);
        OutputFile::create(&path).expect("free again");
    }

    #[test]
    fn outputs_are_checked_before_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let seq = dir.path().join("seq");
        std::fs::create_dir(&seq).unwrap();
        std::fs::write(seq.join("frames.csv"), "x").unwrap();
        let out = |flag: &str, p: &Path, kind| PlannedOutput::new(flag, p, kind);
        let rrd = dir.path().join("a.rrd");
        let csv = dir.path().join("a.csv");
        let ok = [
            out("--save", &rrd, OutputKind::Recording),
            out("--metrics", &csv, OutputKind::Csv),
        ];
        check_outputs(&ok, &[], Some(&seq)).expect("distinct, known, beside the input");
        let same = [
            out("--save", &rrd, OutputKind::Recording),
            out(
                "--metrics",
                &dir.path().join("./a.rrd"),
                OutputKind::Recording,
            ),
        ];
        let e = check_outputs(&same, &[], None).unwrap_err().to_string();
        assert!(e.contains("--save writes the same file"), "{e}");
        let inside = [out("--metrics", &seq.join("frames.csv"), OutputKind::Csv)];
        let e = check_outputs(&inside, &[], Some(&seq))
            .unwrap_err()
            .to_string();
        assert!(e.contains("inside the input"), "{e}");
        let belt = dir.path().join("belt.toml");
        let input = [out("--out", &belt, OutputKind::Toml)];
        let e = check_outputs(&input, &[&belt], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("is an input"), "{e}");
        let stl = [out(
            "--export-mesh",
            &dir.path().join("x.stl"),
            OutputKind::Mesh,
        )];
        let e = check_outputs(&stl, &[], None).unwrap_err().to_string();
        assert!(e.contains("expected .ply or .obj"), "{e}");
        let missing = [out(
            "--save",
            &dir.path().join("no/such/x.rrd"),
            OutputKind::Recording,
        )];
        let e = check_outputs(&missing, &[], None).unwrap_err().to_string();
        assert!(e.contains("does not exist"), "{e}");
        let mut created = missing[0].clone();
        created.create_dir = true;
        check_outputs(&[created], &[], None).expect("the default directory is created");
        assert!(dir.path().join("no/such").is_dir());
    }

    #[test]
    fn a_full_disk_is_named() {
        let e = io::Error::from_raw_os_error(28);
        assert_eq!(describe(&e), "no space left on device");
    }
}
