//! Where the recording goes: the `.rrd` file (everything, in the caller's thread) and the live viewers
//! (`--spawn`, `--connect`, `--serve`: a stream of its own, fed by a worker thread through a bounded queue,
//! so that a slow viewer never holds up the reconstruction).
//!
//! Both streams share one recording id, so a viewer that opens the file and also listens live sees a
//! single recording.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use rerun::sink::{GrpcSink, LogSink};
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder, SerializedComponentBatch};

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

/// What one frame logs.
#[derive(Debug, Clone, Default)]
pub(crate) struct FrameItems {
    pub frame: i64,
    pub capture_time_s: f64,
    pub items: Vec<Item>,
}

impl FrameItems {
    pub fn push(&mut self, path: &EntityPath, arch: &dyn rerun::AsComponents, debug: bool) {
        self.items.push(Item {
            path: path.clone(),
            batches: arch.as_serialized_batches(),
            debug,
        });
    }
}

/// Logs a frame's items on `rec` at the frame's time.
pub(crate) fn log_items(rec: &RecordingStream, f: &FrameItems) -> Result<(), VizError> {
    rec.set_time_sequence(paths::TIMELINE_FRAME, f.frame);
    rec.set_duration_secs(paths::TIMELINE_CAPTURE, f.capture_time_s);
    for item in &f.items {
        rec.log_serialized_batches(item.path.clone(), false, item.batches.iter().cloned())
            .map_err(|source| VizError::Log {
                entity: item.path.to_string(),
                source,
            })?;
    }
    Ok(())
}

pub(crate) fn log_static(rec: &RecordingStream, items: &[Item]) -> Result<(), VizError> {
    for item in items {
        rec.log_serialized_batches(item.path.clone(), true, item.batches.iter().cloned())
            .map_err(|source| VizError::Log {
                entity: item.path.to_string(),
                source,
            })?;
    }
    Ok(())
}

fn builder(name: &str, recording_id: &str, layers: super::Layers) -> RecordingStreamBuilder {
    RecordingStreamBuilder::new(paths::APPLICATION_ID)
        .recording_id(recording_id)
        .recording_name(name)
        .with_blueprint(super::blueprint::default_blueprint(layers))
}

fn quiet_timelines(rec: &RecordingStream) {
    rec.set_log_tick_enabled(false);
    rec.set_log_time_enabled(false);
}

/// The `.rrd` stream. Creates the parent directory if needed.
pub(crate) fn file_stream(
    path: &Path,
    name: &str,
    recording_id: &str,
    layers: super::Layers,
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
    let rec = builder(name, recording_id, layers)
        .save(path)
        .map_err(|source| VizError::Save {
            path: path.to_owned(),
            source,
        })?;
    quiet_timelines(&rec);
    Ok(rec)
}

/// Where the live stream goes.
#[derive(Debug, Clone, Default)]
pub(crate) struct LiveTargets {
    pub spawn: bool,
    pub spawn_port: u16,
    pub connect: Option<String>,
    pub serve: bool,
    pub serve_port: u16,
}

impl LiveTargets {
    pub fn any(&self) -> bool {
        self.spawn || self.connect.is_some() || self.serve
    }
}

/// A gRPC proxy URL from what the user typed: a full `rerun+http://host:port/proxy` URL, or `host:port`.
pub fn normalize_url(url: &str) -> String {
    let u = url.trim();
    if u.contains("://") {
        u.to_owned()
    } else {
        format!("rerun+http://{u}/proxy")
    }
}

/// The state of the connection to a viewer we stream to (`--spawn`, `--connect`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkState {
    Connecting,
    Connected,
    /// The viewer went away (or never answered); rerun makes no new attempt.
    Disconnected(String),
}

/// A viewer link as the recorder sees it: its URL, its state, and when we started.
#[derive(Debug, Clone)]
pub(crate) struct Link {
    pub url: String,
    pub state: Arc<Mutex<LinkState>>,
}

