//! The Rerun recording: what `flowtwin run` shows and saves (issue 5; the layout is the contract's
//! "Rerun recording layout").
//!
//! # Layout
//! Application id `flowtwin`; timelines `frame` (sequence) and `capture_time` (a duration: seconds since
//! the first frame). Entities (all but the static ones on both timelines):
//! - `camera/roi` (Image, L8, every `image_every`-th frame; pixels below `image_floor` logged as 0 so
//!   that the file compresses), `camera/binary` (Image, L8 0/255, same frames),
//!   `camera/skeleton`, `camera/features` (Points2D), `camera/polyline` (LineStrips2D): ROI pixels, so they
//!   overlay the ROI image. Rerun puts a pixel's centre at +0.5, the contract at 0: points are logged at
//!   `(u + 0.5, v + 0.5)` so that they sit on their pixels.
//! - `world` (static ViewCoordinates: right-handed, y up), `world/conveyor/...` (static drawing: belt
//!   outline, metre marks, the scanner's laser line and the discharge).
//! - `world/belt` (Transform3D per frame, see *The moving twin*), with, in the contract's belt
//!   coordinates: `world/belt/profiles` and `world/belt/interpolated` (Points3D, the latest frame's),
//!   `world/belt/mesh/<chunk id>` (Mesh3D with vertex colours and normals, each logged once).
//! - `metrics/<name>` (Scalars): `skeleton_px, features, interpolated, triangles, area_mm2,
//!   volume_flow_m3_h, cumulative_volume_m3, image_stage_us, geometry_stage_us, belt_speed_m_s`, and
//!   when a cross-section is known `load_offset_mm, peak_height_mm`, with a bulk density `mass_flow_t_h`.
//! - `log` (TextLog): the frames' warnings.
//!
//! # The moving twin
//! The world's z axis runs along the conveyor with the scanner at z = 0 and the discharge at
//! z = −`conveyor_length_mm` (the material moves away from the default camera, in −z). At frame k the belt
//! has travelled `z_k` (the contract's z), so `world/belt` gets the translation `(0, 0, −z_k)`: the row
//! scanned now (belt z = z_k) sits under the scanner, a row scanned earlier at z_j sits z_k − z_j
//! downstream. A pure translation keeps the meshes' winding (and so their lighting) intact.
//!
//! The per-frame mesh strips are merged into chunks of `mesh_chunk_frames` frames (fewer, larger
//! entities: cheaper to log and to render); each chunk is logged once on `world/belt/mesh/<id>` at the
//! frame that completes it. When the whole chunk has passed the conveyor's end
//! (`z_k − chunk's largest z > conveyor_length_mm`) it is cleared (a `Clear` at that frame), so the live
//! view holds only what is on the belt; in the saved file scrubbing back in time shows it again.
//!
//! # Live viewers
//! The file gets everything. Live viewers are fed by a worker thread through a bounded queue; when the
//! queue fills (the viewer or the network is slow), debug layers are decimated, then dropped, never the
//! mesh, metrics or warnings, and `log_frame` never waits for a viewer (see [`RecordingSummary`]).

pub mod blueprint;
pub mod interrupt;
pub mod layers;
pub mod paths;
mod sink;

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use rerun::archetypes::{
    Clear, Image, LineStrips2D, LineStrips3D, Mesh3D, Points2D, Points3D, Scalars, TextLog,
    Transform3D, ViewCoordinates,
};
use rerun::components::{DrawOrder, Radius, TextLogLevel};
use rerun::{EntityPath, RecordingStream};

use crate::geometry::calibration::Calibration;
use crate::geometry::mesh::MeshChunk;
use crate::image::Roi;
use crate::pipeline::FrameOutput;

pub use interrupt::Interrupt;
pub use layers::{Layer, Layers, UnknownLayer};
pub use sink::LinkState;
use sink::{FrameItems, Item, Live, LiveTargets};

