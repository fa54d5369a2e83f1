//! Runs the image stage on a loaded low-speed simulator frame N times (for callgrind/perf).
use flowtwin::image::preprocess::RoiView;
use flowtwin::image::stage::{self, ImageParams};
use flowtwin::sim::Simulator;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let sim = Simulator::from_preset("low-speed", 11).expect("preset");
    let frame = sim.frame(sim.frame_count() / 2).roi_image;
    let view = RoiView::full(&frame).expect("view");
    let p = ImageParams::default();
    let mut total = 0;
    for _ in 0..n {
        total += stage::detect(&view, &p).features.len();
    }
    println!("{total}");
}
