//! The live view: a stream of its own, fed by a worker thread through a bounded queue, so that a slow
//! viewer never holds up the reconstruction. When the queue fills, debug layers are decimated, then
//! dropped; a frame that finds the queue full keeps its essential items (mesh, metrics, warnings) for
//! the next frame that fits. The saved file always has everything.

use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TrySendError};

use super::grpc::{Link, LinkState, LiveTargets, live_sinks};
use super::items::{For, FrameItems, Item, log_items, log_static};
use super::paths::entity;
use super::{Layout, VizError, quiet, stream_builder};

/// The live stream's batching: a chunk per entity every 50 ms (3 frames at 60 fps). Rerun's
/// low-latency setting (a chunk per entity per frame) sends each chunk's schema with every frame,
/// several times the bytes, more than a software-rendered browser viewer takes in
/// (docs/benchmarks.md has the figures).
const LIVE_BATCHING: rerun::log::ChunkBatcherConfig = rerun::log::ChunkBatcherConfig {
    flush_tick: Duration::from_millis(50),
    max_bytes_in_flight: LIVE_BYTES_IN_FLIGHT,
    ..rerun::log::ChunkBatcherConfig::LOW_LATENCY
};

/// The live batcher's bytes in flight before logging waits: rerun's 100 MiB default is minutes of the
/// live stream held in memory for a viewer that stalled; this is a few seconds, after which the live
/// queue decimates and holds back (below).
const LIVE_BYTES_IN_FLIGHT: u64 = 8 * 1024 * 1024;

/// A live viewer not connected after this long gets a warning (rerun keeps trying).
const CONNECT_PATIENCE: Duration = Duration::from_secs(5);

enum LiveMsg {
    Static(Vec<Item>),
    Frame(FrameItems),
}

/// What was told about a live viewer link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LinkTold {
    Nothing,
    StillConnecting,
    Connected,
    Gone,
}

/// The live stream's queue, worker thread and viewer links.
pub(crate) struct Live {
    tx: Option<Sender<LiveMsg>>,
    capacity: usize,
    worker: Option<JoinHandle<()>>,
    done: Receiver<()>,
    pub urls: Vec<String>,
    /// The web viewer's HTTP server (`--serve-web`), up while the stream is.
    _web: Option<super::web::WebViewer>,
    /// The viewers streamed to, watched for going away, with what the operator was last told.
    links: Vec<(Link, LinkTold)>,
    started: Instant,
    /// Essential items of frames that found the queue full, sent with the next frame that fits.
    deferred: Vec<FrameItems>,
    behind: bool,
    last_notice: Option<Instant>,
    /// Frames whose essentials were let go because the view stalled for long.
    pub lost_frames: u64,
    /// The gRPC server's side of the stream (`--serve-grpc`, `--serve-web`): what it left out at
    /// the end, and the flag that ends its waiting.
    server: Option<std::sync::Arc<super::grpc::ServerStats>>,
}

/// What queueing one frame did.
#[derive(Debug, Default)]
pub(crate) struct Queued {
    /// The frame's debug items were left out.
    pub decimated: bool,
    /// The frame found the queue full: its essentials wait for the next frame.
    pub deferred: bool,
    /// For the operator: the view fell behind or caught up (at most one line per 5 s).
    pub notice: Option<String>,
}

