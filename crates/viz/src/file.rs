//! The `.rrd` sink: everything the recorder logs, in the caller's thread.
//!
//! The file is written beside its path ([`OutputFile`]: `.NAME.tmp`, locked) and renamed into place
//! when it is finished, so a run that dies never leaves a broken file at the path. A long recording
//! is cut into parts of `part_s` seconds of capture time (`NAME.rrd`, `NAME-part2.rrd`, …), each a
//! whole recording with the same recording id (a viewer opening them together shows one recording):
//! a crash loses at most the part being written, and the footer rerun builds for each file (a few KB
//! per chunk) never grows past one part's.

use std::path::{Path, PathBuf};
use std::time::Duration;

use rerun::RecordingStream;

use super::items::{For, FrameItems, Item, log_items, log_static};
use super::rrd_writer::{self, WriterState};
use super::{Layout, VizError, quiet, stream_builder};
use flowtwin_io::output::{OutputError, OutputFile};

/// Bytes logged between two waits for the file writer: a run faster than the disk is held back to
/// its pace instead of queueing the recording in memory (rerun's file sink queues whole chunks).
const FLUSH_EVERY_BYTES: u64 = 32 << 20;

/// Seconds of capture time between two waits for the writer (the batching's own tick).
const FLUSH_EVERY_S: f64 = 10.0;

/// The file's batching: chunks of up to 10 s or 8 MiB (a live view wants every frame at once, a file
/// does not), so the footer's manifest stays small. rerun keeps that manifest in memory until the file
/// is finished, as a table of a row per chunk and a column per (timeline, component), so short
/// chunks over hours would hold tens of megabytes (docs/benchmarks.md).
const FILE_BATCHING: rerun::log::ChunkBatcherConfig = rerun::log::ChunkBatcherConfig {
    flush_tick: Duration::from_secs(10),
    flush_num_bytes: 8 << 20,
    max_bytes_in_flight: 32 << 20,
    ..rerun::log::ChunkBatcherConfig::DEFAULT
};

/// How long `finish` waits for the writer.
const FINISH_WAIT: Duration = Duration::from_secs(60);

/// Part `n` (from 1) of the recording `base`: the base path itself, then `STEM-partN.rrd`.
pub fn part_path(base: &Path, n: usize) -> PathBuf {
    if n <= 1 {
        return base.to_owned();
    }
    let stem = base
        .file_stem()
        .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    base.with_file_name(format!("{stem}-part{n}.rrd"))
}

/// One part being written.
struct Part {
    rec: RecordingStream,
    writer: WriterState,
    out: OutputFile,
    started_s: f64,
}

/// The recording's file(s).
pub(crate) struct RrdFile {
    base: PathBuf,
    name: String,
    recording_id: String,
    layout: Layout,
    part_s: Option<f64>,
    statics: Vec<Item>,
    part: Option<Part>,
    /// The parts finished so far, with their sizes.
    pub done: Vec<(PathBuf, u64)>,
    unflushed_bytes: u64,
    flushed_at_s: f64,
}

impl RrdFile {
    /// Opens part 1 at `base` (locked; `OutputError::Busy` when another run writes it) and logs the
    /// static items into it.
    pub fn create(
        base: &Path,
        name: &str,
        recording_id: &str,
        layout: Layout,
        part_s: Option<f64>,
        statics: Vec<Item>,
    ) -> Result<RrdFile, VizError> {
        if let Some(dir) = base
            .parent()
            .filter(|d| !d.as_os_str().is_empty() && !d.exists())
        {
            std::fs::create_dir_all(dir).map_err(|source| {
                VizError::Output(OutputError::Create {
                    path: dir.to_owned(),
                    source,
                })
            })?;
        }
        let mut f = RrdFile {
            base: base.to_owned(),
            name: name.to_owned(),
            recording_id: recording_id.to_owned(),
            layout,
            part_s: part_s.filter(|s| s.is_finite() && *s > 0.0),
            statics,
            part: None,
            done: Vec::new(),
            unflushed_bytes: 0,
            flushed_at_s: 0.0,
        };
        f.open_part(0.0)?;
        Ok(f)
    }

    /// The part being written now.
    pub fn current_path(&self) -> PathBuf {
        part_path(&self.base, self.done.len() + 1)
    }

