//! The Rerun recording: what `flowtwin run` shows and saves (the layout in docs/formats.md).
//!
//! # Layout
//! Application id `flowtwin`; timelines `frame` (sequence), `capture_time` (a duration: seconds since
//! the first frame) and `wall_time` (time of day). Entities ([`paths`]), all but the static ones on all
//! three:
//! - `camera/roi` (EncodedImage JPEG, every `image_every`-th frame), `camera/binary` (Image, L8 0/255,
//!   same frames), `camera/skeleton`, `camera/features` (Points2D), `camera/polyline` (LineStrips2D): ROI
//!   pixels, so they overlay the ROI image ([`frame`]).
//! - `world` (static ViewCoordinates: right-handed, y up), `world/conveyor/...` (static drawing: belt
//!   outline, metre marks, the scanner's laser line, the discharge and the height legend; [`conveyor`]).
//! - `world/belt` (Transform3D per frame, see *The moving twin*), with, in belt coordinates:
//!   `world/belt/profiles` and `world/belt/interpolated` (Points3D, the latest frame's),
//!   `world/belt/mesh/<chunk id>` (Mesh3D with vertex colours, each logged once; [`chunks`]).
//! - `metrics/<name>` (Scalars, each with a static SeriesLines naming it with its unit): `skeleton_px,
//!   features, interpolated, triangles, area_mm2, volume_flow_m3_h, cumulative_volume_m3,
//!   image_stage_us, geometry_stage_us, belt_speed_m_s, pipeline_latency_ms`, and when a cross-section
//!   is known `load_offset_mm, peak_height_mm`, with a bulk density `mass_flow_t_h`. A skipped frame
//!   logs no measurement.
//! - `log` (TextLog): the frames' warnings; `__properties/flowtwin`: the recording's properties.
//!
//! # The file and the live view
//! A recording is kept small (a minute at 60 fps and 6 m/s ≈ 8 MB) and the live stream light: the mesh
//! of the measured rows, the camera and debug layers of every `debug_every`-th frame; the file's mesh
//! without normals, the live view's shaded.
//!
//! # The moving twin
//! The world's z axis runs along the conveyor with the scanner at z = 0 and the discharge at
//! z = −`conveyor_length_mm` (the material moves away from the default eye, in −z). At frame k the belt
//! has travelled `z_k`, so `world/belt` gets the translation `(0, 0, −z_k)`: the row scanned now (belt
//! z = z_k) sits under the scanner, a row scanned earlier at z_j sits z_k − z_j downstream. Mesh chunks
//! that have passed the conveyor's end are cleared, so the live view holds only what is on the belt; in
//! the saved file scrubbing back in time shows them again.
//!
//! # Sinks
//! The [`file`] gets everything it keeps, through [`rrd_writer`]. Live viewers ([`grpc`]: `--spawn`, `--connect`, `--serve-grpc`,
//! `--serve-web`, `--stdout`) are fed by a worker thread through a bounded queue ([`live`]); when it
//! fills, debug layers are decimated, then dropped, never the mesh, metrics or warnings, and
//! [`Recorder::log_frame`] never waits for a viewer.

mod blueprint;
mod chunks;
mod conveyor;
mod file;
mod frame;
mod grpc;
mod items;
mod layers;
mod live;
mod options;
pub mod paths;
mod recorder;
pub mod rrd_writer;
mod web;

use std::path::PathBuf;

use rerun::{RecordingStream, RecordingStreamBuilder};

pub use file::{free_default_path, part_path};
pub use grpc::{LinkState, ViewerHub, normalize_url};
pub use layers::{Layer, Layers, UnknownLayer};
pub use options::{
    DEFAULT_GRPC_HISTORY, DEFAULT_PART_MINUTES, ImageCodec, MeshDetail, RecorderOptions,
    RecordingSummary, SceneInfo,
};
pub use recorder::Recorder;

/// What can go wrong while recording.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    #[error("cannot record to {path}: {source}")]
    Save {
        path: PathBuf,
        source: rerun::RecordingStreamError,
    },
    #[error("cannot record to {path}: {reason}")]
    Create { path: PathBuf, reason: String },
    #[error(
        "cannot spawn a Rerun viewer: {0} (the `rerun` executable must be on PATH: \
         pip install rerun-sdk==0.36.3)"
    )]
    Spawn(#[source] rerun::SpawnError),
    #[error("bad viewer URL {url:?}: {reason}")]
    BadUrl { url: String, reason: String },
    #[error("cannot serve the recording on {addr}: {source}")]
    Serve {
        addr: String,
        source: std::io::Error,
    },
    #[error("cannot serve the web viewer on {addr}: {reason}")]
    Web { addr: String, reason: String },
    #[error("cannot stream to {urls}: {source}")]
    Live {
        urls: String,
        source: rerun::RecordingStreamError,
    },
    #[error("cannot start the live-view thread: {0}")]
    Thread(#[source] std::io::Error),
    #[error("cannot log {entity}: {source}")]
    Log {
        entity: String,
        source: rerun::RecordingStreamError,
    },
    #[error("cannot finish the recording {path}: {reason}")]
    Finish { path: PathBuf, reason: String },
    #[error("recording: {0}")]
    Output(#[from] flowtwin_io::output::OutputError),
    #[error("{0}")]
    Options(String),
}

/// A recording stream of ours: the application id, one recording id for the file and the live view
/// (a viewer that opens both sees one recording) and its name. Send it its blueprint with
/// [`Layout::send`] once it is built.
fn stream_builder(name: &str, recording_id: &str) -> RecordingStreamBuilder {
    RecordingStreamBuilder::new(paths::APPLICATION_ID)
        .recording_id(recording_id)
        .recording_name(name)
}

/// What a recording's blueprint is made from: the layers logged, the entity prefix (empty: none), the
/// plant's conveyors and where the 3-D view's eye starts; its messages are built once.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub layers: Layers,
    pub prefix: String,
    /// The plant layout's conveyors (their prefixes); empty: this one conveyor's layout.
    pub plant: Vec<String>,
    pub eye: Option<blueprint::Eye>,
    messages: std::sync::Arc<std::sync::OnceLock<Option<blueprint::Messages>>>,
}

impl Layout {
    pub fn new(
        layers: Layers,
        prefix: String,
        plant: Vec<String>,
        eye: Option<blueprint::Eye>,
    ) -> Layout {
        Layout {
            layers,
            prefix,
            plant,
            eye,
            messages: Default::default(),
        }
    }

    /// Sends the blueprint to `rec` (active and default).
    fn send(&self, rec: &RecordingStream) -> Result<(), rerun::RecordingStreamError> {
        if self.messages.get().is_none() {
            let built = blueprint::messages(self.layers, &self.prefix, &self.plant, self.eye)?;
            // Another stream of the recording may have built them meanwhile: either is the same.
            let _ = self.messages.set(built);
        }
        if let Some(Some(m)) = self.messages.get() {
            m.send(rec);
        }
        Ok(())
    }
}

/// The stream without rerun's own `log_tick` and `log_time` timelines (ours are `frame` and
/// `capture_time`).
fn quiet(rec: RecordingStream) -> RecordingStream {
    rec.set_log_tick_enabled(false);
    rec.set_log_time_enabled(false);
    rec
}
