//! The plant service under load: `flowtwin serve` (the release binary) with N simulated conveyors at
//! 60 fps in real time and the embedded broker, a subscriber recording every measurement. Prints the
//! service's CPU (share of the whole machine, from /proc/PID/stat after the first 15 s), its resident
//! memory every simulated minute (peak of samples every 5 s), the delay of each `measurements`
//! message after its period's end (p50, p99, max) and the frames each conveyor processed.
//!
//! ```sh
//! cargo bench --bench serve                               # 8 conveyors, 2 minutes
//! cargo bench --bench serve -- --conveyors 8 --seconds 3600   # the hour's soak
//! cargo bench --bench serve -- --conveyors 1 --fast --seconds 30   # one conveyor as fast as it goes
//! ```

use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rumqttc::{Client, Event, MqttOptions, Packet, QoS};

struct Options {
    conveyors: usize,
    seconds: f64,
    fast: bool,
}

fn parse() -> Result<Options, String> {
    let mut o = Options {
        conveyors: 8,
        seconds: 120.0,
        fast: false,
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
            other => {
                return Err(format!(
                    "unknown argument `{other}`; usage: cargo bench --bench serve -- [--conveyors N] [--seconds S] [--fast]"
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
    let mut site = format!(
        "[site]\nname = \"bench\"\nstate_dir = \"state\"\n[mqtt]\nlisten = \"127.0.0.1:{port}\"\npublish_every_s = 1.0\n"
    );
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
    let until = Instant::now() + Duration::from_secs(10);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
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