/// What can go wrong while recording.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    #[error("cannot create the directory {path} for the recording: {source}")]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot create the recording {path}: {source}")]
    CreateFile {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot record to {path}: {source}")]
    Save {
        path: PathBuf,
        source: rerun::RecordingStreamError,
    },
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
    #[error("{0}")]
    Options(String),
}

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
    pub serve_port: u16,
    pub layers: Layers,
    /// Log the ROI (and binary) image on every `image_every`-th frame (≥ 1).
    pub image_every: usize,
    /// ROI pixels darker than this are logged as 0 (0: the exact image). The dark background is sensor
    /// noise below the binarisation threshold; flattening it lets the recording's LZ4 compression shrink
    /// an image several-fold at the cost of one pass over it.
    pub image_floor: u8,
    /// Scanner to discharge (mm): mesh chunks further than this past the scanner are cleared.
    pub conveyor_length_mm: f64,
    /// Per-frame mesh strips merged into one chunk entity (≥ 1). A strip waits for its chunk: at 60 fps
    /// 3 frames keep the oldest strip within ~45 ms of its capture at the viewer (6 frames: ~92 ms median,
    /// 106 ms worst, `benches/live_latency.rs`).
    pub mesh_chunk_frames: usize,
    /// Frames the live queue holds before debug layers are decimated / dropped.
    pub live_queue_frames: usize,
}

impl RecorderOptions {
    /// Defaults for a recording called `name`: no sink (set `save` and/or a live one), default layers,
    /// the ROI image every 10th frame, a 10 m conveyor.
    pub fn new(name: impl Into<String>) -> RecorderOptions {
        RecorderOptions {
            name: name.into(),
            save: None,
            spawn: false,
            spawn_port: rerun::DEFAULT_SERVER_PORT,
            connect: None,
            serve: false,
            serve_port: rerun::DEFAULT_SERVER_PORT,
            layers: Layers::default(),
            image_every: 10,
            image_floor: 40,
            conveyor_length_mm: 10_000.0,
            mesh_chunk_frames: 3,
            live_queue_frames: 64,
        }
    }

    /// `recordings/<name>.rrd`, the contract's default for `--save`.
    pub fn default_save_path(name: &str) -> PathBuf {
        PathBuf::from("recordings").join(format!("{name}.rrd"))
    }

    fn live_targets(&self) -> LiveTargets {
        LiveTargets {
            spawn: self.spawn,
            spawn_port: self.spawn_port,
            connect: self.connect.clone(),
            serve: self.serve,
            serve_port: self.serve_port,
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
        }
    }
}