    fn open_part(&mut self, started_s: f64) -> Result<(), VizError> {
        let path = self.current_path();
        let out = OutputFile::create(&path).map_err(VizError::Output)?;
        let builder = stream_builder(&self.name, &self.recording_id).batcher_config(FILE_BATCHING);
        let (rec, writer) =
            rrd_writer::save(builder, out.temp()).map_err(|e| VizError::Create {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        let rec = quiet(rec);
        self.layout.send(&rec).map_err(|source| VizError::Save {
            path: path.clone(),
            source,
        })?;
        log_static(&rec, &self.statics)?;
        self.part = Some(Part {
            rec,
            writer,
            out,
            started_s,
        });
        Ok(())
    }

    /// Logs a frame's items; starts the next part first when this one is `part_s` long, and waits for
    /// the writer every [`FLUSH_EVERY_S`] seconds of capture time or [`FLUSH_EVERY_BYTES`] bytes.
    pub fn log(&mut self, items: &FrameItems) -> Result<(), VizError> {
        if let (Some(every), Some(part)) = (self.part_s, &self.part)
            && items.capture_time_s - part.started_s >= every
        {
            self.finish_part()?;
            self.open_part(items.capture_time_s)?;
        }
        let Some(part) = &self.part else {
            return Ok(());
        };
        // A writer that failed (a full disk) stops the run at the next frame.
        if let Some(reason) = part.writer.failure() {
            return Err(self.write_failed(reason));
        }
        self.unflushed_bytes += log_items(&part.rec, items, For::File)?;
        // Waiting for the writer now and then holds a fast run to the disk's pace, and finds a writer
        // that has died (a full disk) within seconds rather than at the end.
        let due = items.capture_time_s - self.flushed_at_s >= FLUSH_EVERY_S;
        if self.unflushed_bytes >= FLUSH_EVERY_BYTES || due {
            self.unflushed_bytes = 0;
            self.flushed_at_s = items.capture_time_s;
            part.rec
                .flush_with_timeout(FINISH_WAIT)
                .map_err(|e| self.write_failed(&e.to_string()))?;
        }
        Ok(())
    }

    /// The writer's error, with the disk's state when that is the cause.
    fn write_failed(&self, reason: &str) -> VizError {
        let path = self.current_path();
        let reason = match flowtwin_io::output::free_bytes(&path) {
            Some(free) if free < flowtwin_io::output::LOW_SPACE_BYTES => {
                format!("no space left on device ({free} bytes free)")
            }
            _ => reason.to_owned(),
        };
        VizError::Finish { path, reason }
    }

    /// Finishes the part being written: the writer flushed and joined (the footer written), the file
    /// fsynced and renamed into place.
    fn finish_part(&mut self) -> Result<(), VizError> {
        let Some(part) = self.part.take() else {
            return Ok(());
        };
        let path = part.out.path().to_owned();
        rrd_writer::close(part.rec, &part.writer, FINISH_WAIT)
            .map_err(|e| self.write_failed(&e.to_string()))?;
        let bytes = part.out.commit().map_err(VizError::Output)?;
        self.done.push((path, bytes));
        Ok(())
    }

    /// Finishes the last part. Returns the parts written.
    pub fn finish(&mut self) -> Result<&[(PathBuf, u64)], VizError> {
        self.finish_part()?;
        Ok(&self.done)
    }
}

/// A default save path that another run is writing gets a free sibling name: `NAME-2.rrd`, …
pub fn free_default_path(base: &Path) -> PathBuf {
    let stem = base
        .file_stem()
        .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    (1..100)
        .map(|n| {
            if n == 1 {
                base.to_owned()
            } else {
                base.with_file_name(format!("{stem}-{n}.rrd"))
            }
        })
        .find(|p| match OutputFile::create(p) {
            Ok(_) => true,
            Err(OutputError::Busy { .. }) => false,
            Err(_) => true,
        })
        .unwrap_or_else(|| base.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_and_free_names() {
        let base = Path::new("rec/low-speed.rrd");
        assert_eq!(part_path(base, 1), base);
        assert_eq!(part_path(base, 3), Path::new("rec/low-speed-part3.rrd"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.rrd");
        assert_eq!(free_default_path(&path), path);
        let _busy = OutputFile::create(&path).unwrap();
        assert_eq!(free_default_path(&path), dir.path().join("x-2.rrd"));
    }
}
