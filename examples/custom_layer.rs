//! Log a layer of your own into flowtwin's Rerun recording, beside the standard ones: here the
//! highest point of each frame's cross-section, as a 3-D marker riding on the belt and a labelled
//! series, computed from the pipeline's [`FrameOutput`].
//!
//! ```text
//! cargo run --release --example custom_layer             # writes recordings/custom_layer.rrd
//! rerun recordings/custom_layer.rrd
//! ```
//! Entities under `world/belt/` move with the belt (they are in belt coordinates, x, y, z of
//! docs/formats.md); series under `metrics/` show in the default blueprint's time-series views.

use std::sync::atomic::AtomicBool;

use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_pipeline::{Flow, FrameOutput, PipelineConfig};
use flowtwin_sim::Simulator;
use flowtwin_viz::{Recorder, RecorderOptions, SceneInfo};
use rerun::archetypes::{Points3D, Scalars};

/// The frame's highest feature point (x, y on the laser plane), if it has any.
fn peak(out: &FrameOutput) -> Option<(f64, f64)> {
    out.profile
        .iter()
        .map(|p| (p.x, p.y))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let sim = Simulator::from_preset("high-speed", 1)?;
    let config = PipelineConfig::new(
        ImageParams::default(),
        GeometryParams::default(),
        sim.calibration().clone(),
    );
    let mut options = RecorderOptions::new("custom_layer");
    options.save = Some(RecorderOptions::default_save_path("custom_layer"));
    let mut recorder = Recorder::new(&options, &SceneInfo::from_calibration(&config.calibration))?;
    let stop = AtomicBool::new(false);
    let mut error = None;
    flowtwin_pipeline::run(&sim, &config, &stop, |out| {
        let logged = recorder.log_frame(&out).and_then(|()| {
            let Some((x, y)) = peak(&out) else {
                return Ok(());
            };
            let marker = Points3D::new([[x as f32, y as f32, out.z_mm as f32]])
                .with_colors([[255, 0, 255]])
                .with_radii([8.0])
                .with_labels([format!("{y:.0} mm")]);
            recorder.log_custom(&out, "world/belt/peak", &marker)?;
            recorder.log_custom(&out, "metrics/peak_feature_mm", &Scalars::single(y))
        });
        match logged {
            Ok(()) => Flow::Continue,
            Err(e) => {
                error = Some(e);
                Flow::Stop
            }
        }
    })?;
    if let Some(e) = error {
        return Err(e.into());
    }
    let summary = recorder.finish()?;
    println!(
        "{} frames logged to {} ({:.1} MB), with the layers world/belt/peak and metrics/peak_feature_mm",
        summary.frames,
        options
            .save
            .as_deref()
            .map_or_else(String::new, |p| p.display().to_string()),
        summary.file_bytes.unwrap_or(0) as f64 / 1e6
    );
    Ok(())
}