impl Default for SceneInfo {
    fn default() -> Self {
        SceneInfo {
            roi: Roi::default(),
            belt_half_width_mm: 600.0,
            belt_y_mm: 0.0,
        }
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordingSummary {
    pub save: Option<PathBuf>,
    /// Size of the finished `.rrd` (bytes).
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
    /// Wall time spent in `log_frame` (the caller's thread).
    pub log_time_s: f64,
}

/// A merged run of per-frame mesh strips, waiting to be logged as one chunk.
#[derive(Debug, Default)]
struct PendingChunk {
    mesh: MeshChunk,
    frames: usize,
    z_max: f32,
}

impl PendingChunk {
    fn add(&mut self, m: &MeshChunk) {
        let base = self.mesh.positions.len() as u32;
        self.mesh.positions.extend_from_slice(&m.positions);
        self.mesh.indices.extend(
            m.indices
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
        if m.colors.len() == m.positions.len() {
            self.mesh.colors.extend_from_slice(&m.colors);
        } else {
            self.mesh
                .colors
                .extend(std::iter::repeat_n([200, 200, 200], m.positions.len()));
        }
        for p in &m.positions {
            if p[2] > self.z_max {
                self.z_max = p[2];
            }
        }
    }
}

/// Area-weighted vertex normals, oriented up (+y) for the height field.
fn vertex_normals(positions: &[[f32; 3]], indices: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut n = vec![[0.0f32; 3]; positions.len()];
    for t in indices {
        let (Some(a), Some(b), Some(c)) = (
            positions.get(t[0] as usize),
            positions.get(t[1] as usize),
            positions.get(t[2] as usize),
        ) else {
            continue;
        };
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let mut f = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        if f[1] < 0.0 {
            f = [-f[0], -f[1], -f[2]];
        }
        for &i in t {
            let ni = &mut n[i as usize];
            ni[0] += f[0];
            ni[1] += f[1];
            ni[2] += f[2];
        }
    }
    for ni in &mut n {
        let l = (ni[0] * ni[0] + ni[1] * ni[1] + ni[2] * ni[2]).sqrt();
        *ni = if l > 0.0 {
            [ni[0] / l, ni[1] / l, ni[2] / l]
        } else {
            [0.0, 1.0, 0.0]
        };
    }
    n
}

/// Entity paths built once.
struct Paths {
    roi: EntityPath,
    binary: EntityPath,
    skeleton: EntityPath,
    features: EntityPath,
    polyline: EntityPath,
    belt: EntityPath,
    profiles: EntityPath,
    interpolated: EntityPath,
    log: EntityPath,
    m_skeleton: EntityPath,
    m_features: EntityPath,
    m_interpolated: EntityPath,
    m_triangles: EntityPath,
    m_area: EntityPath,
    m_flow: EntityPath,
    m_cumulative: EntityPath,
    m_image_us: EntityPath,
    m_geometry_us: EntityPath,
    m_offset: EntityPath,
    m_peak: EntityPath,
    m_mass: EntityPath,
    m_speed: EntityPath,
    m_latency: EntityPath,
}

impl Paths {
    fn new() -> Paths {
        let p = |s: &str| EntityPath::from(s);
        Paths {
            roi: p(paths::CAMERA_ROI),
            binary: p(paths::CAMERA_BINARY),
            skeleton: p(paths::CAMERA_SKELETON),
            features: p(paths::CAMERA_FEATURES),
            polyline: p(paths::CAMERA_POLYLINE),
            belt: p(paths::BELT),
            profiles: p(paths::BELT_PROFILES),
            interpolated: p(paths::BELT_INTERPOLATED),
            log: p(paths::LOG),
            m_skeleton: p(paths::METRIC_SKELETON),
            m_features: p(paths::METRIC_FEATURES),
            m_interpolated: p(paths::METRIC_INTERPOLATED),
            m_triangles: p(paths::METRIC_TRIANGLES),
            m_area: p(paths::METRIC_AREA),
            m_flow: p(paths::METRIC_VOLUME_FLOW),
            m_cumulative: p(paths::METRIC_CUMULATIVE),
            m_image_us: p(paths::METRIC_IMAGE_US),
            m_geometry_us: p(paths::METRIC_GEOMETRY_US),
            m_offset: p(paths::METRIC_LOAD_OFFSET),
            m_peak: p(paths::METRIC_PEAK_HEIGHT),
            m_mass: p(paths::METRIC_MASS_FLOW),
            m_speed: p(paths::METRIC_BELT_SPEED),
            m_latency: p(paths::METRIC_PIPELINE_LATENCY),
        }
    }
}

/// The live queue's state, for decimation.
#[derive(Debug, Default)]
struct LiveState {
    /// Essential items of frames that found the queue full, sent with the next frame that fits.
    deferred: Vec<FrameItems>,
    behind: bool,
    last_notice: Option<Instant>,
}

/// Logs [`FrameOutput`]s to the `.rrd` and/or live viewers. Finish it with [`Recorder::finish`]; if it is
/// dropped instead (an error path, a panic unwinding) the file is still finalised.
pub struct Recorder {
    opts: RecorderOptions,
    scene: SceneInfo,
    file: Option<RecordingStream>,
    live: Option<Live>,
    live_state: LiveState,
    paths: Paths,
    pending: PendingChunk,
    /// Chunks still on the conveyor: (entity, largest belt z).
    on_belt: VecDeque<(EntityPath, f32)>,
    next_chunk: u64,
    last_frame: i64,
    last_time_s: f64,
    summary: RecordingSummary,
    finished: bool,
    /// What the operator was last told about each live viewer link (and when the recorder started).
    links_told: Vec<LinkTold>,
    started: Instant,
}

/// What was told about a live viewer link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LinkTold {
    Nothing,
    StillConnecting,
    Connected,
    Gone,
}

/// A live viewer not connected after this long gets a warning (rerun keeps trying).
const CONNECT_PATIENCE: Duration = Duration::from_secs(5);

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("opts", &self.opts)
            .field("summary", &self.summary)
            .finish_non_exhaustive()
    }
}

fn scalar(items: &mut FrameItems, path: &EntityPath, v: f64) {
    if v.is_finite() {
        items.push(path, &Scalars::single(v), false);
    }
}

