//! The MQTT link of one conveyor: its own connection (so that its `status` topic has its own last
//! will), every message QoS 1 and held until the broker acknowledged it. While the broker is away the
//! messages wait in a bounded queue (store and forward) and go out in order once it is back; a
//! message the broker never acknowledged is sent again (MQTT's at-least-once).

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TryRecvError};
use rumqttc::{
    Client, ConnectionError, Event, LastWill, MqttOptions, Outgoing, Packet, QoS, RecvTimeoutError,
    TlsConfiguration, Transport,
};

/// Messages in flight (sent, not yet acknowledged) at most.
const MAX_INFLIGHT: usize = 64;
/// The longest wait between two connection attempts.
const MAX_BACKOFF: Duration = Duration::from_secs(5);

/// Where and how to connect.
#[derive(Debug, Clone)]
pub struct MqttSettings {
    /// `mqtt://host:port` or `mqtts://host:port`.
    pub url: String,
    pub client_id: String,
    pub username: Option<String>,
    pub password: Option<String>,
    /// PEM of the certificate authority for `mqtts://` (none: the system's roots).
    pub ca_pem: Option<Vec<u8>>,
    /// The last will: (topic, payload), retained.
    pub will: Option<(String, String)>,
    /// Messages held while the broker is away.
    pub queue_limit: usize,
    /// Topics to subscribe to (again after each reconnect); their messages go to `incoming`.
    pub subscribe: Vec<String>,
}

/// One message to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub topic: String,
    pub payload: String,
    pub retain: bool,
}

/// What the link counted.
#[derive(Debug, Default)]
pub struct LinkStats {
    pub sent: AtomicU64,
    pub acked: AtomicU64,
    /// Messages dropped because the queue was full.
    pub dropped: AtomicU64,
    pub queued: AtomicUsize,
    pub connected: AtomicBool,
    pub reconnects: AtomicU64,
}

/// A message received on a subscribed topic.
pub type Incoming = (String, Vec<u8>);

/// The link's handle: publish from any thread; [`MqttLink::close`] flushes and disconnects.
pub struct MqttLink {
    tx: Sender<Command>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub stats: Arc<LinkStats>,
    name: String,
}

enum Command {
    Publish(Message),
    /// Publish these last, wait up to the deadline for every acknowledgement, disconnect.
    Close(Vec<Message>, Instant),
}

#[derive(Debug, thiserror::Error)]
pub enum MqttError {
    #[error("MQTT {url}: {reason}")]
    Url { url: String, reason: String },
}

impl MqttLink {
    /// Starts the link's thread; it connects (and reconnects) on its own. `log` gets one line per
    /// connection change; `incoming` the messages of the subscribed topics.
    pub fn start(
        settings: MqttSettings,
        log: impl Fn(&str) + Send + 'static,
        incoming: Option<Sender<Incoming>>,
    ) -> Result<MqttLink, MqttError> {
        let opts = options(&settings)?;
        let (client, connection) = Client::new(opts, MAX_INFLIGHT * 2);
        let (tx, rx) = crossbeam_channel::unbounded();
        let stats = Arc::new(LinkStats::default());
        let st = stats.clone();
        let name = settings.url.clone();
        let thread = std::thread::Builder::new()
            .name("mqtt".into())
            .spawn(move || run(settings, client, connection, rx, st, log, incoming))
            .map_err(|e| MqttError::Url {
                url: name.clone(),
                reason: format!("cannot start its thread: {e}"),
            })?;
        Ok(MqttLink {
            tx,
            thread: Some(thread),
            stats,
            name,
        })
    }

    pub fn publish(&self, topic: String, payload: String, retain: bool) {
        let _ = self.tx.send(Command::Publish(Message {
            topic,
            payload,
            retain,
        }));
    }

