use flowtwin::image::preprocess::RoiView;
use flowtwin::image::stage::{self, ImageParams};
use flowtwin::sim::Simulator;
fn main() {
    let preset = std::env::args().nth(1).unwrap_or("harsh".into());
    let sim = Simulator::from_preset(&preset, 33).expect("preset");
    let p = ImageParams::default();
    let (mut gaps, mut jumps, mut n) = (0, 0, 0);
    for k in (0..sim.frame_count()).step_by(10) {
        let f = sim.frame(k).roi_image;
        let out = stage::detect(&RoiView::full(&f).unwrap(), &p);
        let px: Vec<(usize, usize)> = out.skeleton.pixels().collect();
        for w in px.windows(2) {
            if w[1].0 - w[0].0 > 4 {
                gaps += 1;
            }
            if (w[1].1 as i64 - w[0].1 as i64).abs() > 3 {
                jumps += 1;
            }
        }
        n += 1;
    }
    println!(
        "{preset}: per frame {:.1} gaps > 3 columns, {:.1} jumps > 3 rows",
        gaps as f64 / n as f64,
        jumps as f64 / n as f64
    );
}
