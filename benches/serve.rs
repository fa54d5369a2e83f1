//! The plant service under load: `flowtwin serve` (the release binary) with N simulated conveyors at
//! 60 fps in real time and the embedded broker, a subscriber recording every measurement. Prints the
//! service's CPU (share of the whole machine, from /proc/PID/stat after the first 15 s), its resident
//! memory every simulated minute (peak of samples every 5 s), the delay of each `measurements`
//! message after its period's end (p50, p99, max) and the frames each conveyor processed.
//!
//! With `--opcua-clients N` the service also serves OPC UA, and N clients (async-opcua's) each
//! subscribe at 1 Hz (`--opcua-publish-ms`) to every conveyor's `VolumeFlow` and `MasterTotalizer`: the delay of each
//! notification after its period's end. With `--modbus-pollers M` it serves Modbus TCP, and M
//! pollers (tokio-modbus) each read every conveyor's block 10 times a second: the round trip of each
//! read, and how long after its period's end a poller first saw it. N = 0 or M = 0 turns the server on
//! without clients (the baseline for the clients' CPU).
//!
//! ```sh
//! cargo bench --bench serve                               # 8 conveyors, 2 minutes
//! cargo bench --bench serve -- --conveyors 8 --seconds 3600   # the hour's soak
//! cargo bench --bench serve -- --conveyors 1 --fast --seconds 30   # one conveyor as fast as it goes
//! cargo bench --bench serve -- --conveyors 4 --opcua-clients 20 --modbus-pollers 10   # SCADA load
//! ```

mod support {
    #[path = "../../tests/support/opcua.rs"]
    pub mod opcua;
}

use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rumqttc::{Client, Event, MqttOptions, Packet, QoS};

struct Options {
    conveyors: usize,
    seconds: f64,
    fast: bool,
    opcua_clients: Option<usize>,
    modbus_pollers: Option<usize>,
    opcua_publish_ms: u64,
}

fn parse() -> Result<Options, String> {
    let mut o = Options {
        conveyors: 8,
        seconds: 120.0,
        fast: false,
        opcua_clients: None,
        modbus_pollers: None,
        opcua_publish_ms: 1000,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--bench" => {}
            "--conveyors" => {
                o.conveyors = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|n| *n > 0)
                    .ok_or("--conveyors N (≥ 1)")?
            }
            "--seconds" => {
                o.seconds = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|s: &f64| *s >= 20.0)
                    .ok_or("--seconds S (≥ 20)")?
            }
            "--fast" => o.fast = true,
            "--opcua-clients" => {
                o.opcua_clients = Some(
                    args.next()
                        .and_then(|v| v.parse().ok())
                        .ok_or("--opcua-clients N (≥ 0)")?,
                )
            }
            "--modbus-pollers" => {
                o.modbus_pollers = Some(
                    args.next()
                        .and_then(|v| v.parse().ok())
                        .ok_or("--modbus-pollers N (≥ 0)")?,
                )
            }
            "--opcua-publish-ms" => {
                o.opcua_publish_ms = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|ms| *ms >= 50)
                    .ok_or("--opcua-publish-ms MS (≥ 50)")?
            }
            other => {
                return Err(format!(
                    "unknown argument `{other}`; usage: cargo bench --bench serve -- [--conveyors N] [--seconds S] [--fast] [--opcua-clients N] [--opcua-publish-ms MS] [--modbus-pollers N]"
                ));
            }
        }
    }
    Ok(o)
}

fn cpu_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces): utime is the 14th field, stime the 15th.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