impl Live {
    pub fn start(
        targets: &LiveTargets,
        name: &str,
        recording_id: &str,
        layout: &Layout,
        capacity: usize,
    ) -> Result<Live, VizError> {
        let super::grpc::Sinks {
            sinks,
            urls,
            links,
            web,
            server,
        } = live_sinks(targets)?;
        // A set of sinks batches like the slowest of them (200 ms); a live view wants every frame now.
        let rec = stream_builder(name, recording_id)
            .batcher_config(LIVE_BATCHING)
            .set_sinks(sinks)
            .map(quiet)
            .and_then(|rec| layout.send(&rec).map(|()| rec))
            .map_err(|source| VizError::Live {
                urls: urls.join(", "),
                source,
            })?;
        let capacity = capacity.max(4);
        let (tx, rx) = crossbeam_channel::bounded::<LiveMsg>(capacity);
        let (done_tx, done) = crossbeam_channel::bounded::<()>(1);
        let worker = std::thread::Builder::new()
            .name("flowtwin-live-view".into())
            .spawn(move || {
                for msg in rx {
                    let r = match &msg {
                        LiveMsg::Static(items) => log_static(&rec, items),
                        LiveMsg::Frame(f) => log_items(&rec, f, For::Live).map(|_| ()),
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
            _web: web,
            links: links.into_iter().map(|l| (l, LinkTold::Nothing)).collect(),
            started: Instant::now(),
            deferred: Vec::new(),
            behind: false,
            last_notice: None,
            lost_frames: 0,
            server,
        })
    }

    /// Static items are few and must arrive: this one waits for room.
    pub fn send_static(&self, items: Vec<Item>) {
        if let Some(tx) = &self.tx {
            tx.send(LiveMsg::Static(items)).ok();
        }
    }

    /// Queues a frame without waiting: every debug item while the queue is short, every 4th frame's
    /// while it is half full, none beyond; essentials always, in time order.
    pub fn queue(&mut self, items: &FrameItems) -> Queued {
        let backlog = self.tx.as_ref().map_or(0, |t| t.len());
        let cap = self.capacity;
        let keep_debug = if backlog < cap / 4 {
            true
        } else if backlog < cap / 2 {
            items.frame.rem_euclid(4) == 0
        } else {
            false
        };
        let mut queued = Queued::default();
        let out = if keep_debug {
            items.clone()
        } else {
            queued.decimated = items.has_debug();
            items.essentials()
        };
        // Frames that found the queue full go first, so time stays in order.
        while let Some(d) = self.deferred.first().cloned() {
            if self.try_send(d).is_err() {
                break;
            }
            self.deferred.remove(0);
        }
        let sent = if self.deferred.is_empty() {
            self.try_send(out)
        } else {
            Err(out)
        };
        if let Err(back) = sent {
            queued.deferred = true;
            self.defer(back.essentials());
        }
        let behind = queued.decimated || !self.deferred.is_empty();
        if behind != self.behind {
            self.behind = behind;
            queued.notice = self.throttled(if behind {
                format!(
                    "live viewer is behind ({backlog} frames queued): dropping debug layers from the live \
                     view (the saved recording keeps everything)"
                )
            } else {
                "live viewer has caught up: all layers again".to_owned()
            });
        }
        queued
    }

    /// Keeps a frame's essentials for later, bounding what is held for a viewer that stalls: past
    /// 4 queues' worth every other old frame keeps its mesh only; past 16 the oldest half goes (the
    /// live twin gets a gap there; the saved recording has it).
    fn defer(&mut self, frame: FrameItems) {
        if self.deferred.len() >= 4 * self.capacity {
            for d in self.deferred.iter_mut().step_by(2) {
                d.items.retain(|i| i.path.starts_with(&entity::BELT));
            }
        }
        if self.deferred.len() >= 16 * self.capacity {
            let half = self.deferred.len() / 2;
            self.deferred.drain(..half);
            self.lost_frames += half as u64;
        }
        self.deferred.push(frame);
    }

    /// Chunks the gRPC server left out at the end (a stalled viewer had not taken its queue).
    pub fn server_dropped(&self) -> u64 {
        self.server
            .as_ref()
            .map_or(0, |s| s.dropped.load(std::sync::atomic::Ordering::Relaxed))
    }

    fn throttled(&mut self, text: String) -> Option<String> {
        let now = Instant::now();
        let recent = self
            .last_notice
            .is_some_and(|t| now.duration_since(t) < Duration::from_secs(5));
        (!recent).then(|| {
            self.last_notice = Some(now);
            text
        })
    }

    /// Hands a frame to the worker without waiting; gives it back when the queue is full.
    fn try_send(&self, f: FrameItems) -> Result<(), FrameItems> {
        let Some(tx) = &self.tx else { return Ok(()) };
        match tx.try_send(LiveMsg::Frame(f)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(LiveMsg::Frame(f)))
            | Err(TrySendError::Disconnected(LiveMsg::Frame(f))) => Err(f),
            Err(_) => Ok(()),
        }
    }

    /// What changed on the viewer links since the last call, for the operator: a viewer that went
    /// away mid-stream, or one that has not answered for a while. `keeps` says what goes on.
    pub fn link_notices(&mut self, keeps: &str) -> Vec<String> {
        let waited = self.started.elapsed() > CONNECT_PATIENCE;
        let mut out = Vec::new();
        for (link, told) in &mut self.links {
            let state = link
                .state
                .lock()
                .map(|s| s.clone())
                .unwrap_or(LinkState::Connecting);
            match state {
                LinkState::Connected => *told = LinkTold::Connected,
                LinkState::Connecting if *told == LinkTold::Nothing && waited => {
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

    /// Sends what is still deferred (a bounded wait), closes the queue and waits a bounded time for
    /// the worker to pass everything on. `false`: the viewer did not take the end in time.
    pub fn close(&mut self, wait: Duration) -> bool {
        let deadline = Instant::now() + wait;
        while let Some(d) = self.deferred.first().cloned() {
            if self.try_send(d).is_ok() {
                self.deferred.remove(0);
            } else if Instant::now() > deadline {
                break;
            } else {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        // From here a stalled server no longer holds the stream up: what it cannot take is left out.
        if let Some(s) = &self.server {
            s.closing.store(true, std::sync::atomic::Ordering::Relaxed);
        }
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
