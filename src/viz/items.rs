//! What a frame logs, serialised once and sent to every sink: the file gets all of it, a live view
//! that falls behind loses the debug items first.

use rerun::{EntityPath, RecordingStream, SerializedComponentBatch};

use super::VizError;
use super::paths;

/// One entity's components at one time.
#[derive(Debug, Clone)]
pub(crate) struct Item {
    pub path: EntityPath,
    pub batches: Vec<SerializedComponentBatch>,
    /// A debug layer (dropped first from a live view that cannot keep up).
    pub debug: bool,
}

/// What one frame logs, at the frame's time.
#[derive(Debug, Clone, Default)]
pub(crate) struct FrameItems {
    pub frame: i64,
    pub capture_time_s: f64,
    pub items: Vec<Item>,
}

impl FrameItems {
    pub fn at(frame: i64, capture_time_s: f64) -> FrameItems {
        FrameItems {
            frame,
            capture_time_s,
            items: Vec::new(),
        }
    }

    pub fn push(&mut self, path: &EntityPath, arch: &dyn rerun::AsComponents, debug: bool) {
        self.items.push(Item {
            path: path.clone(),
            batches: arch.as_serialized_batches(),
            debug,
        });
    }

    /// The same frame without its debug items.
    pub fn essentials(&self) -> FrameItems {
        FrameItems {
            frame: self.frame,
            capture_time_s: self.capture_time_s,
            items: self.items.iter().filter(|i| !i.debug).cloned().collect(),
        }
    }

    pub fn has_debug(&self) -> bool {
        self.items.iter().any(|i| i.debug)
    }
}

/// Logs a frame's items on `rec` at the frame's time.
pub(crate) fn log_items(rec: &RecordingStream, f: &FrameItems) -> Result<(), VizError> {
    rec.set_time_sequence(paths::TIMELINE_FRAME, f.frame);
    rec.set_duration_secs(paths::TIMELINE_CAPTURE, f.capture_time_s);
    log_each(rec, &f.items, false)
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
