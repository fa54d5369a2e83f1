//! Runs the image stage on a loaded low-speed simulator frame N times (for callgrind/perf):
//! `profile_image_stage [N] [skeleton|run|gray]`.
use flowtwin::image::preprocess::RoiView;
use flowtwin::image::stage::{self, CentreLine, ImageParams};
use flowtwin::sim::Simulator;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let sim = Simulator::from_preset("low-speed", 11).expect("preset");
    let frame = sim.frame(sim.frame_count() / 2).roi_image;
    let view = RoiView::full(&frame).expect("view");
    // Optional second argument: the centre line (skeleton, run, gray).
    let centre_line = match std::env::args().nth(2).as_deref() {
        Some("skeleton") => CentreLine::Skeleton,
        Some("run") => CentreLine::Run,
        _ => CentreLine::Gray,
    };
    let p = ImageParams {
        centre_line,
        ..Default::default()
    };
    let mut total = 0;
    for _ in 0..n {
        total += stage::detect(&view, &p).features.len();
    }
    println!("{total}");
}
