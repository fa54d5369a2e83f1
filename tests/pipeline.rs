//! The pipeline as a live camera feeds it: `realtime` plays the input at its capture rate, and every
//! output carries the instant its frame was captured (the origin of the latency the recorder logs).

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use flowtwin::geometry::reconstruct::GeometryParams;
use flowtwin::image::stage::ImageParams;
use flowtwin::pipeline::{self, Flow, PipelineConfig};
use flowtwin::sim::{SceneConfig, Simulator};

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
    let (summary, _) = pipeline::run(sim.as_ref(), &config(&sim, true), &stop, |out| {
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
