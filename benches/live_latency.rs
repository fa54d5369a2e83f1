//! Capture-to-viewer latency of the live stream (goal: ≤ 100 ms).
//!
//! A viewer receives a live stream through a gRPC server it hosts (`re_grpc_server::spawn_with_recv`, what
//! the `rerun` viewer runs). This bench hosts the same server in-process as the "viewer", runs the real
//! pipeline and `Recorder` with `--connect` to it, plays the simulated input at its capture rate (60 fps,
//! `--realtime`: frame k is released at t_k, as a camera delivers it) and times, for every frame, the
//! capture (the source releasing the frame) to the arrival of its data at the viewer's receiver. The
//! viewer then shows it on its next repaint (≤ 16.7 ms at 60 Hz, not included).
//!
//! `cargo bench --bench live_latency -- [FRAMES] [PRESET] [--save]` (default 600 frames of `high-speed`,
//! default layers; `--save` also writes an `.rrd` at the same time, as `run --save --connect` does).

use std::collections::BTreeMap;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_pipeline::{Flow, PipelineConfig};
use flowtwin_sim::Simulator;
use flowtwin_viz::{Recorder, RecorderOptions, SceneInfo};
use re_log_channel::DataSourceMessage;
use rerun::external::re_grpc_server::{self, ServerOptions, shutdown};
use rerun::log::{Chunk, LogMsg};

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let frames: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(600);
    let preset = args
        .iter()
        .find(|a| a.parse::<usize>().is_err() && !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| "high-speed".into());
    let save = args.iter().any(|a| a == "--save");

    let rt = tokio::runtime::Runtime::new().expect("a tokio runtime");
    let _guard = rt.enter();
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let addr: SocketAddr = ([127, 0, 0, 1], port).into();
    let (rx, _server) =
        re_grpc_server::spawn_with_recv(addr, ServerOptions::default(), shutdown::never());

    // Capture instants by frame, filled by the sink before it logs the frame.
    let captured: Arc<Mutex<Vec<Option<Instant>>>> = Arc::new(Mutex::new(vec![None; frames]));
    let arrivals: Arc<Mutex<BTreeMap<String, Vec<f64>>>> = Arc::default();
    let chunk_frames = RecorderOptions::new("x").mesh_chunk_frames.max(1);
    let viewer = {
        let (captured, arrivals) = (captured.clone(), arrivals.clone());
        std::thread::spawn(move || {
            while let Ok(msg) = rx.recv() {
                let now = Instant::now();
                let Some(DataSourceMessage::LogMsg(LogMsg::ArrowMsg(_, arrow))) = msg.data() else {
                    continue;
                };
                let Ok(chunk) = Chunk::from_arrow_msg(arrow) else {
                    continue;
                };
                let entity = chunk.entity_path().to_string();
                let group = match entity.trim_start_matches('/') {
                    e if e.starts_with("world/belt/mesh") => "world/belt/mesh/*",
                    e if e.starts_with("metrics/") => "metrics/*",
                    e => {
                        if e.starts_with("__") {
                            continue;
                        }
                        e
                    }
                }
                .to_owned();
                let Some(col) = chunk
                    .timelines()
                    .iter()
                    .find(|(n, _)| n.as_str() == "frame")
                    .map(|(_, c)| c.times_raw().to_vec())
                else {
                    continue;
                };
                let caps = captured.lock().expect("lock");
                let mut out = arrivals.lock().expect("lock");
                let latency = |f: i64| -> Option<f64> {
                    let c = usize::try_from(f)
                        .ok()
                        .and_then(|i| caps.get(i))
                        .copied()??;
                    Some(now.saturating_duration_since(c).as_secs_f64() * 1e3)
                };
                // A mesh chunk goes out with its last strip: its first strip waited chunk − 1 frames.
                if group == "world/belt/mesh/*" {
                    let oldest = out.entry("  its oldest strip".into()).or_default();
                    for &f in &col {
                        oldest.extend(latency(f - (chunk_frames as i64 - 1)));
                    }
                }
                let entry = out.entry(group).or_default();
                for &f in &col {
                    entry.extend(latency(f));
                }
            }
        })
    };

    let mut config = flowtwin_sim::SceneConfig::preset(&preset).expect("a preset");
    config.frames = frames;
    let sim = Arc::new(Simulator::new(&config, 7).expect("a scene"));
    let cal = sim.calibration().clone();
    let mut opts = RecorderOptions::new(format!("latency-{preset}"));
    opts.connect = Some(format!("rerun+http://127.0.0.1:{port}/proxy"));
    let tmp = std::env::temp_dir().join(format!("flowtwin-latency-{}.rrd", std::process::id()));
    opts.save = save.then(|| tmp.clone());
    let mut recorder = Recorder::new(&opts, &SceneInfo::from_calibration(&cal)).expect("recorder");
    let pconfig = PipelineConfig {
        // Algorithm 1, as the figures in docs/benchmarks.md were measured.
        image: ImageParams {
            method: flowtwin_core::image::stage::Method::Paper,
            ..ImageParams::default()
        },
        geometry: GeometryParams::default(),
        calibration: cal,
        belt: None,
        bulk_density_kg_m3: None,
        image_every: opts.image_every,
        keep_skeleton: true,
        workers: 2,
        limit: None,
        realtime: true,
    };
    let stop = AtomicBool::new(false);
    let mut sink_ms = Vec::with_capacity(frames);
    let started = Instant::now();
    let (summary, _) = flowtwin_pipeline::run(sim.as_ref(), &pconfig, &stop, |out| {
        if let Some(c) = out.captured {
            if let Some(slot) = captured.lock().expect("lock").get_mut(out.index as usize) {
                *slot = Some(c);
            }
            sink_ms.push(c.elapsed().as_secs_f64() * 1e3);
        }
        recorder.log_frame(&out).expect("logging");
        Flow::Continue
    })
    .expect("the pipeline");
    let wall = started.elapsed().as_secs_f64();
    let rec = recorder.finish().expect("finish");
    std::thread::sleep(Duration::from_millis(500));
    drop(rt);
    drop(viewer);
    std::fs::remove_file(&tmp).ok();

    println!(
        "{preset}: {} frames played at 60 fps in {wall:.2} s (realtime), default layers, --connect{}; \
         live frames decimated {}, deferred {}",
        summary.frames,
        if save { " + --save" } else { "" },
        rec.live_frames_decimated,
        rec.live_frames_deferred
    );
    println!("latency, ms from capture | median    p95    p99    max      n");
    let line = |name: &str, v: &mut Vec<f64>| {
        if v.is_empty() {
            return;
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        println!(
            "{name:<25}| {:>6.1} {:>6.1} {:>6.1} {:>6.1} {:>6}",
            q(0.5),
            q(0.95),
            q(0.99),
            v[v.len() - 1],
            v.len()
        );
    };
    line("to the recorder (sink)", &mut sink_ms);
    for (name, v) in arrivals.lock().expect("lock").iter_mut() {
        line(name, v);
    }
}
