//! Records a simulated scene with the Rerun recorder and measures what logging costs.
//!
//! The preset's frames go through the image stage and the geometry once; then `--frames N` frames are
//! logged from them (cycled, with time and belt travel running on, when N exceeds the preset's frames),
//! so the measured time is the recorder's alone.
//!
//! ```text
//! cargo run --release --features experiments --example record_sim -- [--preset high-speed] [--frames 3600] [--out recordings/sample.rrd]
//!     [--layers default] [--image-every 10] [--spawn] [--connect URL] [--serve] [--seed 1]
//! ```
//! Prints frames, the wall time of `log_frame` per frame, the process CPU time per frame while logging
//! (all threads: the batcher and the file writer included), the file size and MB per minute at 60 fps.
//! `FLOWTWIN_BBOX=1` also prints the bounds of the mesh chunks.

#[path = "../tests/support/sim_frames.rs"]
mod sim_frames;

use std::path::PathBuf;
use std::time::Instant;

use flowtwin_pipeline::FrameOutput;
use flowtwin_viz::{Layer, Layers, Recorder, RecorderOptions, SceneInfo};

/// Process CPU time (user + system), seconds, from /proc (Linux); 0 elsewhere.
fn cpu_time_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the command name (which is in parentheses and may hold spaces).
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    // utime and stime are fields 14 and 15 of stat, i.e. 11 and 12 after the state field.
    (ticks(11) + ticks(12)) / 100.0
}

fn shifted(base: &FrameOutput, k: u64, cycle: u64, dz: f64, dt: f64) -> FrameOutput {
    let mut f = base.clone();
    let off = cycle as f64 * dz;
    f.index = k;
    f.capture_time_s += cycle as f64 * dt;
    f.z_mm += off;
    f.metrics.frame = k;
    f.metrics.z_mm += off;
    for (z, _) in &mut f.interpolated {
        *z += off;
    }
    if let Some(m) = &mut f.mesh {
        for p in &mut m.positions {
            p[2] += off as f32;
        }
    }
    f
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut preset = "high-speed".to_owned();
    let mut frames: Option<u64> = None;
    let mut seed = 1u64;
    let mut opts = RecorderOptions::new("sample");
    opts.save = Some(PathBuf::from("recordings/sample.rrd"));
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--preset" => preset = val()?,
            "--frames" => frames = Some(val()?.parse()?),
            "--seed" => seed = val()?.parse()?,
            "--out" => opts.save = Some(PathBuf::from(val()?)),
            "--no-save" => opts.save = None,
            "--layers" => opts.layers = val()?.parse::<Layers>()?,
            "--image-every" => opts.image_every = val()?.parse()?,
            "--image-floor" => opts.image_floor = val()?.parse()?,
            "--conveyor-mm" => opts.conveyor_length_mm = val()?.parse()?,
            "--spawn" => opts.spawn = true,
            "--serve" => opts.serve = true,
            "--connect" => opts.connect = Some(val()?),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    opts.name = preset.clone();

    let mut drv = sim_frames::SimDriver::new(&preset, seed);
    drv.image_every = opts.image_every as u64;
    drv.keep_binary = opts.layers.contains(Layer::Binary);
    let n_sim = drv.frame_count();
    let t = Instant::now();
    let base: Vec<FrameOutput> = (0..n_sim).map(|k| drv.frame(k)).collect();
    eprintln!(
        "{n_sim} {preset} frames through the stages in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    if std::env::var_os("FLOWTWIN_BBOX").is_some() {
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for m in base.iter().filter_map(|f| f.mesh.as_ref()) {
            for p in &m.positions {
                for i in 0..3 {
                    lo[i] = lo[i].min(p[i]);
                    hi[i] = hi[i].max(p[i]);
                }
            }
        }
        eprintln!(
            "mesh bounds {lo:?} .. {hi:?}; scene {:?}",
            SceneInfo::from_calibration(drv.sim.calibration())
        );
    }
    let n = frames.unwrap_or(n_sim as u64);
    let last = base.last().ok_or("the preset has no frames")?;
    let fps = if last.capture_time_s > 0.0 {
        (n_sim as f64 - 1.0) / last.capture_time_s
    } else {
        60.0
    };
    let dt = n_sim as f64 / fps;
    let dz = last.z_mm + last.belt_speed_m_s * 1000.0 / fps;

    let scene = SceneInfo::from_calibration(drv.sim.calibration());
    let mut rec = Recorder::new(&opts, &scene)?;
    for url in rec.live_urls() {
        eprintln!("live: {url}");
    }
    let outputs: Vec<FrameOutput> = (0..n)
        .map(|k| {
            let i = (k % n_sim as u64) as usize;
            shifted(&base[i], k, k / n_sim as u64, dz, dt)
        })
        .collect();
    let cpu0 = cpu_time_s();
    let t0 = Instant::now();
    for f in &outputs {
        rec.log_frame(f)?;
    }
    let logged = t0.elapsed().as_secs_f64();
    let summary = rec.finish()?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_time_s() - cpu0;
    let mb = summary.file_bytes.unwrap_or(0) as f64 / 1e6;
    let minutes = n as f64 / fps / 60.0;
    println!(
        "frames {n} ({:.1} s of input at {fps:.0} fps), layers {}",
        n as f64 / fps,
        opts.layers
    );
    println!(
        "log_frame: {:.1} µs/frame wall in the caller; {:.1} s to finish; all threads {:.1} µs CPU/frame",
        1e6 * summary.log_time_s / n as f64,
        wall - logged,
        1e6 * cpu / n as f64
    );
    println!(
        "file {:?}: {mb:.1} MB, {:.1} MB per minute of input; {} images, {} mesh chunks ({} triangles), {} cleared",
        summary.save.as_deref().unwrap_or(std::path::Path::new("-")),
        mb / minutes.max(1e-9),
        summary.images,
        summary.mesh_chunks,
        summary.triangles,
        summary.chunks_cleared
    );
    if summary.live_frames_decimated + summary.live_frames_deferred > 0 {
        println!(
            "live view: {} frames decimated, {} deferred",
            summary.live_frames_decimated, summary.live_frames_deferred
        );
    }
    Ok(())
}
