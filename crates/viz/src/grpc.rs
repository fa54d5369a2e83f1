//! The live sinks: a viewer spawned from PATH (`--spawn`), a viewer or proxy at a URL (`--connect`), and
//! a gRPC server of our own viewers connect to (`--serve-grpc`, with the web viewer for `--serve-web`), and
//! standard output (`--stdout`). Viewer links are watched so the operator is
//! told when a viewer goes away.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use rerun::sink::{GrpcSink, LogSink};

use super::VizError;

/// Where the live stream goes.
#[derive(Debug, Clone)]
pub(crate) struct LiveTargets {
    pub spawn: bool,
    pub spawn_port: u16,
    pub connect: Option<String>,
    pub serve: bool,
    pub bind: std::net::IpAddr,
    pub serve_port: u16,
    /// Serve the web viewer on this port (with the gRPC server).
    pub web_port: Option<u16>,
    /// Write the stream to standard output (to pipe into `rerun -`).
    pub stdout: bool,
    /// How much history the gRPC server keeps for viewers that connect later (rerun's syntax:
    /// `512MiB`, `2GB`, `10%`); beyond it the oldest goes.
    pub history: String,
}

impl LiveTargets {
    pub fn any(&self) -> bool {
        self.spawn || self.connect.is_some() || self.serve || self.web_port.is_some() || self.stdout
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

/// The live sinks, their URLs, the watched viewer links and the web viewer's server.
pub(crate) struct Sinks {
    pub sinks: Vec<Box<dyn LogSink>>,
    pub urls: Vec<String>,
    pub links: Vec<Link>,
    pub web: Option<super::web::WebViewer>,
    /// What the gRPC server left out for slow viewers (`--serve-grpc`, `--serve-web`).
    pub server: Option<Arc<ServerStats>>,
}

pub(crate) fn live_sinks(t: &LiveTargets) -> Result<Sinks, VizError> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    let mut urls = Vec::new();
    let mut links = Vec::new();
    let mut web = None;
    let mut stats = None;
    if let Some(port) = t.web_port
        && port == t.serve_port
    {
        return Err(VizError::Options(format!(
            "--web-port and --grpc-port are both {port}: the web viewer and its gRPC stream need a \
             port each"
        )));
    }
    if t.serve || t.web_port.is_some() {
        if t.spawn && t.spawn_port == t.serve_port {
            return Err(VizError::Options(format!(
                "--spawn and --serve-grpc both want port {}: the spawned viewer listens there itself; \
                 use one of them or another --grpc-port",
                t.serve_port
            )));
        }
        let (server, url) = grpc_server(t.bind, t.serve_port, t.web_port, &t.history)?;
        urls.push(url);
        stats = Some(server.stats.clone());
        sinks.push(Box::new(server));
        if let Some(port) = t.web_port {
            let viewer = super::web::serve(t.bind, port, t.serve_port)?;
            urls.push(viewer.url.clone());
            web = Some(viewer);
        }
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
    if t.stdout {
        use std::io::IsTerminal as _;
        if std::io::stdout().is_terminal() {
            return Err(VizError::Options(
                "--stdout: standard output is a terminal; pipe it into a viewer: \
                 flowtwin run --stdout | rerun -"
                    .into(),
            ));
        }
        // flowtwin's writer: a reader that goes away fails the flushes instead of hanging them.
        let sink = super::rrd_writer::RrdWriter::new(std::io::stdout())
            .map_err(|e| VizError::Options(format!("--stdout: {e}")))?;
        sinks.push(Box::new(sink));
        urls.push("standard output".into());
    }
    Ok(Sinks {
        sinks,
        urls,
        links,
        web,
        server: stats,
    })
}

/// A gRPC server on `bind:port` (viewers connect to it, and SDKs stream into it), and the URL to give
/// `rerun --connect`.
fn grpc_server(
    bind: std::net::IpAddr,
    port: u16,
    web_port: Option<u16>,
    history: &str,
) -> Result<(ServerSink, String), VizError> {
    let memory_limit = rerun::MemoryLimit::parse(history).map_err(|e| {
        VizError::Options(format!(
            "--grpc-history {history:?}: {e} (e.g. 512MiB, 2GB or 10%)"
        ))
    })?;
    // The server binds in a background thread and only logs a failure: check the port first.
    let addr = std::net::SocketAddr::new(bind, port);
    std::net::TcpListener::bind(addr).map_err(|source| VizError::Serve {
        addr: addr.to_string(),
        source,
    })?;
    let server = ServerSink::new(
        addr,
        rerun::ServerOptions {
            // A viewer that connects to a live twin wants the belt as it is now, then the history.
            playback_behavior: rerun::PlaybackBehavior::NewestFirst,
            memory_limit,
            // The web viewer's page comes from our own port: its origin on any host name must be
            // let in (rerun's default lets in localhost and 127.0.0.1 only).
            cors_allowed_origins: web_port
                .map(|p| vec![format!("http://*:{p}"), format!("https://*:{p}")])
                .unwrap_or_default(),
        },
    )?;
    // What viewers connect to: the address itself, or this machine for "every interface".
    let host = match bind {
        b if b.is_unspecified() => "127.0.0.1".to_owned(),
        std::net::IpAddr::V6(a) => format!("[{a}]"),
        a => a.to_string(),
    };
    Ok((server, format!("rerun+http://{host}:{port}/proxy")))
}

/// Messages waiting for the gRPC server before the live stream waits for it. Rerun's server hands
/// each message to all its viewers together and waits for the slowest; its own sink would then let
/// 128 MiB of decoded chunks pile up in front of it (and the stream's batcher 100 MiB more) before the
/// live view noticed. Behind this short queue the stream waits, so the live view's own bounded queue
/// fills within a second of a stall and does what it does for any slow viewer: leaves out the debug
/// layers first, holds back the twin's essentials, and lets the oldest of those go past its bound.
const SERVER_QUEUE: usize = 64;

/// How long the end of the stream waits for the server to take the tail.
const CLOSE_PATIENCE: Duration = Duration::from_secs(3);

/// The live stream's side of the gRPC server: what it left out, and the end of the stream.
#[derive(Debug, Default)]
pub(crate) struct ServerStats {
    /// Messages (chunks) left out of the live stream at its end, when a stalled viewer had not taken
    /// the queue (the saved recording has everything).
    pub dropped: std::sync::atomic::AtomicU64,
    /// The stream is ending: a full queue no longer makes it wait.
    pub closing: std::sync::atomic::AtomicBool,
}

/// Rerun's gRPC server (the one `rerun::grpc_server::GrpcServerSink` hosts), fed through a short
/// queue ([`SERVER_QUEUE`]) that holds the stream back while a viewer is slow, and that lets go of a
/// stalled server at the end (rerun's sink waits for it without a limit).
pub(crate) struct ServerSink {
    sender: re_log_channel::LogSender,
    shutdown: rerun::external::re_grpc_server::shutdown::Signal,
    _thread: std::thread::JoinHandle<()>,
    pub stats: Arc<ServerStats>,
}

impl ServerSink {
    fn new(
        addr: std::net::SocketAddr,
        options: rerun::ServerOptions,
    ) -> Result<ServerSink, VizError> {
        use rerun::external::re_grpc_server;
        let (shutdown, on_shutdown) = re_grpc_server::shutdown::shutdown();
        let (sender, receiver) = re_log_channel::log_channel(re_log_channel::LogSource::Sdk);
        let thread = std::thread::Builder::new()
            .name("flowtwin-grpc-server".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        eprintln!("flowtwin: gRPC server on {addr}: cannot start its runtime: {e}");
                        return;
                    }
                };
                rt.block_on(re_grpc_server::serve_from_channel(
                    addr,
                    options,
                    on_shutdown,
                    receiver,
                ));
            })
            .map_err(VizError::Thread)?;
        Ok(ServerSink {
            sender,
            shutdown,
            _thread: thread,
            stats: Arc::default(),
        })
    }

    /// Waits for room in the queue for as long as its viewers take; `false` when the stream is
    /// ending and the queue is still full.
    fn room(&self) -> bool {
        use std::sync::atomic::Ordering::Relaxed;
        while self.sender.len() >= SERVER_QUEUE {
            if self.stats.closing.load(Relaxed) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        true
    }
}

