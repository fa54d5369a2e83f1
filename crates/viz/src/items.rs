//! What a frame logs, serialised once and sent to every sink: the file gets all of it, a live view
//! that falls behind loses the debug items first.

use rerun::{EntityPath, RecordingStream, SerializedComponentBatch};

use super::VizError;
use super::paths;

/// Which sinks an item is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum For {
    #[default]
    Both,
    File,
    Live,
}

/// One entity's components at one time.
#[derive(Debug, Clone)]
pub(crate) struct Item {
    pub path: EntityPath,
    pub batches: Vec<SerializedComponentBatch>,
    /// A debug layer (dropped first from a live view that cannot keep up).
    pub debug: bool,
    pub to: For,
}

impl Item {
    /// The item's payload in memory (bytes).
    pub fn bytes(&self) -> u64 {
        use rerun::external::arrow::array::Array as _;
        self.batches
            .iter()
            .map(|b| b.array.get_array_memory_size() as u64)
            .sum()
    }
}

/// What one frame logs, at the frame's time.
#[derive(Debug, Clone, Default)]
pub(crate) struct FrameItems {
    pub frame: i64,
    pub capture_time_s: f64,
    /// The `wall_time` timeline: when the frame was captured (a live source) or measured, ns since
    /// the Unix epoch.
    pub wall_time_ns: i64,
    pub items: Vec<Item>,
}

/// Now, in ns since the Unix epoch.
pub(crate) fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

impl FrameItems {
    /// A frame's items, at wall time now.
    pub fn at(frame: i64, capture_time_s: f64) -> FrameItems {
        FrameItems {
            frame,
            capture_time_s,
            wall_time_ns: now_ns(),
            items: Vec::new(),
        }
    }

    pub fn push(&mut self, path: &EntityPath, arch: &dyn rerun::AsComponents, debug: bool) {
        self.push_for(path, arch, debug, For::Both);
    }

    pub fn push_for(
        &mut self,
        path: &EntityPath,
        arch: &dyn rerun::AsComponents,
        debug: bool,
        to: For,
    ) {
        self.items.push(Item {
            path: path.clone(),
            batches: arch.as_serialized_batches(),
            debug,
            to,
        });
    }

    /// The same frame without its debug items.
    pub fn essentials(&self) -> FrameItems {
        FrameItems {
            frame: self.frame,
            capture_time_s: self.capture_time_s,
            wall_time_ns: self.wall_time_ns,
            items: self.items.iter().filter(|i| !i.debug).cloned().collect(),
        }
    }

    pub fn has_debug(&self) -> bool {
        self.items.iter().any(|i| i.debug)
    }
}

/// Logs a frame's items meant for `sink` on `rec` at the frame's time; returns their payload's bytes.
pub(crate) fn log_items(rec: &RecordingStream, f: &FrameItems, sink: For) -> Result<u64, VizError> {
    rec.set_time_sequence(paths::TIMELINE_FRAME, f.frame);
    rec.set_duration_secs(paths::TIMELINE_CAPTURE, f.capture_time_s);
    rec.set_timestamp_nanos_since_epoch(paths::TIMELINE_WALL, f.wall_time_ns);
    let mut bytes = 0;
    for item in f.items.iter().filter(|i| i.to == For::Both || i.to == sink) {
        rec.log_serialized_batches(item.path.clone(), false, item.batches.iter().cloned())
            .map_err(|source| VizError::Log {
                entity: item.path.to_string(),
                source,
            })?;
        bytes += item.bytes();
    }
    Ok(bytes)
}

/// Logs timeless items (the conveyor drawing, the world's axes).
pub(crate) fn log_static(rec: &RecordingStream, items: &[Item]) -> Result<(), VizError> {
    log_each(rec, items, true)
}

fn log_each(rec: &RecordingStream, items: &[Item], is_static: bool) -> Result<(), VizError> {
    for item in items {
        rec.log_serialized_batches(item.path.clone(), is_static, item.batches.iter().cloned())
            .map_err(|source| VizError::Log {
                entity: item.path.to_string(),
                source,
            })?;
    }
    Ok(())
}
