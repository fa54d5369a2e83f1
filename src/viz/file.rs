//! The `.rrd` sink: everything the recorder logs, written in the caller's thread.

use std::path::Path;

use rerun::RecordingStream;

use super::{Layers, VizError, quiet, stream_builder};

/// The `.rrd` stream. Creates the parent directory if needed.
pub(crate) fn file_stream(
    path: &Path,
    name: &str,
    recording_id: &str,
    layers: Layers,
) -> Result<RecordingStream, VizError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.exists()
    {
        std::fs::create_dir_all(dir).map_err(|source| VizError::CreateDir {
            path: dir.to_owned(),
            source,
        })?;
    }
    // Fail early with the OS's reason (the file sink only reports a generic error).
    std::fs::File::create(path).map_err(|source| VizError::CreateFile {
        path: path.to_owned(),
        source,
    })?;
    stream_builder(name, recording_id, layers)
        .save(path)
        .map(quiet)
        .map_err(|source| VizError::Save {
            path: path.to_owned(),
            source,
        })
}

/// The size of a finished file, if it can be read.
pub(crate) fn file_size(path: &Path) -> Option<u64> {
    std::fs::metadata(path).ok().map(|m| m.len())
}
