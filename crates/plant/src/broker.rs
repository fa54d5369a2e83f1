//! The embedded MQTT broker (rumqttd, in-process): what a bare `flowtwin serve` publishes to, so that
//! the service shows everything on a machine with nothing installed. A plant points `[mqtt] url` at
//! its own broker instead.
//!
//! It is for a single box: no persistence, no bridge, no TLS. By default it lets any client on its
//! address in (loopback unless the site says otherwise); with `[mqtt] username` and `password` it
//! lets in that user only, which the service's own links then use too.

use std::collections::HashMap;
use std::net::SocketAddr;

use rumqttd::{Broker, Config, ConnectionSettings, RouterConfig, ServerSettings};

use crate::log::Log;

#[derive(Debug, thiserror::Error)]
pub enum BrokerError {
    #[error("the embedded MQTT broker: `{0}` is not an address (HOST:PORT)")]
    Address(String),
    #[error(
        "the embedded MQTT broker cannot listen on {addr}: {source} (another broker there? set [mqtt] url to use it)"
    )]
    Busy {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("the embedded MQTT broker: {0}")]
    Start(String),
}

/// Starts a broker listening on `listen` (MQTT 3.1.1) in its own threads, for the life of the process;
/// `user` (name, password): the only client let in (none: anyone who reaches the address). `log`
/// hears of its end.
pub fn start_embedded(
    listen: &str,
    user: Option<(&str, &str)>,
    log: Log,
) -> Result<SocketAddr, BrokerError> {
    let addr: SocketAddr = listen
        .parse()
        .map_err(|_| BrokerError::Address(listen.to_owned()))?;
    let who = match (user.is_some(), addr.ip().is_loopback()) {
        (true, _) => "only [mqtt] username may connect",
        (false, true) => {
            "anyone on this machine may connect; set [mqtt] username and password to limit it"
        }
        (false, false) => "anyone who reaches it may connect; set [mqtt] username and password",
    };
    log.warn(format_args!(
        "the embedded MQTT broker on {addr} is for a single box (no persistence, no TLS; {who}): \
         a plant points [mqtt] url at its own broker"
    ));
    let auth = user.map(|(u, p)| HashMap::from([(u.to_owned(), p.to_owned())]));
    // rumqttd reports a port in use only in its own log: ask first.
    drop(std::net::TcpListener::bind(addr).map_err(|source| BrokerError::Busy { addr, source })?);
    let mut v4 = HashMap::new();
    v4.insert(
        "1".to_owned(),
        ServerSettings {
            name: "flowtwin".into(),
            listen: addr,
            tls: None,
            next_connection_delay_ms: 1,
            connections: ConnectionSettings {
                connection_timeout_ms: 10_000,
                max_payload_size: 1 << 20,
                max_inflight_count: 200,
                auth,
                external_auth: None,
                dynamic_filters: true,
            },
        },
    );
    let config = Config {
        id: 0,
        router: RouterConfig {
            max_connections: 1000,
            max_outgoing_packet_count: 200,
            // Every topic's messages are kept in a log of segments, the oldest dropped beyond the
            // count: 2 × 1 MiB per topic bounds the broker's memory (hours of measurements).
            max_segment_size: 1 << 20,
            max_segment_count: 2,
            custom_segment: None,
            initialized_filters: None,
            shared_subscriptions_strategy: Default::default(),
        },
        v4: Some(v4),
        ..Config::default()
    };
    let mut broker = Broker::new(config);
    std::thread::Builder::new()
        .name("mqtt-broker".into())
        .spawn(move || {
            if let Err(e) = broker.start() {
                log.info(format_args!("the embedded MQTT broker stopped: {e}"));
            }
        })
        .map_err(|e| BrokerError::Start(e.to_string()))?;
    // Ready when it accepts a connection.
    for _ in 0..100 {
        if std::net::TcpStream::connect_timeout(&addr, std::time::Duration::from_millis(100))
            .is_ok()
        {
            return Ok(addr);
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Err(BrokerError::Start(format!(
        "not listening on {addr} after 2 s"
    )))
}
