//! Runs the image stage on a loaded simulator frame N times (for callgrind/perf):
//! `profile_image_stage [N] [skeleton|run|gray] [PRESET]`. Without a preset: the middle frame of
//! `low-speed` with the default detector; with one: the most loaded of every 20th frame of PRESET with
//! `subpixel`, as the `image_stage_loaded_850x500_rgb` bench. `LINE_SOURCE=skeleton` chooses `subpixel`'s
//! line among the thinned skeleton's pixels.
use flowtwin_core::image::preprocess::{self, RoiView};
use flowtwin_core::image::stage::{self, CentreLine, ImageParams, LineSource, Method};
use flowtwin_sim::Simulator;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let preset = std::env::args().nth(3);
    let preset_given = preset.is_some();
    let sim = Simulator::from_preset(preset.as_deref().unwrap_or("low-speed"), 11).expect("preset");
    let t = ImageParams::default().preprocess.threshold;
    let frame = match preset {
        None => sim.frame(sim.frame_count() / 2).roi_image,
        Some(_) => (0..sim.frame_count())
            .step_by(20)
            .map(|k| sim.frame(k).roi_image)
            .max_by_key(|f| {
                let view = RoiView::full(f).expect("view");
                preprocess::binarize(&view, t).count_ones()
            })
            .expect("frames"),
    };
    let view = RoiView::full(&frame).expect("view");
    // Optional second argument: the centre line (skeleton, run, gray).
    let centre_line = match std::env::args().nth(2).as_deref() {
        Some("skeleton") => CentreLine::Skeleton,
        Some("run") => CentreLine::Run,
        _ => CentreLine::Gray,
    };
    let p = ImageParams {
        centre_line,
        method: if preset_given {
            Method::Subpixel
        } else {
            Method::default()
        },
        line_source: match std::env::var("LINE_SOURCE").as_deref() {
            Ok("skeleton") => LineSource::Skeleton,
            _ => LineSource::Stripe,
        },
        ..Default::default()
    };
    let mut total = 0;
    for _ in 0..n {
        total += stage::detect(&view, &p).features.len();
    }
    println!("{total}");
}