impl Recorder {
    /// Opens the sinks (creating the `.rrd`'s directory), sends the blueprint and the static drawing.
    pub fn new(opts: &RecorderOptions, scene: &SceneInfo) -> Result<Recorder, VizError> {
        if opts.image_every == 0 {
            return Err(VizError::Options("--image-every must be at least 1".into()));
        }
        if !(opts.conveyor_length_mm.is_finite() && opts.conveyor_length_mm > 0.0) {
            return Err(VizError::Options(format!(
                "the conveyor length must be a positive number of mm, not {}",
                opts.conveyor_length_mm
            )));
        }
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let recording_id = format!("{}-{nanos:x}-{:x}", opts.name, std::process::id());
        let file = match &opts.save {
            Some(path) => Some(sink::file_stream(
                path,
                &opts.name,
                &recording_id,
                opts.layers,
            )?),
            None => None,
        };
        let targets = opts.live_targets();
        let live = if targets.any() {
            Some(Live::start(
                &targets,
                &opts.name,
                &recording_id,
                opts.layers,
                opts.live_queue_frames,
            )?)
        } else {
            None
        };
        let summary = RecordingSummary {
            save: opts.save.clone(),
            live_urls: live.as_ref().map(|l| l.urls.clone()).unwrap_or_default(),
            ..Default::default()
        };
        let links = live.as_ref().map_or(0, |l| l.links.len());
        let rec = Recorder {
            links_told: vec![LinkTold::Nothing; links],
            started: Instant::now(),
            opts: opts.clone(),
            scene: *scene,
            file,
            live,
            live_state: LiveState::default(),
            paths: Paths::new(),
            pending: PendingChunk::default(),
            on_belt: VecDeque::new(),
            next_chunk: 0,
            last_frame: 0,
            last_time_s: 0.0,
            summary,
            finished: false,
        };
        let statics = rec.static_items();
        if let Some(f) = &rec.file {
            sink::log_static(f, &statics)?;
        }
        if let Some(l) = &rec.live {
            l.send_static(statics);
        }
        Ok(rec)
    }

    /// The live viewers' URLs (for `--serve`: the one to give `rerun --connect`).
    pub fn live_urls(&self) -> &[String] {
        &self.summary.live_urls
    }

    pub fn options(&self) -> &RecorderOptions {
        &self.opts
    }

    /// The summary so far.
    pub fn summary(&self) -> &RecordingSummary {
        &self.summary
    }

    /// The conveyor drawing and the world's axes.
    fn static_items(&self) -> Vec<Item> {
        let mut out = FrameItems::default();
        out.push(
            &EntityPath::from(paths::WORLD),
            &ViewCoordinates::RIGHT_HAND_Y_UP(),
            false,
        );
        let hw = self.scene.belt_half_width_mm.max(1.0) as f32;
        let y = self.scene.belt_y_mm as f32;
        let len = self.opts.conveyor_length_mm as f32;
        let outline = vec![
            [-hw, y, 0.0],
            [hw, y, 0.0],
            [hw, y, -len],
            [-hw, y, -len],
            [-hw, y, 0.0],
        ];
        out.push(
            &EntityPath::from(format!("{}/belt", paths::CONVEYOR)),
            &LineStrips3D::new([outline])
                .with_colors([[110, 110, 120]])
                .with_radii([Radius::new_ui_points(1.0)]),
            false,
        );
        let marks: Vec<Vec<[f32; 3]>> = (1..)
            .map(|m| m as f32 * 1000.0)
            .take_while(|z| *z < len)
            .map(|z| vec![[-hw, y, -z], [hw, y, -z]])
            .collect();
        if !marks.is_empty() {
            out.push(
                &EntityPath::from(format!("{}/metres", paths::CONVEYOR)),
                &LineStrips3D::new(marks)
                    .with_colors([[70, 70, 80]])
                    .with_radii([Radius::new_ui_points(0.5)]),
                false,
            );
        }
        out.push(
            &EntityPath::from(format!("{}/scanner", paths::CONVEYOR)),
            &LineStrips3D::new([vec![[-hw * 1.1, y, 0.0], [hw * 1.1, y, 0.0]]])
                .with_colors([[255, 40, 40]])
                .with_radii([Radius::new_ui_points(2.0)])
                .with_labels(["scanner"]),
            false,
        );
        out.push(
            &EntityPath::from(format!("{}/discharge", paths::CONVEYOR)),
            &LineStrips3D::new([vec![[-hw * 1.1, y, -len], [hw * 1.1, y, -len]]])
                .with_colors([[90, 160, 255]])
                .with_radii([Radius::new_ui_points(2.0)])
                .with_labels(["discharge"]),
            false,
        );
        out.items
    }

