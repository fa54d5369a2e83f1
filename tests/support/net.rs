//! Loopback ports for the tests that start servers.

#![allow(dead_code)]

use std::collections::HashSet;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Ports this test process has handed out; a port is never handed out twice, so two servers
/// started by tests running in parallel (or two endpoints of one site) cannot be given the same one.
static HANDED_OUT: Mutex<Option<HashSet<u16>>> = Mutex::new(None);

/// The ports picked from: below Linux's default ephemeral range (32768–60999), which the kernel
/// uses both for `bind(0)` and for the local end of every outgoing connection. A port from that
/// range that was free a moment ago can be taken by a client's connection before the server
/// binds it; a port below it cannot.
const FIRST: u16 = 20000;
const COUNT: u16 = 12000;

/// A port that is free on 127.0.0.1 now and that no other call in this process has returned.
/// Each process starts at its own offset (from its pid), so test binaries running side by side
/// rarely try the same ports.
pub fn free_port() -> u16 {
    let mut guard = HANDED_OUT.lock().unwrap_or_else(|p| p.into_inner());
    let handed = guard.get_or_insert_with(HashSet::new);
    let start = (std::process::id() as u64 * 7919 + handed.len() as u64 * 13) % COUNT as u64;
    for i in 0..COUNT as u64 {
        let port = FIRST + ((start + i) % COUNT as u64) as u16;
        if handed.contains(&port) {
            continue;
        }
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            handed.insert(port);
            return port;
        }
    }
    panic!("no free port on 127.0.0.1 in {FIRST}..{}", FIRST + COUNT);
}

/// Whether something accepts connections on 127.0.0.1:`port` within `timeout`.
pub fn wait_for_port(port: u16, timeout: Duration) -> bool {
    let until = Instant::now() + timeout;
    while Instant::now() < until {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

#[test]
fn free_ports_are_distinct_and_bindable() {
    let ports: Vec<u16> = (0..50).map(|_| free_port()).collect();
    let distinct: HashSet<u16> = ports.iter().copied().collect();
    assert_eq!(distinct.len(), ports.len(), "{ports:?}");
    // Each was bindable when handed out (free_port bound it); binding them all again here would
    // race with whatever else the machine runs meanwhile.
    assert!(
        ports.iter().all(|p| (FIRST..FIRST + COUNT).contains(p)),
        "{ports:?}"
    );
}

/// A TCP relay on a free loopback port to `127.0.0.1:target`: what a client sends through it
/// reaches the server and back, until [`Relay::cut`] drops every open connection at once (no
/// protocol goodbye: to the server it is a lost client, as a pulled cable or a NAT timeout is).
/// New connections are relayed again right after.
pub struct Relay {
    pub port: u16,
    open: std::sync::Arc<Mutex<Vec<std::net::TcpStream>>>,
}

impl Relay {
    pub fn start(target: u16) -> Relay {
        use std::net::{Shutdown, TcpListener, TcpStream};
        let port = free_port();
        let listener = TcpListener::bind(("127.0.0.1", port)).expect("the relay listens");
        let open: std::sync::Arc<Mutex<Vec<TcpStream>>> = Default::default();
        let o = open.clone();
        std::thread::spawn(move || {
            for client in listener.incoming() {
                let Ok(client) = client else { continue };
                let Ok(server) = TcpStream::connect(("127.0.0.1", target)) else {
                    let _ = client.shutdown(Shutdown::Both);
                    continue;
                };
                let mut list = o.lock().unwrap_or_else(|p| p.into_inner());
                for (from, to) in [(&client, &server), (&server, &client)] {
                    let (Ok(mut from), Ok(mut to)) = (from.try_clone(), to.try_clone()) else {
                        continue;
                    };
                    std::thread::spawn(move || {
                        let _ = std::io::copy(&mut from, &mut to);
                        let _ = to.shutdown(Shutdown::Both);
                        let _ = from.shutdown(Shutdown::Both);
                    });
                }
                list.push(client);
                list.push(server);
            }
        });
        Relay { port, open }
    }

    /// Drops every connection open now.
    pub fn cut(&self) {
        let mut list = self.open.lock().unwrap_or_else(|p| p.into_inner());
        for s in list.drain(..) {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    }
}