fn rss_mb(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn main() -> std::process::ExitCode {
    let o = match parse() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("serve bench: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let dir = tempfile::tempdir().expect("a temporary directory");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let free = || {
        std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port")
    };
    let (opcua_port, modbus_port) = (free(), free());
    let mut site = format!(
        "[site]\nname = \"bench\"\nstate_dir = \"state\"\n[mqtt]\nlisten = \"127.0.0.1:{port}\"\npublish_every_s = 1.0\n"
    );
    if o.opcua_clients.is_some() {
        site.push_str(&format!(
            "[opcua]\nendpoint = \"opc.tcp://127.0.0.1:{opcua_port}\"\n"
        ));
    }
    if o.modbus_pollers.is_some() {
        site.push_str(&format!("[modbus]\nlisten = \"127.0.0.1:{modbus_port}\"\n"));
    }
    for i in 0..o.conveyors {
        site.push_str(&format!(
            "[[conveyor]]\nname = \"c{}\"\nsource = \"sim:high-speed@{}\"\ndensity_t_m3 = 1.6\nrealtime = {}\nworkers = {}\n",
            i + 1,
            100 + i,
            !o.fast,
            if o.fast { 2 } else { 1 }
        ));
    }
    let site_path = dir.path().join("site.toml");
    std::fs::write(&site_path, site).expect("site file");
    let started = Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["serve", "--json", "--duration"])
        .arg(o.seconds.to_string())
        .arg("--config")
        .arg(&site_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("flowtwin serve");
    let pid = child.id();
    let until = Instant::now() + Duration::from_secs(30);
    let mut ports = vec![port];
    if o.opcua_clients.is_some() {
        ports.push(opcua_port);
    }
    if o.modbus_pollers.is_some() {
        ports.push(modbus_port);
    }
    for p in ports {
        while std::net::TcpStream::connect(("127.0.0.1", p)).is_err() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    // The subscriber: each measurement's delay after its period's end.
    let delays = Arc::new(Mutex::new(Vec::<f64>::new()));
    let mut mo = MqttOptions::new("bench-sub", "127.0.0.1", port);
    mo.set_keep_alive(Duration::from_secs(10));
    let (client, mut conn) = Client::new(mo, 100);
    let d = delays.clone();
    std::thread::spawn(move || {
        for ev in conn.iter() {
            match ev {
                Ok(Event::Incoming(Packet::ConnAck(_))) => {
                    let _ = client.subscribe("flowtwin/+/+/measurements", QoS::AtLeastOnce);
                }
                Ok(Event::Incoming(Packet::Publish(p))) => {
                    let now = chrono::Utc::now();
                    let v: serde_json::Value =
                        serde_json::from_slice(&p.payload).unwrap_or_default();
                    if v["period_s"].as_f64() == Some(1.0)
                        && let Some(t) = v["time"]
                            .as_str()
                            .and_then(|t| chrono::DateTime::parse_from_rfc3339(t).ok())
                    {
                        let delay = (now - t.with_timezone(&chrono::Utc))
                            .num_microseconds()
                            .unwrap_or(0) as f64
                            * 1e-3;
                        d.lock().expect("delays").push(delay);
                    }
                }
                Ok(_) => {}
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        }
    });
    let scada = Arc::new(ScadaStats::default());
    let clients_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("the clients' runtime");
    // The clients measure until a second before the service's stop (whose shutdown they would count).
    let clients_until = started + Duration::from_secs_f64(o.seconds - 1.0);
    for _ in 0..o.opcua_clients.unwrap_or(0) {
        clients_rt.spawn(opcua_client(
            opcua_port,
            o.conveyors,
            Duration::from_millis(o.opcua_publish_ms),
            scada.clone(),
            clients_until,
        ));
    }
    for _ in 0..o.modbus_pollers.unwrap_or(0) {
        clients_rt.spawn(modbus_poller(
            modbus_port,
            o.conveyors,
            scada.clone(),
            clients_until,
        ));
    }
    let ncores = std::thread::available_parallelism().map_or(2, |n| n.get()) as f64;
    let tick = 100.0; // USER_HZ
    let warmup = Duration::from_secs(15);
    let mut cpu0: Option<(Instant, u64)> = None;
    let mut last_cpu: Option<(Instant, u64)> = None;
    let mut minute_peaks: Vec<f64> = Vec::new();
    let mut peak = 0.0f64;
    let mut next_minute = started + Duration::from_secs(60);
    println!(
        "serve bench: {} conveyor(s) of sim:high-speed at 60 fps{}, {} s, embedded broker, {} cores",
        o.conveyors,
        if o.fast {
            " as fast as they go"
        } else {
            " in real time"
        },
        o.seconds,
        ncores
    );
    loop {
        std::thread::sleep(Duration::from_secs(5));
        let (Some(t), Some(r)) = (cpu_ticks(pid), rss_mb(pid)) else {
            break;
        };
        let now = Instant::now();
        if cpu0.is_none() && now - started >= warmup {
            cpu0 = Some((now, t));
        }
        last_cpu = Some((now, t));
        peak = peak.max(r);
        if now >= next_minute {
            minute_peaks.push(peak);
            println!(
                "  minute {:>3}: RSS peak {:.1} MB",
                minute_peaks.len(),
                peak
            );
            peak = 0.0;
            next_minute += Duration::from_secs(60);
        }
    }
    let out = child.wait_with_output().expect("serve ends");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    let cpu = match (cpu0, last_cpu) {
        (Some((a, ta)), Some((b, tb))) if b > a => {
            (tb - ta) as f64 / tick / (b - a).as_secs_f64() / ncores
        }
        _ => f64::NAN,
    };
    let mut d = delays.lock().expect("delays").clone();
    d.sort_by(f64::total_cmp);
    println!(
        "CPU {:.1} % of the machine ({:.2} cores) after the first {} s",
        100.0 * cpu,
        cpu * ncores,
        warmup.as_secs()
    );
    println!(
        "measurements: {} after their period's end by p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        d.len(),
        percentile(&d, 0.5),
        percentile(&d, 0.99),
        d.last().copied().unwrap_or(f64::NAN)
    );
    if o.opcua_clients.is_some() {
        let mut d = scada.opcua.lock().expect("opcua").clone();
        d.sort_by(f64::total_cmp);
        println!(
            "OPC UA: {} clients connected, {} notifications after their period's end by p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
            scada
                .opcua_connected
                .load(std::sync::atomic::Ordering::Relaxed),
            d.len(),
            percentile(&d, 0.5),
            percentile(&d, 0.99),
            d.last().copied().unwrap_or(f64::NAN)
        );
    }
    if o.modbus_pollers.is_some() {
        let mut rt = scada.modbus_rtt.lock().expect("modbus").clone();
        rt.sort_by(f64::total_cmp);
        let mut fresh = scada.modbus_fresh.lock().expect("modbus").clone();
        fresh.sort_by(f64::total_cmp);
        println!(
            "Modbus: {} reads (errors {}), round trip p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; a period first seen p50 {:.1} ms, p99 {:.1} ms after its end",
            rt.len(),
            scada
                .modbus_errors
                .load(std::sync::atomic::Ordering::Relaxed),
            percentile(&rt, 0.5),
            percentile(&rt, 0.99),
            rt.last().copied().unwrap_or(f64::NAN),
            percentile(&fresh, 0.5),
            percentile(&fresh, 0.99)
        );
    }
    if peak > 0.0 {
        minute_peaks.push(peak);
    }
    if let (Some(first), Some(last)) = (minute_peaks.first(), minute_peaks.last()) {
        println!(
            "RSS: minute 1 peak {first:.1} MB, last {last:.1} MB ({:+.1} %)",
            100.0 * (last / first - 1.0)
        );
    }
    let wall = started.elapsed().as_secs_f64();
    if let Some(cs) = summary["conveyors"].as_array() {
        let frames: Vec<u64> = cs.iter().filter_map(|c| c["frames"].as_u64()).collect();
        let total: u64 = frames.iter().sum();
        println!(
            "frames: {} in all, {:.0} frames/s per conveyor over the run ({:.1} s)",
            total,
            total as f64 / frames.len().max(1) as f64 / o.seconds,
            wall
        );
    }
    std::process::ExitCode::SUCCESS
}

/// What the OPC UA clients and Modbus pollers measured (ms).
#[derive(Default)]
struct ScadaStats {
    opcua: Mutex<Vec<f64>>,
    opcua_connected: std::sync::atomic::AtomicUsize,
    modbus_rtt: Mutex<Vec<f64>>,
    modbus_fresh: Mutex<Vec<f64>>,
    modbus_errors: std::sync::atomic::AtomicUsize,
}

fn ms_since(t: chrono::DateTime<chrono::Utc>) -> f64 {
    (chrono::Utc::now() - t).num_microseconds().unwrap_or(0) as f64 * 1e-3
}

/// One OPC UA client: an anonymous session, a 1 s subscription to every conveyor's `VolumeFlow` and
/// `MasterTotalizer`; each notification's delay after its source timestamp (the period's end).
async fn opcua_client(
    port: u16,
    conveyors: usize,
    publishing: Duration,
    stats: Arc<ScadaStats>,
    measure_until: Instant,
) {
    use opcua::client::{ClientBuilder, DataChangeCallback, IdentityToken};
    use opcua::types::{
        AttributeId, MessageSecurityMode, MonitoredItemCreateRequest, MonitoringMode,
        MonitoringParameters, NodeId, ReadValueId, TimestampsToReturn,
    };
    let pki = std::env::temp_dir().join("flowtwin-bench-opcua-client");
    let until = Instant::now() + Duration::from_secs(30);
    let session = loop {
        let Ok(mut client) = ClientBuilder::new()
            .application_name("flowtwin bench client")
            .application_uri("urn:flowtwin-bench-client")
            .pki_dir(&pki)
            .session_retry_limit(3)
            .client()
        else {
            return;
        };
        let url = format!("opc.tcp://127.0.0.1:{port}/");
        match client
            .connect_to_matching_endpoint(
                (
                    url.as_str(),
                    "http://opcfoundation.org/UA/SecurityPolicy#None",
                    MessageSecurityMode::None,
                ),
                IdentityToken::Anonymous,
            )
            .await
        {
            Ok((s, lp)) => {
                lp.spawn();
                s.wait_for_connection().await;
                break s;
            }
            Err(_) if Instant::now() < until => {
                tokio::time::sleep(Duration::from_millis(500)).await
            }
            Err(e) => {
                eprintln!("serve bench: an OPC UA client did not connect: {e}");
                return;
            }
        }
    };
    // flowtwin's namespace (1 when the server does not say).
    let ns = support::opcua::namespace_index(&session).await.unwrap_or(1);
    let s2 = stats.clone();
    let Ok(sub) = session
        .create_subscription(
            publishing,
            30,
            10,
            1000,
            0,
            true,
            DataChangeCallback::new(move |v, _| {
                if let Some(t) = v.source_timestamp
                    && Instant::now() < measure_until
                {
                    s2.opcua
                        .lock()
                        .expect("opcua")
                        .push(ms_since(t.as_chrono()));
                }
            }),
        )
        .await
    else {
        return;
    };
    let items = (1..=conveyors)
        .flat_map(|c| ["VolumeFlow", "MasterTotalizer"].map(|v| format!("Conveyors/c{c}/{v}")))
        .map(|path| MonitoredItemCreateRequest {
            item_to_monitor: ReadValueId {
                node_id: NodeId::new(ns, path),
                attribute_id: AttributeId::Value as u32,
                ..Default::default()
            },
            monitoring_mode: MonitoringMode::Reporting,
            requested_parameters: MonitoringParameters {
                sampling_interval: 0.0,
                queue_size: 2,
                discard_oldest: true,
                ..Default::default()
            },
        })
        .collect();
    if session
        .create_monitored_items(sub, TimestampsToReturn::Both, items)
        .await
        .is_ok()
    {
        stats
            .opcua_connected
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
    // The session lives as long as the runtime.
    std::future::pending::<()>().await;
}

/// One Modbus poller: every 100 ms each conveyor's block, timed; a new period's end noted once.
async fn modbus_poller(
    port: u16,
    conveyors: usize,
    stats: Arc<ScadaStats>,
    measure_until: Instant,
) {
    use tokio_modbus::prelude::*;
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    let until = Instant::now() + Duration::from_secs(30);
    let mut ctx = loop {
        match tcp::connect(addr).await {
            Ok(c) => break c,
            Err(_) if Instant::now() < until => {
                tokio::time::sleep(Duration::from_millis(500)).await
            }
            Err(e) => {
                eprintln!("serve bench: a Modbus poller did not connect: {e}");
                return;
            }
        }
    };
    let mut seen = vec![0u64; conveyors];
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    while Instant::now() < measure_until {
        tick.tick().await;
        for (k, last) in seen.iter_mut().enumerate() {
            let t0 = Instant::now();
            match ctx.read_input_registers(100 * (k as u16 + 1), 30).await {
                Ok(Ok(r)) => {
                    let rtt = t0.elapsed().as_secs_f64() * 1e3;
                    stats.modbus_rtt.lock().expect("modbus").push(rtt);
                    let ms = r[4..8].iter().fold(0u64, |acc, w| (acc << 16) | *w as u64);
                    if ms != *last
                        && *last != 0
                        && let Some(end) = chrono::DateTime::from_timestamp_millis(ms as i64)
                    {
                        stats
                            .modbus_fresh
                            .lock()
                            .expect("modbus")
                            .push(ms_since(end));
                    }
                    *last = ms;
                }
                other => {
                    if stats
                        .modbus_errors
                        .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
                        == 0
                    {
                        eprintln!("serve bench: a Modbus read failed: {other:?}");
                    }
                }
            }
        }
    }
}
