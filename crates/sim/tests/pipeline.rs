//! The pipeline as a live camera feeds it: `realtime` plays the input at its capture rate, and every
//! output carries the instant its frame was captured (the origin of the latency the recorder logs).

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_pipeline::{Flow, PipelineConfig};
use flowtwin_sim::{SceneConfig, Simulator};

fn scene(frames: usize) -> Arc<Simulator> {
    let mut config = SceneConfig::preset("high-speed").expect("preset");
    config.frames = frames;
    Arc::new(Simulator::new(&config, 5).expect("scene"))
}

fn config(sim: &Simulator, realtime: bool) -> PipelineConfig {
    PipelineConfig {
        image: ImageParams::default(),
        geometry: GeometryParams::default(),
        calibration: sim.calibration().clone(),
        belt: None,
        bulk_density_kg_m3: None,
        image_every: 0,
        keep_skeleton: false,
        workers: 2,
        limit: None,
        realtime,
    }
}

#[test]
fn realtime_releases_each_frame_no_earlier_than_its_capture_time() {
    let sim = scene(24);
    let stop = AtomicBool::new(false);
    let started = Instant::now();
    let mut captured = Vec::new();
    let (summary, _) = flowtwin_pipeline::run(sim.as_ref(), &config(&sim, true), &stop, |out| {
        captured.push((out.index as usize, out.captured.expect("a capture instant")));
        Flow::Continue
    })
    .expect("run");
    assert_eq!(summary.frames, 24);
    let t0 = sim.timestamp_s(0);
    for &(k, at) in &captured {
        let due = sim.timestamp_s(k) - t0;
        let at = at.duration_since(started).as_secs_f64();
        assert!(
            at + 1e-3 >= due,
            "frame {k} released at {at:.4} s, due at {due:.4} s"
        );
    }
    // The whole run lasts at least the input's duration (23 frame periods at 60 fps).
    assert!(
        summary.wall_s >= sim.timestamp_s(23) - t0 - 1e-3,
        "{summary:?}"
    );
}

/// A rolling shutter (2 µs a row at 6 m/s) sees each point of the line up to a few mm of belt from the
/// frame's row. With the readout in the calibration the surface's measured vertices sit where they were
/// seen, and their heights match the true surface there; on their rows they would not (the beds are
/// rough at that scale).
#[test]
fn a_rolling_shutters_points_are_placed_where_the_sensor_saw_them() {
    let mut scene = SceneConfig::preset("high-speed").expect("preset");
    scene.frames = 120;
    scene.sensor.line_time_s = 2e-6;
    let sim = Simulator::new(&scene, 4142).expect("scene");
    assert!(sim.calibration().readout.is_some());
    let errors = |calibration: flowtwin_core::geometry::calibration::Calibration| {
        let config = PipelineConfig {
            image: ImageParams {
                method: flowtwin_core::image::stage::Method::Subpixel,
                ..Default::default()
            },
            calibration,
            ..config(&sim, false)
        };
        let stop = AtomicBool::new(false);
        let mut rows = Vec::new();
        let (_, recon) = flowtwin_pipeline::run(&sim, &config, &stop, |out| {
            rows.push(out.z_mm);
            Flow::Continue
        })
        .expect("runs");
        // The measured rows' vertices (interpolated rows are ≥ 16 mm from them) on loaded belt.
        let mut e: Vec<f64> = recon
            .surface()
            .positions()
            .filter(|p| {
                let i = rows.partition_point(|&z| z < p[2]);
                let near = |j: usize| rows.get(j).is_some_and(|&z| (z - p[2]).abs() < 4.0);
                (near(i) || (i > 0 && near(i - 1)))
                    && sim.height_at(p[0], p[2]) - sim.belt_y(p[0]) > 5.0
            })
            .map(|p| (p[1] - sim.height_at(p[0], p[2])).abs())
            .collect();
        assert!(e.len() > 1000, "{} vertices", e.len());
        e.sort_by(f64::total_cmp);
        e[e.len() / 2]
    };
    let placed = errors(sim.calibration().clone());
    let on_rows = errors(
        sim.calibration()
            .clone()
            .with_readout(None)
            .expect("a global shutter"),
    );
    eprintln!("median |height error|: placed {placed:.3} mm, on their rows {on_rows:.3} mm");
    assert!(
        placed < 0.25 && placed < 0.7 * on_rows,
        "placed {placed:.3} mm, on rows {on_rows:.3} mm"
    );
}
