//! [`Recorder`]: logs [`FrameOutput`]s to the `.rrd` (everything, in the caller's thread) and to the
//! live view (through its queue, never waiting for a viewer).

use std::time::{Duration, Instant};

use super::chunks::MeshChunks;
use super::file::RrdFile;
use super::items::{For, FrameItems};
use super::live::Live;
use super::{
    Layer, MeshDetail, RecorderOptions, RecordingSummary, SceneInfo, VizError, conveyor, frame,
    paths,
};
use flowtwin_pipeline::FrameOutput;

/// Logs [`FrameOutput`]s to the `.rrd` and/or live viewers. Finish it with [`Recorder::finish`]; if it is
/// dropped instead (an error path, a panic unwinding) the file is still finalised.
pub struct Recorder {
    opts: RecorderOptions,
    file: Option<RrdFile>,
    live: Option<Live>,
    /// The mesh chunks of the file and of the live view.
    file_chunks: MeshChunks,
    live_chunks: MeshChunks,
    last_frame: i64,
    last_time_s: f64,
    summary: RecordingSummary,
    finished: bool,
    /// The last mesh chunks were logged (at the end).
    chunks_flushed: bool,
    /// The last frame's `wall_time` (ns since the epoch).
    last_wall_ns: i64,
    /// When the belt speed was last logged, and its value (capture time s, m/s).
    speed_logged: Option<(f64, f64)>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("opts", &self.opts)
            .field("summary", &self.summary)
            .finish_non_exhaustive()
    }
}

