//! The soak run shared by `benches/soak.rs` (an hour) and `tests/soak.rs` (two minutes): the real
//! pipeline (`flowtwin_pipeline::run`, the simulator as its source, the geometry keeping the latest N m of
//! surface, a sink that drops the outputs or records them to an `.rrd` as `run --save` does) over simulated 60 fps input, sampling the resident memory
//! (`VmRSS` of `/proc/self/status`) every simulated second and reporting each simulated minute's peak,
//! median and last sample. The check compares the peaks (the memory a minute needed at most): the
//! first minute's median is pulled down by the start-up ramp (caches filling), its peak is not.

// Shared by a bench and a test, each using part of it.
#![allow(dead_code)]

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_pipeline::{Flow, PipelineConfig};
use flowtwin_sim::{SceneConfig, Simulator};
use flowtwin_viz::{Recorder, RecorderOptions, SceneInfo};

/// What to run.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Simulated minutes (60 fps: 3600 frames each).
    pub minutes: usize,
    /// Metres of surface kept (`--keep-m`).
    pub keep_m: f64,
    /// Image-stage (and rendering) worker threads.
    pub workers: usize,
    pub preset: String,
    /// The preset's material repeats every this many mm (the scene never runs out of material).
    pub repeat_mm: f64,
    pub seed: u64,
    /// Largest allowed growth of the resident memory from the first minute to the last.
    pub tolerance: f64,
    /// Record every frame (the default layers) to this `.rrd`, in parts of 5 minutes, as `run --save`.
    pub save: Option<std::path::PathBuf>,
    /// The recording's part length with `save` (`run --part-minutes`).
    pub part_minutes: f64,
}

impl Default for SoakOptions {
    fn default() -> Self {
        SoakOptions {
            minutes: 60,
            keep_m: 10.0,
            workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            preset: "high-speed".into(),
            repeat_mm: 28_000.0,
            seed: 60,
            tolerance: 0.10,
            save: None,
            part_minutes: flowtwin_viz::DEFAULT_PART_MINUTES,
        }
    }
}

/// One sample at the end of a simulated minute.
#[derive(Debug, Clone, Copy)]
pub struct MinuteSample {
    pub minute: usize,
    pub frames: usize,
    /// Resident memory at the minute's last frame, MB.
    pub rss_mb: f64,
    /// The highest of the minute's 60 samples (one per simulated second), MB: what the check compares.
    pub peak_mb: f64,
    /// The median of those samples, MB.
    pub median_mb: f64,
    /// The lowest of them, MB.
    pub min_mb: f64,
    /// Wall time since the start of the pipeline, s.
    pub wall_s: f64,
    /// Simulated seconds per wall second so far.
    pub realtime_factor: f64,
}

/// What a soak run measured.
#[derive(Debug, Clone)]
pub struct SoakReport {
    pub samples: Vec<MinuteSample>,
    pub frames: usize,
    pub warnings: usize,
    pub wall_s: f64,
    pub simulated_s: f64,
    pub rss_before_mb: f64,
    /// Surface held at the end: vertices, triangles, bytes.
    pub surface: (usize, usize, usize),
    pub belt_travel_m: f64,
    pub volume_m3: f64,
    /// The recording's parts and their bytes in all, with `save`.
    pub recorded: Option<(Vec<std::path::PathBuf>, u64)>,
}

impl SoakReport {
    pub fn realtime_factor(&self) -> f64 {
        self.simulated_s / self.wall_s
    }

    /// Growth of the minute's peak resident memory from the first simulated minute to the last
    /// (0.05 = +5 %).
    pub fn rss_growth(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) if a.peak_mb > 0.0 => b.peak_mb / a.peak_mb - 1.0,
            _ => 0.0,
        }
    }
}

/// Resident memory of this process, MB (0 where `/proc` is missing).
pub fn rss_mb() -> f64 {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return 0.0;
    };
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}

