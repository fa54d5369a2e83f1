//! What the recorder is told (its options, the set-up for the conveyor drawing) and what it reports.

use std::path::PathBuf;

use super::Layers;
use super::grpc::LiveTargets;
use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::mesh::{Colormap, SurfaceParams};

/// The gRPC server's history by default: a quarter of an hour of the fast conveyor's live view
/// (docs/benchmarks.md, "Recording size").
pub const DEFAULT_GRPC_HISTORY: &str = "512MiB";

/// Minutes of capture time in one part of a long recording (see [`RecorderOptions::part_minutes`]).
pub const DEFAULT_PART_MINUTES: f64 = 5.0;

/// Which mesh a recording shows (`--mesh-detail`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MeshDetail {
    /// The measured rows only: the interpolated rows between two frames blend them, so leaving them
    /// out keeps the surface and cuts the triangles several-fold at high belt speeds (the
    /// recording's bulk; docs/formats.md, `--mesh-detail`).
    #[default]
    Rows,
    /// Every row the surface was meshed from, the interpolated ones included.
    Full,
}

flowtwin_core::choice!(MeshDetail {
    Rows => "rows", "the measured rows only";
    Full => "full", "every meshed row, the interpolated ones included";
});

/// How the ROI image is stored (`--image-codec`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImageCodec {
    /// JPEG at `--image-quality`: the smallest of the three on a laser-line ROI (docs/benchmarks.md).
    #[default]
    Jpeg,
    /// Lossless PNG.
    Png,
    /// Uncompressed 8-bit pixels (the recording's own LZ4 compression only).
    Raw,
}

flowtwin_core::choice!(ImageCodec {
    Jpeg => "jpeg", "JPEG at --image-quality";
    Png => "png", "lossless PNG";
    Raw => "raw", "uncompressed 8-bit pixels";
});

/// How to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    /// The recording's name (shown by the viewer; the default file is `recordings/<name>.rrd`).
    pub name: String,
    /// Save everything to this `.rrd`.
    pub save: Option<PathBuf>,
    /// Spawn a `rerun` viewer (from PATH) and stream to it.
    pub spawn: bool,
    /// The port the spawned viewer listens on.
    pub spawn_port: u16,
    /// Stream to a viewer or proxy at this URL (`rerun+http://host:port/proxy`, or `host:port`).
    pub connect: Option<String>,
    /// Host a gRPC server viewers connect to (`rerun --connect rerun+http://<host>:<serve_port>/proxy`).
    pub serve: bool,
    /// The address the server listens on (this machine only by default).
    pub bind: std::net::IpAddr,
    pub serve_port: u16,
    /// Serve the Rerun web viewer on this port, fed by the gRPC server (which it starts).
    pub web_port: Option<u16>,
    /// Stream the recording to standard output (`flowtwin run --stdout | rerun -`).
    pub stdout: bool,
    /// The gRPC server's history for viewers that connect later (`512MiB`, `10%`, …): what bounds
    /// a served run's memory.
    pub grpc_history: String,
    /// The recording id (default: the name, the start time and the process id). Streams with one id
    /// are one recording in the viewer: the plant service gives its conveyors the same.
    pub recording_id: Option<String>,
    /// Recording properties, shown by the viewer with the recording (site, conveyor, calibration,
    /// method, flowtwin's version, …).
    pub properties: Vec<(String, String)>,
    /// The plant layout: the entity prefixes of every conveyor of the recording, one 3-D view each and
    /// their flows on one chart (empty: the one-conveyor layout).
    pub plant: Vec<String>,
    pub layers: Layers,
    /// Log the ROI (and binary) image on every `image_every`-th frame (≥ 1).
    pub image_every: usize,
    /// The skeleton, feature points, polyline, profile and interpolated rows and the pipeline's own
    /// metrics are logged on every `debug_every`-th frame only (≥ 1), to the file and the live view:
    /// at every frame they are half a recording and most of a live stream, an engineer scrubbing a
    /// replay needs a sample, and at the image cadence the camera overlays match their image.
    pub debug_every: usize,
    /// How the ROI image is compressed.
    pub image_codec: ImageCodec,
    /// JPEG quality (1–100) of the ROI image when it is stored as JPEG.
    pub image_quality: u8,
    /// The mesh shown: the measured rows (default) or every meshed row.
    pub mesh_detail: MeshDetail,
    /// ROI pixels darker than this are logged as 0 (0: the exact image). The dark background is sensor
    /// noise below the binarisation threshold; flattening it lets the recording's LZ4 compression shrink
    /// an image several-fold at the cost of one pass over it.
    pub image_floor: u8,
    /// Scanner to discharge (mm): mesh chunks further than this past the scanner are cleared.
    pub conveyor_length_mm: f64,
    /// Per-frame mesh strips merged into one chunk entity (≥ 1). A strip waits for its chunk: at 60 fps
    /// a few frames keep the oldest strip close to its capture at the viewer, with the live stream's
    /// batches (`benches/live_latency.rs`, docs/benchmarks.md).
    pub mesh_chunk_frames: usize,
    /// The same for the saved file, whose chunks need no hurry: fewer, larger chunks keep the file's
    /// footer (a few KB per chunk, held in memory until the part is finished) small.
    pub file_mesh_chunk_frames: usize,
    /// Frames the live queue holds before debug layers are decimated / dropped.
    pub live_queue_frames: usize,
    /// Cut the saved recording into parts of this many minutes of capture time (`None`: one file).
    pub part_minutes: Option<f64>,
    /// Log every entity under this path (e.g. `quarry-a/c1`; empty: at the root), so that several
    /// conveyors' recordings opened together stay apart in one view.
    pub entity_prefix: String,
}