/// What every sink gets once: the conveyor's drawing, the metrics' series (under the layout's
/// prefix) and the recording's properties.
fn static_items(
    opts: &RecorderOptions,
    scene: &SceneInfo,
    layout: &super::Layout,
) -> Vec<crate::items::Item> {
    let mut statics = conveyor::drawing(scene, opts.conveyor_length_mm);
    if opts.layers.contains(Layer::Metrics) {
        // Under a prefix (the plant's conveyors in one chart) its last part names the series.
        let who = layout.prefix.rsplit('/').next().unwrap_or("");
        statics.extend(frame::metric_series(who));
    }
    for item in &mut statics {
        prefix_path(&layout.prefix, &mut item.path);
    }
    statics.extend(frame::properties(&opts.properties));
    statics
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
        let recording_id = opts.recording_id.clone().unwrap_or_else(|| {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos());
            format!("{}-{nanos:x}-{:x}", opts.name, std::process::id())
        });
        let layout = super::Layout::new(
            opts.layers,
            opts.entity_prefix.trim_matches('/').to_owned(),
            opts.plant.clone(),
            Some(super::blueprint::Eye::behind_scanner(
                scene.belt_half_width_mm,
                scene.belt_y_mm,
                opts.conveyor_length_mm,
            )),
        );
        let statics = static_items(opts, scene, &layout);
        let part_s = opts.part_minutes.map(|m| m * 60.0);
        let file = opts
            .save
            .as_deref()
            .map(|path| {
                RrdFile::create(
                    path,
                    &opts.name,
                    &recording_id,
                    layout.clone(),
                    part_s,
                    statics.clone(),
                )
            })
            .transpose()?;
        let targets = opts.live_targets();
        let live = targets
            .any()
            .then(|| {
                Live::start(
                    &targets,
                    &opts.name,
                    &recording_id,
                    &layout,
                    opts.live_queue_frames,
                )
            })
            .transpose()?;
        if let Some(l) = &live {
            l.send_static(statics);
        }
        Ok(Recorder {
            summary: RecordingSummary {
                save: opts.save.clone(),
                live_urls: live.as_ref().map(|l| l.urls.clone()).unwrap_or_default(),
                ..Default::default()
            },
            opts: opts.clone(),
            file,
            live,
            file_chunks: MeshChunks::new(For::File, paths::BELT_MESH, false),
            live_chunks: MeshChunks::new(For::Live, paths::BELT_MESH_LIVE, true),
            last_frame: 0,
            last_time_s: 0.0,
            finished: false,
            chunks_flushed: false,
            last_wall_ns: 0,
            speed_logged: None,
        })
    }

    /// The live viewers' URLs (for `--serve-grpc`: the one to give `rerun --connect`; for `--serve-web`: the page).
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

    /// Logs one frame (the layers chosen in the options). Never waits for a live viewer.
    pub fn log_frame(&mut self, f: &FrameOutput) -> Result<(), VizError> {
        let t0 = Instant::now();
        let mut items = self.frame_items(f);
        for text in self.link_notices() {
            eprintln!("flowtwin: warning: {text}");
            self.warning(&mut items, &text);
        }
        let r = self.dispatch(items);
        self.summary.frames += 1;
        self.summary.log_time_s += t0.elapsed().as_secs_f64();
        r
    }

    /// Logs a warning on the `log` entity at `frame` (at the last frame's time if it was the last one
    /// logged).
    pub fn log_warning(&mut self, frame: u64, text: &str) -> Result<(), VizError> {
        let mut items = FrameItems::at(frame as i64, self.last_time_s.max(0.0));
        if self.last_wall_ns > 0 {
            items.wall_time_ns = self.last_wall_ns;
        }
        self.warning(&mut items, text);
        if items.items.is_empty() {
            return Ok(());
        }
        self.dispatch(items)
    }

    /// Logs a layer of the caller's own on `entity` at frame `f`'s time, into the same recording (file
    /// and live view; a live view that falls behind drops it first, like the debug layers).
    pub fn log_custom(
        &mut self,
        f: &FrameOutput,
        entity: &str,
        archetype: &dyn rerun::AsComponents,
    ) -> Result<(), VizError> {
        let mut items = FrameItems::at(f.index as i64, f.capture_time_s);
        items.push(&rerun::EntityPath::from(entity), archetype, true);
        self.dispatch(items)
    }

    fn warning(&mut self, items: &mut FrameItems, text: &str) {
        if self.opts.layers.contains(Layer::Log) {
            frame::warning(items, text);
            self.summary.warnings += 1;
        }
    }

    fn frame_items(&mut self, f: &FrameOutput) -> FrameItems {
        let layers = self.opts.layers;
        let mut items = FrameItems::at(f.index as i64, f.capture_time_s);
        if let Some(c) = f.captured {
            items.wall_time_ns -= c.elapsed().as_nanos() as i64;
        }
        // The timeline runs forward like the frames (a capture instant read a little late must not
        // put a frame before the one logged before it).
        items.wall_time_ns = items.wall_time_ns.max(self.last_wall_ns);
        self.last_wall_ns = items.wall_time_ns;
        // A frame logs up to ~20 items: one allocation.
        items.items.reserve(24);
        self.last_frame = items.frame;
        self.last_time_s = f.capture_time_s;
        let image_frame = f.index.is_multiple_of(self.opts.image_every as u64);
        if image_frame
            && layers.contains(Layer::Roi)
            && let Some(img) = &f.roi_gray
        {
            frame::roi_image(
                &mut items,
                img,
                self.opts.image_floor,
                self.opts.image_codec,
                self.opts.image_quality,
            );
            self.summary.images += 1;
        }
        if image_frame && layers.contains(Layer::Binary) {
            frame::binary_image(&mut items, f);
        }
        // The debug layers are built on every `debug_every`-th frame only.
        let sample = f.index.is_multiple_of(self.opts.debug_every.max(1) as u64);
        if sample && layers.contains(Layer::Skeleton) {
            frame::skeleton(&mut items, f);
        }
        if sample && (layers.contains(Layer::Features) || layers.contains(Layer::Polyline)) {
            let pixels = frame::feature_pixels(f);
            if layers.contains(Layer::Polyline) {
                frame::polyline(&mut items, &pixels);
            }
            if layers.contains(Layer::Features) {
                frame::features(&mut items, pixels);
            }
        }
        let z = f.z_mm as f32;
        frame::belt_transform(&mut items, z);
        if sample && layers.contains(Layer::Profiles) {
            frame::profiles(&mut items, f);
        }
        if sample && layers.contains(Layer::Interpolated) {
            frame::interpolated(&mut items, f);
        }
        if layers.contains(Layer::Mesh) {
            let length = self.opts.conveyor_length_mm as f32;
            let strip = match self.opts.mesh_detail {
                MeshDetail::Rows => f.coarse_mesh.as_ref().or(f.mesh.as_ref()),
                MeshDetail::Full => f.mesh.as_ref(),
            };
            if self.file.is_some() {
                let per_chunk = self.opts.file_mesh_chunk_frames;
                self.file_chunks
                    .frame(strip, per_chunk, z, length, &mut items);
            }
            if self.live.is_some() {
                let per_chunk = self.opts.mesh_chunk_frames;
                self.live_chunks
                    .frame(strip, per_chunk, z, length, &mut items);
            }
            self.count_chunks();
        }
        if layers.contains(Layer::Metrics) {
            let speed = frame::speed_due(f, self.speed_logged);
            if speed {
                self.speed_logged = Some((f.capture_time_s, f.belt_speed_m_s));
            }
            frame::metrics(&mut items, f, speed, sample);
        }
        for w in &f.warnings {
            self.warning(&mut items, w);
        }
        items
    }

    /// The summary counts the file's chunks, or the live view's when nothing is saved.
    fn count_chunks(&mut self) {
        let c = if self.file.is_some() {
            &self.file_chunks
        } else {
            &self.live_chunks
        };
        self.summary.mesh_chunks = c.logged;
        self.summary.triangles = c.triangles;
        self.summary.chunks_cleared = c.cleared;
    }

    /// What changed on the live viewer links, for the operator (a viewer gone, one not answering).
    fn link_notices(&mut self) -> Vec<String> {
        let keeps = match &self.opts.save {
            Some(p) => format!("the recording to {} goes on", p.display()),
            None => "nothing is being saved (no --save)".into(),
        };
        self.live
            .as_mut()
            .map(|l| l.link_notices(&keeps))
            .unwrap_or_default()
    }

    /// Sends a frame's items to the file (all) and the live queue (decimated when it is behind).
    fn dispatch(&mut self, mut items: FrameItems) -> Result<(), VizError> {
        let prefix = self.opts.entity_prefix.trim_matches('/');
        if !prefix.is_empty() {
            for item in &mut items.items {
                prefix_path(prefix, &mut item.path);
            }
        }
        if let Some(live) = &mut self.live {
            let queued = live.queue(&items);
            self.summary.live_frames_decimated += u64::from(queued.decimated);
            self.summary.live_frames_deferred += u64::from(queued.deferred);
            if let Some(text) = queued.notice {
                eprintln!("flowtwin: {text}");
            }
        }
        if let Some(f) = &mut self.file {
            f.log(&items)?;
        }
        Ok(())
    }

    /// Logs the last mesh chunk, flushes every sink and closes them: the `.rrd` is complete (footer
    /// included) when this returns.
    pub fn finish(mut self) -> Result<RecordingSummary, VizError> {
        self.finish_inner()?;
        Ok(self.summary.clone())
    }

    /// Logs the last mesh chunk and finishes the `.rrd` (footer included), keeping the live view
    /// going: a served recording stays served after its input ends, its file already complete.
    pub fn finish_file(&mut self) -> Result<(), VizError> {
        let flushed = self.flush_chunks();
        let closed = self.close_file();
        flushed.and(closed)
    }

    /// The mesh chunks still pending, logged (once).
    fn flush_chunks(&mut self) -> Result<(), VizError> {
        if self.chunks_flushed {
            return Ok(());
        }
        self.chunks_flushed = true;
        let mut items = FrameItems::at(self.last_frame, self.last_time_s);
        if self.last_wall_ns > 0 {
            items.wall_time_ns = self.last_wall_ns;
        }
        if self.opts.layers.contains(Layer::Mesh) {
            self.file_chunks.flush(&mut items);
            self.live_chunks.flush(&mut items);
            self.count_chunks();
        }
        if items.items.is_empty() {
            return Ok(());
        }
        self.dispatch(items)
    }

    fn close_file(&mut self) -> Result<(), VizError> {
        let Some(mut file) = self.file.take() else {
            return Ok(());
        };
        match file.finish() {
            Ok(parts) => {
                self.summary.file_bytes = Some(parts.iter().map(|(_, b)| b).sum());
                self.summary.parts = parts.iter().map(|(p, _)| p.clone()).collect();
                Ok(())
            }
            Err(e) => {
                self.summary.parts = file.done.iter().map(|(p, _)| p.clone()).collect();
                Err(e)
            }
        }
    }

    fn finish_inner(&mut self) -> Result<(), VizError> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        let mut first_err = self.flush_chunks().err();
        // Live first: its worker may still be sending; a gone viewer gets a bounded wait.
        if let Some(mut live) = self.live.take() {
            if !live.close(Duration::from_secs(10)) {
                eprintln!(
                    "flowtwin: the live viewer did not take the end of the recording in time"
                );
            }
            self.summary.live_frames_lost = live.lost_frames;
            self.summary.live_chunks_dropped = live.server_dropped();
        }
        if let Err(e) = self.close_file() {
            first_err.get_or_insert(e);
        }
        first_err.map_or(Ok(()), Err)
    }
}

/// `path` under `prefix` (none when empty).
fn prefix_path(prefix: &str, path: &mut rerun::EntityPath) {
    if !prefix.is_empty() {
        *path = rerun::EntityPath::from(prefix).join(path);
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.finish_inner() {
            eprintln!("flowtwin: {e}");
        }
    }
}