/// Runs the soak; `progress` sees each minute's sample as it is taken.
pub fn run(
    opts: &SoakOptions,
    mut progress: impl FnMut(&MinuteSample),
) -> Result<SoakReport, String> {
    let mut cfg = SceneConfig::preset(&opts.preset).map_err(|e| e.to_string())?;
    let fps = cfg.motion.fps;
    let per_minute = (60.0 * fps).round() as usize;
    let per_second = (fps.round() as usize).max(1);
    cfg.frames = opts.minutes * per_minute;
    cfg.material.repeat_mm = opts.repeat_mm;
    let rss_before_mb = rss_mb();
    let sim = Arc::new(Simulator::new(&cfg, opts.seed).map_err(|e| e.to_string())?);
    // The empty belt as the simulator knows it, sampled every 10 mm.
    let he = sim.belt_half_extent_mm();
    let n = (2.0 * he / 10.0).floor() as usize;
    let belt_points = (0..=n)
        .map(|i| {
            let x = -he + i as f64 * 10.0;
            PlanePoint::new(x, sim.belt_y(x))
        })
        .collect();
    let belt = BeltProfile::new(belt_points).map_err(|e| e.to_string())?;
    let mut geometry = GeometryParams::default();
    geometry.surface.keep_mm = Some(opts.keep_m * 1000.0);
    let config = PipelineConfig {
        // Algorithm 1, as the figures in docs/benchmarks.md were measured.
        image: ImageParams {
            method: flowtwin_core::image::stage::Method::Paper,
            ..ImageParams::default()
        },
        geometry,
        calibration: sim.calibration().clone(),
        belt: Some(belt),
        bulk_density_kg_m3: Some(cfg.material.bulk_density_kg_m3),
        image_every: 0,
        keep_skeleton: false,
        workers: opts.workers.max(1),
        limit: None,
        realtime: false,
    };
    let mut recorder = match &opts.save {
        Some(path) => {
            let mut o = RecorderOptions::new("soak");
            o.save = Some(path.clone());
            o.part_minutes = Some(opts.part_minutes);
            o.conveyor_length_mm = opts.keep_m * 1000.0;
            let scene = SceneInfo::from_calibration(sim.calibration());
            Some(Recorder::new(&o, &scene).map_err(|e| e.to_string())?)
        }
        None => None,
    };
    let mut record_error = None;
    let stop = AtomicBool::new(false);
    let started = Instant::now();
    let mut samples = Vec::with_capacity(opts.minutes);
    let (mut seen, mut warnings) = (0usize, 0usize);
    let mut minute: Vec<f64> = Vec::with_capacity(per_minute / per_second + 1);
    let (summary, recon) = flowtwin_pipeline::run(sim.as_ref(), &config, &stop, |out| {
        seen += 1;
        warnings += out.warnings.len();
        if let Some(rec) = recorder.as_mut()
            && let Err(e) = rec.log_frame(&out)
        {
            record_error = Some(e.to_string());
            return Flow::Stop;
        }
        drop(out);
        if seen % per_second == 0 {
            minute.push(rss_mb());
        }
        if seen % per_minute == 0 {
            let wall_s = started.elapsed().as_secs_f64();
            let rss = minute.last().copied().unwrap_or_else(rss_mb);
            minute.sort_by(f64::total_cmp);
            let sample = MinuteSample {
                minute: seen / per_minute,
                frames: seen,
                rss_mb: rss,
                peak_mb: minute.last().copied().unwrap_or(rss),
                median_mb: minute.get(minute.len() / 2).copied().unwrap_or(rss),
                min_mb: minute.first().copied().unwrap_or(rss),
                wall_s,
                realtime_factor: seen as f64 / fps / wall_s,
            };
            minute.clear();
            progress(&sample);
            samples.push(sample);
        }
        Flow::Continue
    })
    .map_err(|e| e.to_string())?;
    if let Some(e) = record_error {
        return Err(e);
    }
    let recorded = recorder
        .map(|r| r.finish())
        .transpose()
        .map_err(|e| e.to_string())?;
    let wall_s = started.elapsed().as_secs_f64();
    let s = recon.surface();
    Ok(SoakReport {
        samples,
        frames: summary.frames,
        warnings,
        wall_s,
        simulated_s: summary.frames as f64 / fps,
        rss_before_mb,
        surface: (s.vertex_count(), s.triangle_count(), s.heap_bytes()),
        belt_travel_m: summary.belt_travel_mm / 1000.0,
        volume_m3: summary.cumulative_volume_m3,
        recorded: recorded.map(|r| (r.parts, r.file_bytes.unwrap_or(0))),
    })
}