    /// Publishes `last` (e.g. `offline`), waits until the broker acknowledged everything or
    /// `timeout` passed, and disconnects. Returns the messages never acknowledged.
    pub fn close(mut self, last: Vec<Message>, timeout: Duration) -> u64 {
        let _ = self.tx.send(Command::Close(last, Instant::now() + timeout));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.stats.queued.load(Ordering::Relaxed) as u64
    }

    pub fn url(&self) -> &str {
        &self.name
    }
}

fn options(s: &MqttSettings) -> Result<MqttOptions, MqttError> {
    let bad = |reason: String| MqttError::Url {
        url: s.url.clone(),
        reason,
    };
    let (tls, rest) = if let Some(r) = s
        .url
        .strip_prefix("mqtts://")
        .or(s.url.strip_prefix("ssl://"))
    {
        (true, r)
    } else if let Some(r) = s
        .url
        .strip_prefix("mqtt://")
        .or(s.url.strip_prefix("tcp://"))
    {
        (false, r)
    } else {
        return Err(bad("not mqtt://HOST:PORT nor mqtts://HOST:PORT".into()));
    };
    let rest = rest.trim_end_matches('/');
    let (host, port) = match rest.rsplit_once(':') {
        Some((h, p)) => (
            h,
            p.parse::<u16>()
                .map_err(|_| bad(format!("port `{p}` is not a number")))?,
        ),
        None => (rest, if tls { 8883 } else { 1883 }),
    };
    if host.is_empty() {
        return Err(bad("no host".into()));
    }
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let mut o = MqttOptions::new(s.client_id.clone(), host, port);
    o.set_keep_alive(Duration::from_secs(5));
    // Our own queue resends what the broker did not acknowledge; no session state is kept there.
    o.set_clean_session(true);
    o.set_max_packet_size(1 << 20, 1 << 20);
    if let (Some(u), Some(p)) = (&s.username, &s.password) {
        o.set_credentials(u.clone(), p.clone());
    }
    if let Some((topic, payload)) = &s.will {
        o.set_last_will(LastWill::new(
            topic.clone(),
            payload.clone(),
            QoS::AtLeastOnce,
            true,
        ));
    }
    if tls {
        o.set_transport(match &s.ca_pem {
            Some(ca) => Transport::Tls(TlsConfiguration::Simple {
                ca: ca.clone(),
                alpn: None,
                client_auth: None,
            }),
            None => Transport::tls_with_default_config(),
        });
    }
    Ok(o)
}

struct Sent {
    msg: Message,
    pkid: Option<u16>,
}

