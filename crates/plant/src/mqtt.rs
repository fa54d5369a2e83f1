//! The MQTT link of one conveyor: its own connection (so that its `status` topic has its own last
//! will), every message QoS 1 and held until the broker acknowledged it. While the broker is away the
//! messages wait in a bounded queue (store and forward) and go out in order once it is back; a
//! message the broker never acknowledged is sent again (MQTT's at-least-once).
//!
//! Two tasks: one drives rumqttc's event loop and nothing else (a connection, TLS included, is never
//! cut short), and the link's own, which owns the queue and hands the client what may go out.
//! [`MqttLink`] is the handle: publish from anywhere, [`MqttLink::close`] flushes and disconnects.
//!
//! The retained messages (a conveyor's `status`) are the link's truth: after an unclean disconnect
//! the broker replaces the status with the last will (`offline`), so every (re)connect states the
//! latest retained message of each topic again, ahead of what waited, and the link listens to its
//! will's topic: an `offline` the broker sends later (it may notice the old connection gone only
//! after the new one is up) is answered by stating the truth again.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

use rumqttc::{
    AsyncClient, ConnectionError, Event, EventLoop, LastWill, MqttOptions, Outgoing, Packet, QoS,
    TlsConfiguration, Transport,
};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::Instant;

use crate::backoff::Backoff;
use crate::log::Log;

/// Messages in flight (sent, not yet acknowledged) at most.
const MAX_INFLIGHT: usize = 64;
/// The waits after a failed connection: 200 ms, doubling up to 5 s (a broker restarting comes back
/// within seconds).
const RECONNECT: Backoff = Backoff::new(Duration::from_millis(200), Duration::from_secs(5));
/// How long the disconnect may take to go out.
const DISCONNECT_WAIT: Duration = Duration::from_millis(300);
/// The flush allowed when the handle is dropped without [`MqttLink::close`].
const DROPPED_FLUSH: Duration = Duration::from_secs(2);
/// Answering a stranger's message on the will's topic at most this often: two services that
/// fight over one topic (one state dir opened twice on two machines) do not flood the broker.
const RESTATE_EVERY: Duration = Duration::from_secs(1);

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
    /// Retained messages stated again (after a reconnect, or over a last will the broker sent).
    pub restated: AtomicU64,
}

/// A message received on a subscribed topic: (topic, payload).
pub type Incoming = (String, Vec<u8>);

#[derive(Debug, thiserror::Error)]
pub enum MqttError {
    #[error("MQTT {url}: {reason}")]
    Url { url: String, reason: String },
}

/// The link's handle.
#[derive(Debug)]
pub struct MqttLink {
    commands: mpsc::UnboundedSender<Command>,
    task: JoinHandle<()>,
    pub stats: Arc<LinkStats>,
    url: String,
}

#[derive(Debug)]
enum Command {
    Publish(Message),
    /// Publish these last, wait up to the deadline for every acknowledgement, disconnect.
    Close(Vec<Message>, Instant),
}

impl MqttLink {
    /// Starts the link's tasks on the current runtime; they connect (and reconnect) on their own.
    /// `log` gets one line per connection change; `incoming` the messages of the subscribed topics.
    pub fn start(
        settings: MqttSettings,
        log: Log,
        incoming: Option<mpsc::Sender<Incoming>>,
    ) -> Result<MqttLink, MqttError> {
        let opts = options(&settings)?;
        let (client, eventloop) = AsyncClient::new(opts, MAX_INFLIGHT * 2);
        let (events_tx, events) = mpsc::channel(MAX_INFLIGHT);
        let driver = tokio::spawn(drive(eventloop, events_tx));
        let (commands, inbox) = mpsc::unbounded_channel();
        let stats = Arc::new(LinkStats::default());
        let url = settings.url.clone();
        let link = Link {
            settings,
            client,
            stats: stats.clone(),
            log,
            incoming,
            queue: VecDeque::new(),
            inflight: VecDeque::new(),
            connected: false,
            ever_connected: false,
            told_down: false,
            told_full: false,
            closing: None,
            retained: Vec::new(),
            restated_at: None,
        };
        let task = tokio::spawn(link.run(inbox, events, driver));
        Ok(MqttLink {
            commands,
            task,
            stats,
            url,
        })
    }