/// A [`GrpcSink`] that publishes its connection state after every message, so the recorder can tell
/// the operator when the viewer went away (rerun's SDK itself only writes that to its log, which
/// nobody reads, and silently drops what is sent after it).
struct WatchedGrpcSink {
    inner: GrpcSink,
    state: Arc<Mutex<LinkState>>,
}

impl WatchedGrpcSink {
    fn publish(&self) {
        use rerun::sink::GrpcSinkConnectionState as S;
        let now = match self.inner.status() {
            S::Connecting { .. } => LinkState::Connecting,
            S::Connected => LinkState::Connected,
            S::Disconnected(Ok(())) => {
                LinkState::Disconnected("the viewer closed the connection".into())
            }
            S::Disconnected(Err(e)) => LinkState::Disconnected(e.to_string()),
        };
        if let Ok(mut s) = self.state.lock() {
            *s = now;
        }
    }
}

impl LogSink for WatchedGrpcSink {
    fn send(&self, msg: rerun::log::LogMsg) {
        self.inner.send(msg);
        self.publish();
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), rerun::sink::SinkFlushError> {
        let r = self.inner.flush_blocking(timeout);
        self.publish();
        r
    }

    fn default_batcher_config(&self) -> rerun::log::ChunkBatcherConfig {
        self.inner.default_batcher_config()
    }
}

fn watched(url: &str, links: &mut Vec<Link>) -> Result<Box<dyn LogSink>, VizError> {
    let state = Arc::new(Mutex::new(LinkState::Connecting));
    links.push(Link {
        url: url.to_owned(),
        state: state.clone(),
    });
    Ok(Box::new(WatchedGrpcSink {
        inner: grpc_sink(url)?,
        state,
    }))
}

/// The live sinks, their URLs and the watched viewer links.
type Sinks = (Vec<Box<dyn LogSink>>, Vec<String>, Vec<Link>);

fn live_sinks(t: &LiveTargets) -> Result<Sinks, VizError> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    let mut urls = Vec::new();
    let mut links = Vec::new();
    if t.serve {
        if t.spawn && t.spawn_port == t.serve_port {
            return Err(VizError::Options(format!(
                "--spawn and --serve both want port {}: the spawned viewer listens there itself; \
                 use one of them or another --serve port",
                t.serve_port
            )));
        }
        // The server binds in a background thread and only logs a failure: check the port first.
        std::net::TcpListener::bind(("0.0.0.0", t.serve_port)).map_err(|source| {
            VizError::Serve {
                addr: format!("0.0.0.0:{}", t.serve_port),
                source,
            }
        })?;
        let server = rerun::grpc_server::GrpcServerSink::new(
            "0.0.0.0",
            t.serve_port,
            rerun::ServerOptions {
                memory_limit: rerun::MemoryLimit::from_fraction_of_total(0.25),
                ..Default::default()
            },
        )
        .map_err(|e| VizError::Options(format!("cannot serve on 0.0.0.0:{}: {e}", t.serve_port)))?;
        urls.push(format!("rerun+http://127.0.0.1:{}/proxy", t.serve_port));
        sinks.push(Box::new(server));
    }
    if t.spawn {
        let opts = rerun::SpawnOptions {
            port: t.spawn_port,
            ..Default::default()
        };
        let info = rerun::spawn(&opts).map_err(VizError::Spawn)?;
        let url = format!("rerun+http://127.0.0.1:{}/proxy", info.port);
        sinks.push(watched(&url, &mut links)?);
        urls.push(url);
    }
    if let Some(url) = &t.connect {
        let url = normalize_url(url);
        sinks.push(watched(&url, &mut links)?);
        urls.push(url);
    }
    Ok((sinks, urls, links))
}