    /// Logs one frame (the layers chosen in the options). Never waits for a live viewer.
    pub fn log_frame(&mut self, f: &FrameOutput) -> Result<(), VizError> {
        let t0 = Instant::now();
        let mut items = self.frame_items(f);
        for text in self.link_notices() {
            eprintln!("flowtwin: warning: {text}");
            if self.opts.layers.contains(Layer::Log) {
                items.push(
                    &self.paths.log,
                    &TextLog::new(text.as_str()).with_level(TextLogLevel::WARN),
                    false,
                );
                self.summary.warnings += 1;
            }
        }
        let r = self.dispatch(items);
        self.summary.frames += 1;
        self.summary.log_time_s += t0.elapsed().as_secs_f64();
        r
    }

    /// What changed on the live viewer links since the last call, for the operator: a viewer that went
    /// away mid-stream (the file goes on), or one that has not answered for a while.
    fn link_notices(&mut self) -> Vec<String> {
        let Some(live) = &self.live else {
            return Vec::new();
        };
        let keeps = match &self.opts.save {
            Some(p) => format!("the recording to {} goes on", p.display()),
            None => "nothing is being saved (no --save)".into(),
        };
        let mut out = Vec::new();
        for (link, told) in live.links.iter().zip(self.links_told.iter_mut()) {
            let state = link
                .state
                .lock()
                .map(|s| s.clone())
                .unwrap_or(LinkState::Connecting);
            match state {
                LinkState::Connected => *told = LinkTold::Connected,
                LinkState::Connecting
                    if *told == LinkTold::Nothing && self.started.elapsed() > CONNECT_PATIENCE =>
                {
                    *told = LinkTold::StillConnecting;
                    out.push(format!(
                        "live viewer at {}: not connected after {} s (rerun keeps trying); {keeps}",
                        link.url,
                        CONNECT_PATIENCE.as_secs()
                    ));
                }
                LinkState::Disconnected(reason) if *told != LinkTold::Gone => {
                    let was = if *told == LinkTold::Connected {
                        "went away"
                    } else {
                        "could not be reached"
                    };
                    *told = LinkTold::Gone;
                    out.push(format!(
                        "live viewer at {} {was} ({reason}): live streaming to it stopped; {keeps}",
                        link.url
                    ));
                }
                _ => {}
            }
        }
        out
    }

    /// Logs a warning on the `log` entity at `frame` (the time of that frame if it was the last one logged).
    pub fn log_warning(&mut self, frame: u64, text: &str) -> Result<(), VizError> {
        if !self.opts.layers.contains(Layer::Log) {
            return Ok(());
        }
        let mut items = FrameItems {
            frame: frame as i64,
            capture_time_s: if frame as i64 == self.last_frame {
                self.last_time_s
            } else {
                self.last_time_s.max(0.0)
            },
            items: Vec::new(),
        };
        items.push(
            &self.paths.log,
            &TextLog::new(text).with_level(TextLogLevel::WARN),
            false,
        );
        self.summary.warnings += 1;
        self.dispatch(items)
    }