impl RecorderOptions {
    /// Defaults for a recording called `name`: no sink (set `save` and/or a live one), default layers,
    /// the ROI image and the file's debug layers every 15th frame (4 a second at 60 fps), a 10 m
    /// conveyor.
    pub fn new(name: impl Into<String>) -> RecorderOptions {
        RecorderOptions {
            name: name.into(),
            save: None,
            spawn: false,
            spawn_port: rerun::DEFAULT_SERVER_PORT,
            connect: None,
            serve: false,
            bind: std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST),
            serve_port: rerun::DEFAULT_SERVER_PORT,
            web_port: None,
            stdout: false,
            grpc_history: DEFAULT_GRPC_HISTORY.into(),
            recording_id: None,
            properties: vec![("flowtwin".into(), env!("CARGO_PKG_VERSION").into())],
            plant: Vec::new(),
            layers: Layers::default(),
            image_every: 15,
            debug_every: 15,
            image_codec: ImageCodec::Jpeg,
            image_quality: 75,
            mesh_detail: MeshDetail::Rows,
            image_floor: 40,
            conveyor_length_mm: 10_000.0,
            mesh_chunk_frames: 3,
            file_mesh_chunk_frames: 30,
            live_queue_frames: 64,
            part_minutes: Some(DEFAULT_PART_MINUTES),
            entity_prefix: String::new(),
        }
    }

    /// `recordings/<name>.rrd`, the default of `--save`.
    pub fn default_save_path(name: &str) -> PathBuf {
        PathBuf::from("recordings").join(format!("{name}.rrd"))
    }

    pub(crate) fn live_targets(&self) -> LiveTargets {
        LiveTargets {
            spawn: self.spawn,
            spawn_port: self.spawn_port,
            connect: self.connect.clone(),
            serve: self.serve,
            bind: self.bind,
            serve_port: self.serve_port,
            web_port: self.web_port,
            stdout: self.stdout,
            history: self.grpc_history.clone(),
        }
    }
}

/// What the recorder knows of the set-up, for the static conveyor drawing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneInfo {
    /// The ROI in full-frame pixels (the 2-D entities are relative to it).
    pub roi: Roi,
    /// Half the belt's width as the scanner sees it (mm): the outline's |x|.
    pub belt_half_width_mm: f64,
    /// Height (the calibration's y, mm) at which the belt outline is drawn.
    pub belt_y_mm: f64,
    /// The mesh's height colours (for the legend): the colormap and the heights at its two ends.
    pub colormap: Colormap,
    pub height_range_mm: (f64, f64),
}

impl SceneInfo {
    /// From the calibration: the laser plane seen by the ROI's bottom corners gives the belt's width
    /// and the lowest height seen.
    pub fn from_calibration(cal: &Calibration) -> SceneInfo {
        let r = cal.roi;
        let (l, t) = (r.x as f64, r.y as f64);
        let (rr, b) = (l + r.width as f64 - 1.0, t + r.height as f64 - 1.0);
        let corners: Vec<(f64, f64)> = [(l, t), (rr, t), (l, b), (rr, b)]
            .into_iter()
            .filter_map(|(u, v)| cal.pixel_to_plane(u, v))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        if corners.is_empty() {
            return SceneInfo {
                roi: r,
                ..SceneInfo::default()
            };
        }
        let half = corners.iter().map(|c| c.0.abs()).fold(0.0, f64::max);
        let y_min = corners.iter().map(|c| c.1).fold(f64::INFINITY, f64::min);
        SceneInfo {
            roi: r,
            belt_half_width_mm: half,
            belt_y_mm: y_min,
            ..SceneInfo::default()
        }
    }

    /// With the surface's height colours (the legend shows them).
    pub fn with_colors(self, surface: &SurfaceParams) -> SceneInfo {
        SceneInfo {
            colormap: surface.colormap,
            height_range_mm: surface.height_range_mm,
            ..self
        }
    }
}

impl Default for SceneInfo {
    fn default() -> Self {
        SceneInfo {
            roi: Roi::default(),
            belt_half_width_mm: 600.0,
            belt_y_mm: 0.0,
            colormap: SurfaceParams::default().colormap,
            height_range_mm: SurfaceParams::default().height_range_mm,
        }
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordingSummary {
    pub save: Option<PathBuf>,
    /// The files written: `save`, then its further parts (`NAME-part2.rrd`, …) of a long recording.
    pub parts: Vec<PathBuf>,
    /// Size of the finished `.rrd` (all its parts, bytes).
    pub file_bytes: Option<u64>,
    /// The live viewers' URLs.
    pub live_urls: Vec<String>,
    pub frames: u64,
    pub images: u64,
    pub mesh_chunks: u64,
    /// Triangles in all mesh chunks logged.
    pub triangles: u64,
    pub chunks_cleared: u64,
    pub warnings: u64,
    /// Frames whose debug layers the live view skipped (it was behind). The file has them all.
    pub live_frames_decimated: u64,
    /// Frames the live view missed altogether (queue full); their mesh and metrics came later.
    pub live_frames_deferred: u64,
    /// Frames the live view let go of altogether (its viewer stalled for long).
    pub live_frames_lost: u64,
    /// Chunks left out of the live stream at its end, when a stalled viewer had not taken the gRPC
    /// server's queue.
    pub live_chunks_dropped: u64,
    /// Wall time spent in `log_frame` (the caller's thread).
    pub log_time_s: f64,
}
