//! `flowtwin bench`: loads every frame into memory first (decoding and rendering are not timed), then
//! runs the image stage and the geometry over them on one thread and prints the per-frame medians.

use std::time::Instant;

use flowtwin::geometry::quality::{QualitySpace, mesh_quality};
use flowtwin::image::Frame;
use flowtwin::image::preprocess::RoiView;
use flowtwin::image::stage::{self, Method};
use flowtwin::pipeline::{self, Flow, GeometryStage, PipelineConfig};

use super::common::{DetectorArgs, GeometryArgs, InputArgs};

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub detector: DetectorArgs,
    #[command(flatten)]
    pub geometry: GeometryArgs,
    /// Empty-belt profile (belt.toml) for the cross-sections (simulated scenes: their own belt).
    #[arg(long)]
    pub belt: Option<std::path::PathBuf>,
    /// Run the whole sequence this many times (medians over all runs).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Print one JSON object (the contract's `bench` output).
    #[arg(long)]
    pub json: bool,
}

/// The contract's `bench` object, with a few more figures.
#[derive(Debug, serde::Serialize)]
pub struct BenchReport {
    pub frames: usize,
    pub method: Method,
    pub image_stage_ms: f64,
    pub geometry_stage_ms: f64,
    pub frame_ms: f64,
    pub features_per_frame: f64,
    pub skeleton_px_per_frame: f64,
    pub triangles: usize,
    pub interpolated_per_frame: f64,
    pub image_stage_p90_ms: f64,
    pub geometry_stage_p90_ms: f64,
    pub frames_per_s_one_core: f64,
    pub mesh_share_below_2: f64,
    pub mesh_share_above_5: f64,
}

fn median(v: &mut [f64]) -> f64 {
    percentile(v, 0.5)
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let input = args.input.resolve()?;
    let config = PipelineConfig {
        image: args.detector.params()?,
        geometry: args.geometry.params()?,
        calibration: input.calibration.clone(),
        belt: match &args.belt {
            Some(p) => Some(flowtwin::geometry::measure::BeltProfile::load(p)?),
            None => input.simulated_belt(),
        },
        bulk_density_kg_m3: None,
        image_every: 0,
        keep_skeleton: false,
        workers: 1,
        limit: None,
        realtime: false,
    };
    anyhow::ensure!(args.repeat >= 1, "--repeat 0: at least one run is needed");
    // Everything into memory first: (frame, the ROI to read in it, timestamp, speed).
    let roi = config.calibration.roi;
    let mut loaded: Vec<(Frame, flowtwin::image::Roi, f64, f64)> = Vec::new();
    let notes = pipeline::read_frames(&input.source, roi, input.limit, |k, t, v, frame| {
        match frame {
            Ok((f, roi)) => loaded.push((f, roi, t, v)),
            Err(e) => eprintln!("flowtwin bench: warning: {e} (frame {k} left out)"),
        }
        Flow::Continue
    })?;
    for n in notes {
        eprintln!("flowtwin bench: warning: {n}");
    }
    anyhow::ensure!(!loaded.is_empty(), "no frame could be loaded");

    let (mut image_ms, mut geometry_ms, mut frame_ms) = (vec![], vec![], vec![]);
    let (mut features, mut skeleton, mut interpolated, mut triangles) =
        (0usize, 0usize, 0usize, 0usize);
    let mut quality = None;
    for _ in 0..args.repeat {
        let mut geometry = GeometryStage::new(&config, loaded[0].2);
        (features, skeleton, interpolated, triangles) = (0, 0, 0, 0);
        for (k, (frame, roi, t, v)) in loaded.iter().enumerate() {
            let t0 = Instant::now();
            let detected = match RoiView::new(frame, *roi) {
                Ok(view) => stage::detect(&view, &config.image),
                Err(e) => {
                    eprintln!("flowtwin bench: warning: frame {k}: {e}; left out");
                    continue;
                }
            };
            let t1 = Instant::now();
            let out = geometry.process(&config, k, *t, *v, detected, None);
            let t2 = Instant::now();
            let (a, b) = ((t1 - t0).as_secs_f64() * 1e3, (t2 - t1).as_secs_f64() * 1e3);
            image_ms.push(a);
            geometry_ms.push(b);
            frame_ms.push(a + b);
            features += out.metrics.features;
            skeleton += out.metrics.skeleton_px;
            interpolated += out.metrics.interpolated;
            triangles += out.metrics.triangles;
        }
        let surface = geometry.reconstructor().surface();
        let positions: Vec<[f64; 3]> = surface.positions().collect();
        quality = Some(mesh_quality(
            &positions,
            surface.triangles(),
            QualitySpace::Surface,
        ));
    }
    let n = loaded.len() as f64;
    let frame_median = median(&mut frame_ms);
    let quality = quality.unwrap_or_default();
    let report = BenchReport {
        frames: loaded.len(),
        method: args.detector.method,
        image_stage_ms: median(&mut image_ms),
        geometry_stage_ms: median(&mut geometry_ms),
        frame_ms: frame_median,
        features_per_frame: features as f64 / n,
        skeleton_px_per_frame: skeleton as f64 / n,
        triangles,
        interpolated_per_frame: interpolated as f64 / n,
        image_stage_p90_ms: percentile(&mut image_ms, 0.9),
        geometry_stage_p90_ms: percentile(&mut geometry_ms, 0.9),
        frames_per_s_one_core: if frame_median > 0.0 {
            1000.0 / frame_median
        } else {
            0.0
        },
        mesh_share_below_2: quality.share_below_2,
        mesh_share_above_5: quality.share_above_5,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} ({} frames, method {}): image stage {:.3} ms, geometry {:.3} ms, frame {:.3} ms median \
             ({:.0} frames/s on one core); {:.1} features and {:.1} skeleton px per frame, {} triangles \
             ({:.0}% below aspect 2, {:.1}% above 5)",
            input.name,
            report.frames,
            report.method,
            report.image_stage_ms,
            report.geometry_stage_ms,
            report.frame_ms,
            report.frames_per_s_one_core,
            report.features_per_frame,
            report.skeleton_px_per_frame,
            report.triangles,
            100.0 * report.mesh_share_below_2,
            100.0 * report.mesh_share_above_5,
        );
    }
    Ok(())
}