    pub fn publish(&self, topic: String, payload: String, retain: bool) {
        // After the link's task ended (only at the stop) there is no broker left to tell.
        let _ = self.commands.send(Command::Publish(Message {
            topic,
            payload,
            retain,
        }));
    }

    /// Publishes `last` (e.g. `offline`), waits until the broker acknowledged everything or
    /// `timeout` passed, and disconnects. Returns the messages never acknowledged.
    pub async fn close(self, last: Vec<Message>, timeout: Duration) -> u64 {
        let _ = self
            .commands
            .send(Command::Close(last, Instant::now() + timeout));
        // A task that panicked leaves its count as it was.
        let _ = self.task.await;
        self.stats.queued.load(Ordering::Relaxed) as u64
    }

    pub fn url(&self) -> &str {
        &self.url
    }
}

/// Where an MQTT URL points: `mqtt://`, `tcp://`, `mqtts://` or `ssl://` `HOST[:PORT][/]` (a v6 host
/// in brackets); the port defaults to 1883, 8883 with TLS. The site file's check and the client read
/// URLs with this one parser.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerAddress {
    pub tls: bool,
    pub host: String,
    pub port: u16,
}

impl BrokerAddress {
    /// The address, or why the URL names no broker.
    pub fn parse(url: &str) -> Result<BrokerAddress, String> {
        let (tls, rest) =
            if let Some(r) = url.strip_prefix("mqtts://").or(url.strip_prefix("ssl://")) {
                (true, r)
            } else if let Some(r) = url.strip_prefix("mqtt://").or(url.strip_prefix("tcp://")) {
                (false, r)
            } else {
                return Err("not mqtt://HOST:PORT nor mqtts://HOST:PORT".into());
            };
        let rest = rest.trim_end_matches('/');
        // `[v6]:port` keeps its colons inside the brackets.
        let (host, port) = match rest.strip_prefix('[').and_then(|r| r.split_once(']')) {
            Some((h, "")) => (h, None),
            Some((h, after)) => (h, Some(after.strip_prefix(':').unwrap_or(after))),
            None => match rest.rsplit_once(':') {
                Some((h, p)) => (h, Some(p)),
                None => (rest, None),
            },
        };
        let port = match port {
            Some(p) => p
                .parse::<u16>()
                .map_err(|_| format!("port `{p}` is not a number up to 65535"))?,
            None if tls => 8883,
            None => 1883,
        };
        if host.is_empty() {
            return Err("no host: mqtt://HOST:PORT or mqtts://HOST:PORT".into());
        }
        Ok(BrokerAddress {
            tls,
            host: host.to_owned(),
            port,
        })
    }
}