fn grpc_sink(url: &str) -> Result<GrpcSink, VizError> {
    let uri: rerun::external::re_uri::ProxyUri = url.parse().map_err(|e| VizError::BadUrl {
        url: url.to_owned(),
        reason: format!("{e} (expected e.g. rerun+http://127.0.0.1:9876/proxy or 127.0.0.1:9876)"),
    })?;
    Ok(GrpcSink::new(uri))
}

enum LiveMsg {
    Static(Vec<Item>),
    Frame(FrameItems),
}

/// The live stream's queue and worker thread.
pub(crate) struct Live {
    tx: Option<Sender<LiveMsg>>,
    capacity: usize,
    worker: Option<JoinHandle<()>>,
    done: Receiver<()>,
    pub urls: Vec<String>,
    /// The viewers streamed to, watched for going away.
    pub links: Vec<Link>,
}

impl Live {
    pub fn start(
        targets: &LiveTargets,
        name: &str,
        recording_id: &str,
        layers: super::Layers,
        capacity: usize,
    ) -> Result<Live, VizError> {
        let (sinks, urls, links) = live_sinks(targets)?;
        // A set of sinks batches like the slowest of them (200 ms); a live view wants every frame now.
        let rec = builder(name, recording_id, layers)
            .batcher_config(rerun::log::ChunkBatcherConfig::LOW_LATENCY)
            .set_sinks(sinks)
            .map_err(|source| VizError::Live {
                urls: urls.join(", "),
                source,
            })?;
        quiet_timelines(&rec);
        let capacity = capacity.max(4);
        let (tx, rx) = crossbeam_channel::bounded::<LiveMsg>(capacity);
        let (done_tx, done) = crossbeam_channel::bounded::<()>(1);
        let worker = std::thread::Builder::new()
            .name("flowtwin-live-view".into())
            .spawn(move || {
                for msg in rx {
                    let r = match &msg {
                        LiveMsg::Static(items) => log_static(&rec, items),
                        LiveMsg::Frame(f) => log_items(&rec, f),
                    };
                    if let Err(e) = r {
                        eprintln!("flowtwin: live view: {e}");
                    }
                }
                // Give the viewers a moment to take the tail, then let go (a gone viewer must not hang us).
                if let Err(e) = rec.flush_with_timeout(Duration::from_secs(3)) {
                    eprintln!("flowtwin: live view: not everything reached the viewer: {e}");
                }
                drop(rec);
                done_tx.send(()).ok();
            })
            .map_err(VizError::Thread)?;
        Ok(Live {
            tx: Some(tx),
            capacity,
            worker: Some(worker),
            done,
            urls,
            links,
        })
    }

    /// Frames waiting for the live stream.
    pub fn backlog(&self) -> usize {
        self.tx.as_ref().map_or(0, |t| t.len())
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Static items are few and must arrive: this one waits for room.
    pub fn send_static(&self, items: Vec<Item>) {
        if let Some(tx) = &self.tx {
            tx.send(LiveMsg::Static(items)).ok();
        }
    }

    /// Hands a frame to the worker without waiting; gives it back when the queue is full.
    pub fn try_send(&self, f: FrameItems) -> Result<(), FrameItems> {
        let Some(tx) = &self.tx else { return Ok(()) };
        match tx.try_send(LiveMsg::Frame(f)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(LiveMsg::Frame(f)))
            | Err(TrySendError::Disconnected(LiveMsg::Frame(f))) => Err(f),
            Err(_) => Ok(()),
        }
    }

    /// Closes the queue and waits (a bounded time) for the worker to pass everything on.
    pub fn close(&mut self, wait: Duration) -> bool {
        self.tx = None;
        let ok = self.done.recv_timeout(wait).is_ok();
        if ok && let Some(w) = self.worker.take() {
            w.join().ok();
        }
        ok
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if self.tx.is_some() {
            self.close(Duration::from_secs(10));
        }
    }
}

/// The size of a finished file, if it can be read.
pub(crate) fn file_size(path: &PathBuf) -> Option<u64> {
    std::fs::metadata(path).ok().map(|m| m.len())
}