    fn frame_items(&mut self, f: &FrameOutput) -> FrameItems {
        let layers = self.opts.layers;
        let p = &self.paths;
        let mut items = FrameItems {
            frame: f.index as i64,
            capture_time_s: f.capture_time_s,
            items: Vec::with_capacity(24),
        };
        self.last_frame = items.frame;
        self.last_time_s = f.capture_time_s;
        let image_frame = f.index.is_multiple_of(self.opts.image_every as u64);

        // The 2-D camera layers.
        if layers.contains(Layer::Roi)
            && image_frame
            && let Some(img) = &f.roi_gray
        {
            let (w, h) = img.dimensions();
            let floor = self.opts.image_floor;
            let bytes: Vec<u8> = if floor == 0 {
                img.as_raw().clone()
            } else {
                img.as_raw()
                    .iter()
                    .map(|&v| if v < floor { 0 } else { v })
                    .collect()
            };
            items.push(
                &p.roi,
                &Image::from_l8(bytes, [w, h]).with_draw_order(DrawOrder(0.0.into())),
                true,
            );
            self.summary.images += 1;
        }
        if layers.contains(Layer::Binary)
            && image_frame
            && let Some(b) = &f.binary
        {
            let img = b.to_gray_image();
            let (w, h) = img.dimensions();
            items.push(
                &p.binary,
                &Image::from_l8(img.into_raw(), [w, h])
                    .with_opacity(0.5)
                    .with_draw_order(DrawOrder(1.0.into())),
                true,
            );
        }
        if layers.contains(Layer::Skeleton)
            && let Some(s) = &f.skeleton
        {
            let pts: Vec<[f32; 2]> = s
                .pixels()
                .map(|(u, v)| [u as f32 + 0.5, v as f32 + 0.5])
                .collect();
            items.push(
                &p.skeleton,
                &Points2D::new(pts)
                    .with_colors([[40, 220, 90]])
                    .with_radii([Radius::new_ui_points(1.0)])
                    .with_draw_order(DrawOrder(2.0.into())),
                true,
            );
        }
        let feature_px: Vec<[f32; 2]> =
            if layers.contains(Layer::Features) || layers.contains(Layer::Polyline) {
                f.features_px
                    .iter()
                    .map(|q| [q.u + 0.5, q.v + 0.5])
                    .collect()
            } else {
                Vec::new()
            };
        if layers.contains(Layer::Polyline) {
            items.push(
                &p.polyline,
                &LineStrips2D::new([feature_px.clone()])
                    .with_colors([[255, 200, 40]])
                    .with_radii([Radius::new_ui_points(1.0)])
                    .with_draw_order(DrawOrder(3.0.into())),
                true,
            );
        }
        if layers.contains(Layer::Features) {
            items.push(
                &p.features,
                &Points2D::new(feature_px)
                    .with_colors([[255, 60, 60]])
                    .with_radii([Radius::new_ui_points(3.0)])
                    .with_draw_order(DrawOrder(4.0.into())),
                true,
            );
        }

        // The moving belt and its contents.
        let z = f.z_mm as f32;
        items.push(
            &p.belt,
            &Transform3D::from_translation([0.0, 0.0, -z]),
            false,
        );
        if layers.contains(Layer::Profiles) {
            let pts: Vec<[f32; 3]> = f
                .profile
                .iter()
                .map(|q| [q.x as f32, q.y as f32, z])
                .collect();
            items.push(
                &p.profiles,
                &Points3D::new(pts)
                    .with_colors([[255, 60, 60]])
                    .with_radii([Radius::new_ui_points(2.5)]),
                true,
            );
        }
        if layers.contains(Layer::Interpolated) {
            let n: usize = f.interpolated.iter().map(|(_, r)| r.len()).sum();
            let mut pts: Vec<[f32; 3]> = Vec::with_capacity(n);
            for (rz, row) in &f.interpolated {
                let rz = *rz as f32;
                pts.extend(row.iter().map(|q| [q.x as f32, q.y as f32, rz]));
            }
            items.push(
                &p.interpolated,
                &Points3D::new(pts)
                    .with_colors([[80, 200, 255]])
                    .with_radii([Radius::new_ui_points(1.2)]),
                true,
            );
        }
        if layers.contains(Layer::Mesh) {
            if let Some(m) = &f.mesh
                && !m.is_empty()
            {
                self.pending.add(m);
                self.pending.frames += 1;
            }
            if self.pending.frames >= self.opts.mesh_chunk_frames.max(1) {
                self.flush_chunk(&mut items);
            }
            // Clear what has left the conveyor.
            let limit = self.opts.conveyor_length_mm as f32;
            while let Some((path, z_max)) = self.on_belt.front() {
                if z - *z_max <= limit {
                    break;
                }
                items.push(path, &Clear::flat(), false);
                self.on_belt.pop_front();
                self.summary.chunks_cleared += 1;
            }
        }

        // Metrics.
        if layers.contains(Layer::Metrics) {
            let m = &f.metrics;
            scalar(&mut items, &self.paths.m_skeleton, m.skeleton_px as f64);
            scalar(&mut items, &self.paths.m_features, m.features as f64);
            scalar(
                &mut items,
                &self.paths.m_interpolated,
                m.interpolated as f64,
            );
            scalar(&mut items, &self.paths.m_triangles, m.triangles as f64);
            scalar(&mut items, &self.paths.m_area, m.area_mm2);
            scalar(&mut items, &self.paths.m_flow, m.volume_flow_m3_h);
            scalar(&mut items, &self.paths.m_cumulative, m.cumulative_volume_m3);
            scalar(&mut items, &self.paths.m_image_us, m.image_stage_us);
            scalar(&mut items, &self.paths.m_geometry_us, m.geometry_stage_us);
            scalar(&mut items, &self.paths.m_speed, f.belt_speed_m_s);
            if let Some(c) = f.captured {
                let ms = c.elapsed().as_secs_f64() * 1e3;
                scalar(&mut items, &self.paths.m_latency, ms);
            }
            if let Some(cs) = &f.cross_section {
                scalar(&mut items, &self.paths.m_offset, cs.centre_offset_mm);
                scalar(&mut items, &self.paths.m_peak, cs.peak_height_mm);
            }
            if let Some(mf) = f.mass_flow_t_h {
                scalar(&mut items, &self.paths.m_mass, mf);
            }
        }
        if layers.contains(Layer::Log) {
            for w in &f.warnings {
                items.push(
                    &self.paths.log,
                    &TextLog::new(w.as_str()).with_level(TextLogLevel::WARN),
                    false,
                );
                self.summary.warnings += 1;
            }
        }
        items
    }