/// The URL of `s` as the client's options.
fn options(s: &MqttSettings) -> Result<MqttOptions, MqttError> {
    let BrokerAddress { tls, host, port } =
        BrokerAddress::parse(&s.url).map_err(|reason| MqttError::Url {
            url: s.url.clone(),
            reason,
        })?;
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

/// Polls the event loop for ever, handing each event to the link; after a failure it waits before
/// the next attempt ([`RECONNECT`]), from the first wait again once connected. Ends when the link stops listening.
async fn drive(mut eventloop: EventLoop, events: mpsc::Sender<Result<Event, ConnectionError>>) {
    let mut backoff = RECONNECT;
    loop {
        let polled = eventloop.poll().await;
        let failed = polled.is_err();
        if matches!(polled, Ok(Event::Incoming(Packet::ConnAck(_)))) {
            backoff.reset();
        }
        if events.send(polled).await.is_err() {
            return;
        }
        if failed {
            tokio::time::sleep(backoff.next_wait()).await;
        }
    }
}

/// A message handed to the client; without a packet id it was not written out yet.
#[derive(Debug)]
struct Sent {
    msg: Message,
    pkid: Option<u16>,
}

/// The link's own task.
struct Link {
    settings: MqttSettings,
    client: AsyncClient,
    stats: Arc<LinkStats>,
    log: Log,
    incoming: Option<mpsc::Sender<Incoming>>,
    /// Waiting to be handed to the client, oldest first.
    queue: VecDeque<Message>,
    /// Handed to the client, in order.
    inflight: VecDeque<Sent>,
    connected: bool,
    ever_connected: bool,
    /// The broker's absence was told since the last connection.
    told_down: bool,
    /// Dropping the oldest was told since the last connection.
    told_full: bool,
    /// Closing: give up on what is unacknowledged at this time.
    closing: Option<Instant>,
    /// The latest retained message of each topic, as published.
    retained: Vec<Message>,
    /// When a stranger's message on the will's topic was last answered.
    restated_at: Option<Instant>,
}

impl Link {
    async fn run(
        mut self,
        mut commands: mpsc::UnboundedReceiver<Command>,
        mut events: mpsc::Receiver<Result<Event, ConnectionError>>,
        driver: JoinHandle<()>,
    ) {
        let mut handle_gone = false;
        loop {
            self.trim();
            if self.connected {
                self.hand_out();
            }
            self.stats
                .queued
                .store(self.queue.len() + self.inflight.len(), Ordering::Relaxed);
            if let Some(deadline) = self.closing
                && (self.all_acknowledged() || Instant::now() >= deadline)
            {
                break;
            }
            let deadline = self.closing;
            tokio::select! {
                command = commands.recv(), if !handle_gone => match command {
                    Some(Command::Publish(m)) => self.enqueue(m),
                    Some(Command::Close(last, deadline)) => {
                        for m in last {
                            self.enqueue(m);
                        }
                        self.closing = Some(deadline);
                    }
                    None => {
                        handle_gone = true;
                        self.closing.get_or_insert_with(|| Instant::now() + DROPPED_FLUSH);
                    }
                },
                event = events.recv() => match event {
                    Some(Ok(e)) => self.on_event(e),
                    Some(Err(e)) => self.on_failure(&e),
                    None => break,
                },
                _ = tokio::time::sleep_until(deadline.unwrap_or_else(Instant::now)), if deadline.is_some() => {}
            }
        }
        self.disconnect(&mut events).await;
        driver.abort();
    }

    fn enqueue(&mut self, m: Message) {
        if m.retain {
            match self.retained.iter_mut().find(|r| r.topic == m.topic) {
                Some(r) => *r = m.clone(),
                None => self.retained.push(m.clone()),
            }
        }
        self.queue.push_back(m);
    }

    /// Puts the latest retained messages (of every topic, or of `topic`) at the head of the queue.
    fn restate(&mut self, topic: Option<&str>) {
        for m in self.retained.iter().rev() {
            if topic.is_none_or(|t| t == m.topic) {
                self.queue.push_front(m.clone());
                self.stats.restated.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// A message on the will's topic: the broker's last will, our own echo or another writer's.
    /// Anything but what we last stated there is answered with it (while not closing).
    fn on_will_topic(&mut self, payload: &[u8]) {
        let Some((topic, _)) = &self.settings.will else {
            return;
        };
        let ours = self.retained.iter().find(|r| &r.topic == topic);
        let Some(ours) = ours else {
            return;
        };
        if self.closing.is_some() || ours.payload.as_bytes() == payload {
            return;
        }
        if self
            .restated_at
            .is_some_and(|t| t.elapsed() < RESTATE_EVERY)
        {
            return;
        }
        self.restated_at = Some(Instant::now());
        let topic = topic.clone();
        self.restate(Some(&topic));
    }

    fn all_acknowledged(&self) -> bool {
        self.connected && self.queue.is_empty() && self.inflight.is_empty()
    }

    /// Drops the oldest messages beyond the queue's limit, saying so once per outage. Retained ones
    /// (the status, stated again at the head after a reconnect) go last: they are the truth the
    /// broker keeps.
    fn trim(&mut self) {
        while self.queue.len() + self.inflight.len() > self.settings.queue_limit {
            let oldest = self
                .queue
                .iter()
                .position(|m| !m.retain)
                .or(if self.queue.is_empty() { None } else { Some(0) });
            let Some(i) = oldest else {
                break;
            };
            self.queue.remove(i);
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            if !self.told_full {
                self.told_full = true;
                self.log.info(format_args!(
                    "MQTT {}: the broker is away and {} messages wait: the oldest are dropped",
                    self.settings.url, self.settings.queue_limit
                ));
            }
        }
    }

    /// Hands the client the next messages, up to [`MAX_INFLIGHT`] unacknowledged.
    fn hand_out(&mut self) {
        while self.inflight.len() < MAX_INFLIGHT {
            let Some(m) = self.queue.pop_front() else {
                break;
            };
            match self.client.try_publish(
                m.topic.clone(),
                QoS::AtLeastOnce,
                m.retain,
                m.payload.clone(),
            ) {
                Ok(()) => self.inflight.push_back(Sent { msg: m, pkid: None }),
                Err(_) => {
                    // The client's own queue is full: the message waits its turn.
                    self.queue.push_front(m);
                    break;
                }
            }
        }
    }

    fn on_event(&mut self, event: Event) {
        match event {
            Event::Incoming(Packet::ConnAck(_)) => self.on_connected(),
            Event::Outgoing(Outgoing::Publish(pkid)) => {
                if let Some(s) = self.inflight.iter_mut().find(|s| s.pkid.is_none()) {
                    s.pkid = Some(pkid);
                    self.stats.sent.fetch_add(1, Ordering::Relaxed);
                }
            }
            Event::Incoming(Packet::PubAck(ack)) => {
                if let Some(i) = self.inflight.iter().position(|s| s.pkid == Some(ack.pkid)) {
                    self.inflight.remove(i);
                    self.stats.acked.fetch_add(1, Ordering::Relaxed);
                }
            }
            Event::Incoming(Packet::Publish(p))
                if self
                    .settings
                    .will
                    .as_ref()
                    .is_some_and(|(t, _)| *t == p.topic) =>
            {
                self.on_will_topic(&p.payload);
            }
            Event::Incoming(Packet::Publish(p)) => {
                if let Some(tx) = &self.incoming {
                    // A reader that lags loses a value, not the link: the next one follows.
                    let _ = tx.try_send((p.topic.clone(), p.payload.to_vec()));
                }
            }
            _ => {}
        }
    }

    fn on_connected(&mut self) {
        self.connected = true;
        self.stats.connected.store(true, Ordering::Relaxed);
        if self.ever_connected {
            self.stats.reconnects.fetch_add(1, Ordering::Relaxed);
            self.log.info(format_args!(
                "MQTT {}: connected again; {} messages to send",
                self.settings.url,
                self.queue.len()
            ));
        } else {
            self.log
                .info(format_args!("MQTT {}: connected", self.settings.url));
        }
        self.ever_connected = true;
        self.told_down = false;
        self.told_full = false;
        // The broker may have sent the will in between: the truth goes first.
        self.restate(None);
        let will_topic = self.settings.will.as_ref().map(|(t, _)| t);
        for t in self.settings.subscribe.iter().chain(will_topic) {
            // Refused only when the client's queue is full, which a fresh connection's is not.
            let _ = self.client.try_subscribe(t.clone(), QoS::AtLeastOnce);
        }
    }

    /// The connection failed or was lost: everything not acknowledged goes again, in order, before
    /// the rest.
    fn on_failure(&mut self, e: &ConnectionError) {
        if !self.told_down {
            self.told_down = true;
            self.log.info(format_args!(
                "MQTT {}: {}; retrying, {} messages held",
                self.settings.url,
                describe(e),
                self.queue.len() + self.inflight.len()
            ));
        }
        self.connected = false;
        self.stats.connected.store(false, Ordering::Relaxed);
        while let Some(s) = self.inflight.pop_back() {
            self.queue.push_front(s.msg);
        }
    }

    /// Sends the disconnect and lets it go out.
    async fn disconnect(&mut self, events: &mut mpsc::Receiver<Result<Event, ConnectionError>>) {
        if !self.connected {
            return;
        }
        if self.client.try_disconnect().is_err() {
            return;
        }
        let _ = tokio::time::timeout(DISCONNECT_WAIT, async {
            while let Some(e) = events.recv().await {
                if matches!(e, Ok(Event::Outgoing(Outgoing::Disconnect)) | Err(_)) {
                    break;
                }
            }
        })
        .await;
    }
}

fn describe(e: &ConnectionError) -> String {
    match e {
        ConnectionError::Io(io) => format!("connection: {io}"),
        ConnectionError::ConnectionRefused(code) => format!("the broker refused us: {code:?}"),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(url: &str) -> MqttSettings {
        MqttSettings {
            url: url.into(),
            client_id: "t".into(),
            username: None,
            password: None,
            ca_pem: None,
            will: None,
            queue_limit: 3,
            subscribe: Vec::new(),
        }
    }

    #[test]
    fn broker_urls_give_the_host_port_and_transport() {
        let o = options(&settings("mqtt://broker.plant:1884/")).expect("url");
        assert_eq!(o.broker_address(), ("broker.plant".to_owned(), 1884));
        assert!(matches!(o.transport(), Transport::Tcp));
        let o = options(&settings("mqtts://[::1]")).expect("url");
        assert_eq!(o.broker_address(), ("::1".to_owned(), 8883));
        assert!(matches!(o.transport(), Transport::Tls(_)));
        let o = options(&settings("tcp://[::1]:1885")).expect("url");
        assert_eq!(o.broker_address(), ("::1".to_owned(), 1885));
        for (url, why) in [
            ("http://x:1883", "not mqtt://"),
            ("mqtt://x:port", "port `port`"),
            ("mqtt://[::1]x", "port `x`"),
            ("mqtt://:1883", "no host"),
        ] {
            let Err(MqttError::Url { reason, .. }) = options(&settings(url)) else {
                panic!("{url} taken");
            };
            assert!(reason.contains(why), "{url}: {reason}");
        }
    }

    fn message(topic: &str, payload: &str, retain: bool) -> Message {
        Message {
            topic: topic.into(),
            payload: payload.into(),
            retain,
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_full_queue_drops_measurements_before_the_status_stated_again() {
        let mut s = settings("mqtt://127.0.0.1:1");
        s.will = Some(("p/c1/status".into(), "offline".into()));
        let (client, _eventloop) = AsyncClient::new(options(&s).expect("options"), 8);
        let mut link = Link {
            settings: s,
            client,
            stats: Arc::default(),
            log: Log::site(),
            incoming: None,
            queue: VecDeque::new(),
            inflight: VecDeque::new(),
            connected: false,
            ever_connected: true,
            told_down: false,
            told_full: false,
            closing: None,
            retained: Vec::new(),
            restated_at: None,
        };
        link.enqueue(message("p/c1/status", "ok", true));
        for k in 0..3 {
            link.enqueue(message("p/c1/measurements", &k.to_string(), false));
        }
        link.trim();
        // The limit (3) dropped the oldest measurement, not the status.
        let kept: Vec<&str> = link.queue.iter().map(|m| m.payload.as_str()).collect();
        assert_eq!(kept, ["ok", "1", "2"]);
        // A reconnect states the status again at the head; the queue is over its limit once more,
        // and again a measurement goes.
        link.restate(None);
        link.trim();
        let kept: Vec<&str> = link.queue.iter().map(|m| m.payload.as_str()).collect();
        assert_eq!(kept, ["ok", "ok", "2"]);
        // A last will the broker sends is answered with the status, at most once a second.
        link.on_will_topic(b"{\"state\":\"offline\"}");
        link.on_will_topic(b"{\"state\":\"offline\"}");
        assert_eq!(link.queue.front().map(|m| m.payload.as_str()), Some("ok"));
        assert_eq!(link.stats.restated.load(Ordering::Relaxed), 2);
        // Our own echo is not answered.
        link.restated_at = None;
        link.on_will_topic(b"ok");
        assert_eq!(link.stats.restated.load(Ordering::Relaxed), 2);
    }

    #[tokio::test(flavor = "current_thread")]
    async fn without_a_broker_the_oldest_go_and_the_rest_are_counted_unsent() {
        // A port nothing listens on: the broker stays away for the whole test.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let (_guard, said) = crate::log::capture();
        let log = Log::site();
        let link = MqttLink::start(settings(&format!("mqtt://127.0.0.1:{port}")), log, None)
            .expect("link");
        for k in 0..5 {
            link.publish("t/m".into(), k.to_string(), false);
        }
        let stats = link.stats.clone();
        let unsent = link.close(Vec::new(), Duration::from_millis(300)).await;
        assert_eq!(unsent, 3, "the queue holds its limit");
        assert_eq!(stats.dropped.load(Ordering::Relaxed), 2);
        let lines = said.lock().expect("log").clone();
        assert!(
            lines.iter().any(|l| l.contains("the oldest are dropped")),
            "{lines:?}"
        );
    }
}