impl LogSink for ServerSink {
    fn send(&self, msg: rerun::log::LogMsg) {
        if !self.room() {
            self.stats
                .dropped
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            return;
        }
        if let Err(e) = self.sender.send(msg.into()) {
            eprintln!("flowtwin: live view: the gRPC server is gone: {e}");
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), rerun::sink::SinkFlushError> {
        self.sender.flush_blocking(timeout).map_err(|e| match e {
            re_log_channel::FlushError::Closed => {
                rerun::sink::SinkFlushError::failed("the gRPC server thread is gone")
            }
            re_log_channel::FlushError::Timeout => rerun::sink::SinkFlushError::Timeout,
        })
    }

    fn default_batcher_config(&self) -> rerun::log::ChunkBatcherConfig {
        rerun::log::ChunkBatcherConfig::LOW_LATENCY
    }
}

impl Drop for ServerSink {
    fn drop(&mut self) {
        // A viewer that stalled must not keep the process from ending.
        self.sender.flush_blocking(CLOSE_PATIENCE).ok();
        self.shutdown.stop();
    }
}

/// A gRPC server with the web viewer beside it, that several recordings stream into (the plant
/// service's conveyors, each a client of it like any SDK) and viewers and browsers connect to.
pub struct ViewerHub {
    _server: ServerSink,
    _web: Option<super::web::WebViewer>,
    /// What the recordings stream to and `rerun --connect` opens.
    pub grpc_url: String,
    /// The web viewer's address, when served.
    pub web_url: Option<String>,
}

impl ViewerHub {
    /// Hosts the gRPC server on `bind:grpc_port` and, with `web_port`, the web viewer.
    pub fn host(
        bind: std::net::IpAddr,
        grpc_port: u16,
        web_port: Option<u16>,
        history: &str,
    ) -> Result<ViewerHub, VizError> {
        if web_port == Some(grpc_port) {
            return Err(VizError::Options(format!(
                "--web-port and --grpc-port are both {grpc_port}: the web viewer and its gRPC \
                 stream need a port each"
            )));
        }
        let (server, grpc_url) = grpc_server(bind, grpc_port, web_port, history)?;
        let web = web_port
            .map(|port| super::web::serve(bind, port, grpc_port))
            .transpose()?;
        Ok(ViewerHub {
            _server: server,
            web_url: web.as_ref().map(|w| w.url.clone()),
            _web: web,
            grpc_url,
        })
    }
}

fn grpc_sink(url: &str) -> Result<GrpcSink, VizError> {
    let uri: rerun::external::re_uri::ProxyUri = url.parse().map_err(|e| VizError::BadUrl {
        url: url.to_owned(),
        reason: format!("{e} (expected e.g. rerun+http://127.0.0.1:9876/proxy or 127.0.0.1:9876)"),
    })?;
    Ok(GrpcSink::new(uri))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls() {
        assert_eq!(
            normalize_url("127.0.0.1:9876"),
            "rerun+http://127.0.0.1:9876/proxy"
        );
        assert_eq!(
            normalize_url("rerun+http://h:1/proxy"),
            "rerun+http://h:1/proxy"
        );
    }

    /// A viewer that stops reading (a client that holds its stream and never polls it) stalls
    /// rerun's server for every viewer. The stream must not pile up behind it: the queue in front of
    /// the server stays short and the stream waits; once the viewer is gone it flows again with
    /// nothing left out; and at the end a stalled viewer does not hold the stream up.
    #[test]
    fn a_stalled_viewer_holds_the_stream_back_behind_a_short_queue() {
        use re_protos::sdk_comms::v1alpha1::ReadMessagesRequest;
        use re_protos::sdk_comms::v1alpha1::message_proxy_service_client::MessageProxyServiceClient;
        use std::sync::atomic::AtomicUsize;
        use std::sync::atomic::Ordering::Relaxed;

        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port");
        let addr: std::net::SocketAddr = ([127, 0, 0, 1], port).into();
        let sink = Arc::new(
            ServerSink::new(
                addr,
                rerun::ServerOptions {
                    memory_limit: rerun::MemoryLimit::ZERO,
                    ..Default::default()
                },
            )
            .expect("server"),
        );

        // The messages: one small chunk each (the test batcher flushes every row on its own).
        let (rec, storage) = rerun::RecordingStreamBuilder::new("stall")
            .batcher_config(rerun::log::ChunkBatcherConfig::ALWAYS_TEST_ONLY)
            .memory()
            .expect("memory stream");
        for i in 0..5000 {
            rec.set_time_sequence("frame", i);
            rec.log("points", &rerun::Points3D::new([[i as f32, 0.0, 0.0]; 16]))
                .expect("log");
        }
        rec.flush_blocking().expect("flush");
        let mut msgs = storage.take();
        assert!(msgs.len() > 5000, "{} messages", msgs.len());
        let second = msgs.split_off(2500);

        // A viewer: connects with a small window, opens the stream and never reads it.
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .expect("runtime");
        let url = format!("http://127.0.0.1:{port}");
        let stall = || {
            rt.block_on(async {
                for _ in 0..100 {
                    let endpoint = tonic::transport::Endpoint::from_shared(url.clone())
                        .expect("endpoint")
                        .initial_stream_window_size(65_535)
                        .initial_connection_window_size(65_535);
                    if let Ok(channel) = endpoint.connect().await {
                        let mut client = MessageProxyServiceClient::new(channel);
                        if let Ok(stream) = client.read_messages(ReadMessagesRequest {}).await {
                            return stream.into_inner();
                        }
                    }
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
                panic!("the server at {url} did not answer");
            })
        };
        // Sends `msgs` on a thread of its own, counting them; waits until the count stands still.
        let send_all = |msgs: Vec<rerun::log::LogMsg>| {
            let sent = Arc::new(AtomicUsize::new(0));
            let (sink, count) = (sink.clone(), sent.clone());
            let thread = std::thread::spawn(move || {
                for msg in msgs {
                    sink.send(msg);
                    count.fetch_add(1, Relaxed);
                }
            });
            let mut last = usize::MAX;
            while sent.load(Relaxed) != last && !thread.is_finished() {
                last = sent.load(Relaxed);
                std::thread::sleep(Duration::from_millis(500));
            }
            (thread, sent)
        };

        let stalled = stall();
        let (thread, sent) = send_all(msgs);
        // Rerun's broadcast holds 1024 messages for the stalled viewer, its event queue 32, ours 64:
        // the stream waits there.
        let held = sent.load(Relaxed);
        assert!((1000..2000).contains(&held), "{held} sent");
        assert!(sink.sender.len() <= SERVER_QUEUE, "{}", sink.sender.len());
        assert!(!thread.is_finished());

        // The viewer goes: the rest goes through, nothing left out.
        drop(stalled);
        thread.join().expect("sender");
        assert_eq!(sent.load(Relaxed), 2500);
        assert_eq!(sink.stats.dropped.load(Relaxed), 0);

        // Another viewer stalls; the stream ends: what the queue cannot take is left out, at once.
        let _stalled = stall();
        let (thread, sent) = send_all(second);
        assert!(sent.load(Relaxed) < 2500 && !thread.is_finished());
        sink.stats.closing.store(true, Relaxed);
        thread.join().expect("sender");
        let dropped = sink.stats.dropped.load(Relaxed);
        assert!(dropped > 0 && dropped < 2500, "{dropped} left out");
    }
}