    /// Logs the pending mesh chunk (if any) into `items`.
    fn flush_chunk(&mut self, items: &mut FrameItems) {
        let pending = std::mem::take(&mut self.pending);
        if pending.mesh.indices.is_empty() {
            return;
        }
        let path = EntityPath::from(paths::mesh_chunk(self.next_chunk));
        self.next_chunk += 1;
        let normals = vertex_normals(&pending.mesh.positions, &pending.mesh.indices);
        self.summary.mesh_chunks += 1;
        self.summary.triangles += pending.mesh.indices.len() as u64;
        let MeshChunk {
            positions,
            indices,
            colors,
        } = pending.mesh;
        items.push(
            &path,
            &Mesh3D::new(positions)
                .with_triangle_indices(indices)
                .with_vertex_colors(colors)
                .with_vertex_normals(normals),
            false,
        );
        self.on_belt.push_back((path, pending.z_max));
    }

    /// Sends a frame's items to the file (all) and the live queue (decimated when it is behind).
    fn dispatch(&mut self, items: FrameItems) -> Result<(), VizError> {
        let live_result = self.live.is_some().then(|| self.queue_live(&items));
        if let Some(f) = &self.file {
            sink::log_items(f, &items)?;
        }
        if let Some(Err(notice)) = live_result {
            self.notice(&notice);
        }
        Ok(())
    }

