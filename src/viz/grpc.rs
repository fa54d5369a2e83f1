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
}

pub(crate) fn live_sinks(t: &LiveTargets) -> Result<Sinks, VizError> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    let mut urls = Vec::new();
    let mut links = Vec::new();
    let mut web = None;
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
        let sink = rerun::sink::FileSink::stdout()
            .map_err(|e| VizError::Options(format!("--stdout: {e}")))?;
        sinks.push(Box::new(sink));
        urls.push("standard output".into());
    }
    Ok(Sinks {
        sinks,
        urls,
        links,
        web,
    })
}

/// A gRPC server on `bind:port` (viewers connect to it, and SDKs stream into it), and the URL to give
/// `rerun --connect`.
fn grpc_server(
    bind: std::net::IpAddr,
    port: u16,
    web_port: Option<u16>,
    history: &str,
) -> Result<(rerun::grpc_server::GrpcServerSink, String), VizError> {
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
    let host = match bind {
        std::net::IpAddr::V6(a) => format!("[{a}]"),
        a => a.to_string(),
    };
    let server = rerun::grpc_server::GrpcServerSink::new(
        &host,
        port,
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
    )
    .map_err(|e| VizError::Options(format!("cannot serve on {addr}: {e}")))?;
    // What viewers connect to: the address itself, or this machine for "every interface".
    let host = if bind.is_unspecified() {
        "127.0.0.1".to_owned()
    } else {
        host
    };
    Ok((server, format!("rerun+http://{host}:{port}/proxy")))
}

/// A gRPC server with the web viewer beside it, that several recordings stream into (the plant
/// service's conveyors, each a client of it like any SDK) and viewers and browsers connect to.
pub struct ViewerHub {
    _server: rerun::grpc_server::GrpcServerSink,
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
}
