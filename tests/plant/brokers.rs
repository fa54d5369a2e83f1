//! The brokers the service's tests run against: Debian's Mosquitto, started on a free port
//! (`.ci/run` installs it), with TLS certificates openssl makes, and a subscriber (rumqttc) that
//! records every message.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::support::child::{Guarded, SpawnGuarded};
use crate::support::net::{free_port, wait_for_port};
use rumqttc::{Client, Event, MqttOptions, Packet, QoS};

/// A Mosquitto broker on a free port, its sessions persisted in `dir` (so a restart keeps the
/// subscriber's session and the messages queued for it).
pub(crate) struct Mosquitto {
    /// Killed when dropped (a failed test too).
    child: Option<Guarded>,
    pub port: u16,
    conf: PathBuf,
}

impl Mosquitto {
    pub fn start(dir: &Path) -> Mosquitto {
        Mosquitto::start_with(dir, None)
    }

    /// With `user`: only that user (and password) may connect.
    pub fn start_with(dir: &Path, user: Option<(&str, &str)>) -> Mosquitto {
        let port = free_port();
        let conf = dir.join("mosquitto.conf");
        let mut f = std::fs::File::create(&conf).expect("conf");
        let auth = match user {
            Some((u, p)) => {
                let file = dir.join("passwd");
                let ok = Command::new("mosquitto_passwd")
                    .arg("-b")
                    .arg("-c")
                    .arg(&file)
                    .args([u, p])
                    .status()
                    .expect("mosquitto_passwd (Debian package `mosquitto`)");
                assert!(ok.success());
                format!("allow_anonymous false\npassword_file {}", file.display())
            }
            None => "allow_anonymous true".into(),
        };
        writeln!(
            f,
            "listener {port} 127.0.0.1\n{auth}\npersistence true\npersistence_location {}/\n\
             max_queued_messages 100000\nautosave_interval 1",
            dir.display()
        )
        .expect("write conf");
        let mut m = Mosquitto {
            child: None,
            port,
            conf,
        };
        m.restart();
        m
    }

    /// A broker of a configuration written by the caller, listening on `port`.
    pub fn with_conf(conf: PathBuf, port: u16) -> Mosquitto {
        let mut m = Mosquitto {
            child: None,
            port,
            conf,
        };
        m.restart();
        m
    }

    pub fn restart(&mut self) {
        let child = Command::new(mosquitto_program())
            .arg("-c")
            .arg(&self.conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn_guarded()
            .expect("mosquitto runs (Debian package `mosquitto`; .ci/run installs it)");
        self.child = Some(child);
        assert!(
            wait_for_port(self.port, Duration::from_secs(5)),
            "mosquitto did not listen on {}",
            self.port
        );
    }

    /// SIGTERM (it saves its sessions) and wait.
    pub fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            signal(&c, "TERM");
            let _ = c.wait();
        }
    }
}

fn mosquitto_program() -> PathBuf {
    for p in ["/usr/sbin/mosquitto", "/usr/bin/mosquitto"] {
        if Path::new(p).exists() {
            return PathBuf::from(p);
        }
    }
    PathBuf::from("mosquitto")
}

fn signal(child: &Child, sig: &str) {
    let _ = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(child.id().to_string())
        .status();
}

/// One message as the subscriber saw it.
#[derive(Debug, Clone)]
pub(crate) struct Seen {
    pub topic: String,
    pub json: serde_json::Value,
}

/// A subscriber to `flowtwin/#` with a persistent session, reconnecting on its own.
pub(crate) struct Subscriber {
    seen: Arc<Mutex<Vec<Seen>>>,
    pub client: Client,
}

impl Subscriber {
    pub fn start(port: u16, id: &str) -> Subscriber {
        Subscriber::start_as(port, id, None)
    }

    pub fn start_as(port: u16, id: &str, user: Option<(&str, &str)>) -> Subscriber {
        let mut o = MqttOptions::new(id, "127.0.0.1", port);
        if let Some((u, p)) = user {
            o.set_credentials(u, p);
        }
        o.set_clean_session(false);
        o.set_keep_alive(Duration::from_secs(5));
        let (client, mut conn) = Client::new(o, 100);
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s = seen.clone();
        let c = client.clone();
        std::thread::spawn(move || {
            loop {
                match conn.recv() {
                    Ok(Ok(Event::Incoming(Packet::ConnAck(_)))) => {
                        let _ = c.subscribe("flowtwin/#", QoS::AtLeastOnce);
                    }
                    Ok(Ok(Event::Incoming(Packet::Publish(p)))) => {
                        let json =
                            serde_json::from_slice(&p.payload).unwrap_or(serde_json::Value::Null);
                        s.lock().expect("seen").push(Seen {
                            topic: p.topic.clone(),
                            json,
                        });
                    }
                    Ok(Ok(_)) => {}
                    Ok(Err(_)) => std::thread::sleep(Duration::from_millis(100)),
                    Err(_) => return,
                }
            }
        });
        Subscriber { seen, client }
    }

    pub fn seen(&self) -> Vec<Seen> {
        self.seen.lock().expect("seen").clone()
    }

    pub fn of(&self, topic_end: &str) -> Vec<serde_json::Value> {
        self.seen()
            .into_iter()
            .filter(|s| s.topic.ends_with(topic_end))
            .map(|s| s.json)
            .collect()
    }

    pub fn wait_until(&self, timeout: Duration, done: impl Fn(&[Seen]) -> bool) -> bool {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            if done(&self.seen()) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    }
}

impl Drop for Subscriber {
    fn drop(&mut self) {
        let _ = self.client.disconnect();
    }
}

/// A certificate authority and a server certificate for 127.0.0.1 (openssl), in `dir`.
pub(crate) fn make_certificates(dir: &Path) {
    let run = |args: &[&str]| {
        let out = Command::new("openssl")
            .args(args)
            .current_dir(dir)
            .output()
            .expect("openssl (Debian package `openssl`)");
        assert!(
            out.status.success(),
            "openssl {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=flowtwin test CA",
    ]);
    run(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=127.0.0.1",
    ]);
    std::fs::write(
        dir.join("ext.cnf"),
        "subjectAltName=IP:127.0.0.1\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n",
    )
    .expect("ext");
    run(&[
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.pem",
        "-days",
        "2",
        "-extfile",
        "ext.cnf",
    ]);
    // Mosquitto started as root reads them as its own user: a throwaway key may be readable.
    use std::os::unix::fs::PermissionsExt;
    for (p, mode) in [
        (dir.to_owned(), 0o755),
        (dir.join("server.key"), 0o644),
        (dir.join("server.pem"), 0o644),
        (dir.join("ca.pem"), 0o644),
    ] {
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).expect("chmod");
    }
}