fn run(
    settings: MqttSettings,
    client: Client,
    mut connection: rumqttc::Connection,
    rx: Receiver<Command>,
    stats: Arc<LinkStats>,
    log: impl Fn(&str),
    incoming: Option<Sender<Incoming>>,
) {
    let mut queue: VecDeque<Message> = VecDeque::new();
    // Handed to the client, in order: those without a packet id yet were not written out.
    let mut inflight: VecDeque<Sent> = VecDeque::new();
    let mut connected = false;
    let mut ever_connected = false;
    let mut backoff = Duration::from_millis(200);
    let mut closing: Option<Instant> = None;
    let mut drop_told = false;
    loop {
        // Take what the conveyor published.
        loop {
            match rx.try_recv() {
                Ok(Command::Publish(m)) => queue.push_back(m),
                Ok(Command::Close(last, deadline)) => {
                    queue.extend(last);
                    closing = Some(deadline);
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    closing.get_or_insert_with(|| Instant::now() + Duration::from_secs(2));
                    break;
                }
            }
        }
        while queue.len() + inflight.len() > settings.queue_limit {
            queue.pop_front();
            stats.dropped.fetch_add(1, Ordering::Relaxed);
            if !drop_told {
                drop_told = true;
                log(&format!(
                    "MQTT {}: the broker is away and {} messages wait: the oldest are dropped",
                    settings.url, settings.queue_limit
                ));
            }
        }
        if connected {
            while inflight.len() < MAX_INFLIGHT {
                let Some(m) = queue.pop_front() else { break };
                match client.try_publish(
                    m.topic.clone(),
                    QoS::AtLeastOnce,
                    m.retain,
                    m.payload.clone(),
                ) {
                    Ok(()) => inflight.push_back(Sent { msg: m, pkid: None }),
                    Err(_) => {
                        queue.push_front(m);
                        break;
                    }
                }
            }
        }
        stats
            .queued
            .store(queue.len() + inflight.len(), Ordering::Relaxed);
        if let Some(deadline) = closing
            && ((connected && queue.is_empty() && inflight.is_empty())
                || Instant::now() >= deadline)
        {
            let _ = client.try_disconnect();
            // Let the disconnect go out.
            let until = Instant::now() + Duration::from_millis(300);
            while Instant::now() < until {
                match connection.recv_timeout(Duration::from_millis(50)) {
                    Ok(Ok(Event::Outgoing(Outgoing::Disconnect)))
                    | Ok(Err(_))
                    | Err(RecvTimeoutError::Disconnected) => break,
                    _ => {}
                }
            }
            return;
        }
        // Connecting (TLS included) must not be cut short; connected, the queue is looked at often.
        let wait = if connected {
            Duration::from_millis(20)
        } else {
            Duration::from_secs(3)
        };
        match connection.recv_timeout(wait) {
            Ok(Ok(Event::Incoming(Packet::ConnAck(_)))) => {
                connected = true;
                stats.connected.store(true, Ordering::Relaxed);
                backoff = Duration::from_millis(200);
                if ever_connected {
                    stats.reconnects.fetch_add(1, Ordering::Relaxed);
                    log(&format!(
                        "MQTT {}: connected again; {} messages to send",
                        settings.url,
                        queue.len()
                    ));
                } else {
                    log(&format!("MQTT {}: connected", settings.url));
                }
                ever_connected = true;
                drop_told = false;
                for t in &settings.subscribe {
                    let _ = client.try_subscribe(t.clone(), QoS::AtLeastOnce);
                }
            }
            Ok(Ok(Event::Outgoing(Outgoing::Publish(pkid)))) => {
                if let Some(s) = inflight.iter_mut().find(|s| s.pkid.is_none()) {
                    s.pkid = Some(pkid);
                    stats.sent.fetch_add(1, Ordering::Relaxed);
                }
            }
            Ok(Ok(Event::Incoming(Packet::PubAck(ack)))) => {
                if let Some(i) = inflight.iter().position(|s| s.pkid == Some(ack.pkid)) {
                    inflight.remove(i);
                    stats.acked.fetch_add(1, Ordering::Relaxed);
                }
            }
            Ok(Ok(Event::Incoming(Packet::Publish(p)))) => {
                if let Some(tx) = &incoming {
                    let _ = tx.try_send((p.topic.clone(), p.payload.to_vec()));
                }
            }
            Ok(Ok(_)) | Err(RecvTimeoutError::Timeout) => {}
            Ok(Err(e)) => {
                if connected || !ever_connected && backoff == Duration::from_millis(200) {
                    log(&format!(
                        "MQTT {}: {}; retrying, {} messages held",
                        settings.url,
                        describe(&e),
                        queue.len() + inflight.len()
                    ));
                }
                connected = false;
                stats.connected.store(false, Ordering::Relaxed);
                // Everything not acknowledged goes again, in order, before the rest.
                while let Some(s) = inflight.pop_back() {
                    queue.push_front(s.msg);
                }
                if closing.is_some_and(|d| Instant::now() >= d) {
                    return;
                }
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(MAX_BACKOFF);
            }
            Err(RecvTimeoutError::Disconnected) => return,
        }
    }
}

fn describe(e: &ConnectionError) -> String {
    match e {
        ConnectionError::Io(io) => format!("connection: {io}"),
        ConnectionError::ConnectionRefused(code) => format!("the broker refused us: {code:?}"),
        other => other.to_string(),
    }
}