    /// Queues `items` for the live view. Err: a notice for the operator (the view fell behind).
    fn queue_live(&mut self, items: &FrameItems) -> Result<(), String> {
        let Some(live) = &self.live else {
            return Ok(());
        };
        let backlog = live.backlog();
        let cap = live.capacity();
        // Keep every debug frame while the queue is short, every 4th while it is half full, none beyond.
        let keep_debug = if backlog < cap / 4 {
            true
        } else if backlog < cap / 2 {
            items.frame.rem_euclid(4) == 0
        } else {
            false
        };
        let mut out = FrameItems {
            frame: items.frame,
            capture_time_s: items.capture_time_s,
            items: Vec::with_capacity(items.items.len()),
        };
        let mut skipped = false;
        for it in &items.items {
            if it.debug && !keep_debug {
                skipped = true;
            } else {
                out.items.push(it.clone());
            }
        }
        if skipped {
            self.summary.live_frames_decimated += 1;
        }
        // Frames that found the queue full go first, so time stays in order.
        let mut result = Ok(());
        while let Some(d) = self.live_state.deferred.first().cloned() {
            match live.try_send(d) {
                Ok(()) => {
                    self.live_state.deferred.remove(0);
                }
                Err(_) => break,
            }
        }
        let queued = if self.live_state.deferred.is_empty() {
            live.try_send(out)
        } else {
            Err(out)
        };
        if let Err(mut back) = queued {
            back.items.retain(|i| !i.debug);
            self.summary.live_frames_deferred += 1;
            // Bound the memory held for a viewer that has gone away: keep the mesh, drop old metrics.
            if self.live_state.deferred.len() >= 4 * cap {
                for d in self.live_state.deferred.iter_mut().step_by(2) {
                    d.items
                        .retain(|i| i.path.to_string().starts_with(paths::BELT));
                }
            }
            self.live_state.deferred.push(back);
        }
        let behind = skipped || !self.live_state.deferred.is_empty();
        if behind != self.live_state.behind {
            self.live_state.behind = behind;
            result = Err(if behind {
                format!(
                    "live viewer is behind ({backlog} frames queued): dropping debug layers from the live \
                     view (the saved recording keeps everything)"
                )
            } else {
                "live viewer has caught up: all layers again".to_owned()
            });
        }
        result
    }

    fn notice(&mut self, text: &str) {
        let now = Instant::now();
        let recent = self
            .live_state
            .last_notice
            .is_some_and(|t| now.duration_since(t) < Duration::from_secs(5));
        if !recent {
            eprintln!("flowtwin: {text}");
            self.live_state.last_notice = Some(now);
        }
    }

    /// Logs the last mesh chunk, flushes every sink and closes them: the `.rrd` is complete (footer
    /// included) when this returns.
    pub fn finish(mut self) -> Result<RecordingSummary, VizError> {
        self.finish_inner()?;
        Ok(self.summary.clone())
    }

    fn finish_inner(&mut self) -> Result<(), VizError> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        let mut items = FrameItems {
            frame: self.last_frame,
            capture_time_s: self.last_time_s,
            items: Vec::new(),
        };
        if self.opts.layers.contains(Layer::Mesh) {
            self.flush_chunk(&mut items);
        }
        let mut first_err = None;
        if !items.items.is_empty()
            && let Err(e) = self.dispatch(items)
        {
            first_err = Some(e);
        }
        // Live first: its worker may still be sending; a gone viewer gets a bounded wait.
        if let Some(mut live) = self.live.take() {
            let deadline = Instant::now() + Duration::from_secs(10);
            while let Some(d) = self.live_state.deferred.first().cloned() {
                if live.try_send(d).is_ok() {
                    self.live_state.deferred.remove(0);
                } else if Instant::now() > deadline {
                    break;
                } else {
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
            if !live.close(Duration::from_secs(10)) {
                eprintln!(
                    "flowtwin: the live viewer did not take the end of the recording in time"
                );
            }
        }
        if let Some(file) = self.file.take() {
            let path = self.opts.save.clone().unwrap_or_default();
            let flushed = file.flush_blocking();
            // Dropping the last handle joins the writer thread, which writes the footer.
            drop(file);
            if let Err(e) = flushed
                && first_err.is_none()
            {
                first_err = Some(VizError::Finish {
                    path: path.clone(),
                    reason: e.to_string(),
                });
            }
            self.summary.file_bytes = sink::file_size(&path);
            if self.summary.file_bytes.is_none() && first_err.is_none() {
                first_err = Some(VizError::Finish {
                    path,
                    reason: "the file is missing after writing".into(),
                });
            }
        }
        match first_err {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.finish_inner() {
            eprintln!("flowtwin: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_point_up() {
        let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let n = vertex_normals(&pos, &[[0, 1, 2]]);
        assert!(n.iter().all(|v| (v[1] - 1.0).abs() < 1e-6));
    }

    #[test]
    fn urls() {
        assert_eq!(
            sink::normalize_url("127.0.0.1:9876"),
            "rerun+http://127.0.0.1:9876/proxy"
        );
        assert_eq!(
            sink::normalize_url("rerun+http://h:1/proxy"),
            "rerun+http://h:1/proxy"
        );
    }
}
