//! The image stage on an 850×500 RGB ROI holding a realistic laser stripe: frame → feature points,
//! and each step on its own. Goal: ≤ 0.25 ms median for the whole stage on one core.
//!
//! Two frames: the simulator's `low-speed` preset with the heap under the laser (the realistic
//! case), and a synthetic stress frame with a thicker stripe, taller heaps and 0.1 % salt noise.

use criterion::{Criterion, criterion_group, criterion_main};
use flowtwin_core::choice::Choice;
use flowtwin_core::frame::Frame;
use flowtwin_core::image::preprocess::{self, RoiView};
use flowtwin_core::image::stage::{self, ImageParams, LineSource, Method};
use flowtwin_core::image::{features, path, prune, thin};
use flowtwin_sim::Simulator;
use std::hint::black_box;

/// A green laser line over gravel heaps: a Gaussian cross-profile (σ ≈ 2 px) saturating at its core,
/// speckle, a dark noisy background with salt-and-pepper, like a frame of the paper's camera.
fn stripe_frame(width: u32, height: u32, seed: u64) -> Frame {
    let mut s = seed | 1;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let bumps: Vec<(f64, f64, f64)> = (0..60)
        .map(|_| (rnd() * width as f64, 3.0 + rnd() * 6.0, 2.0 + rnd() * 8.0))
        .collect();
    let centre: Vec<f64> = (0..width)
        .map(|u| {
            let u = u as f64;
            let heap = 160.0 * (-((u - 420.0) / 170.0).powi(2)).exp()
                + 60.0 * (-((u - 650.0) / 60.0).powi(2)).exp();
            let gravel: f64 = bumps
                .iter()
                .map(|&(c, h, w)| h * (-((u - c) / w).powi(2)).exp())
                .sum();
            height as f64 - 60.0 - heap - gravel
        })
        .collect();
    let speckle: Vec<f64> = (0..width).map(|_| 0.75 + 0.5 * rnd()).collect();
    let img = ::image::RgbImage::from_fn(width, height, |x, y| {
        let d = y as f64 - centre[x as usize];
        let laser = 480.0 * speckle[x as usize] * (-0.5 * (d / 2.0).powi(2)).exp();
        let ambient = 18.0 + 8.0 * rnd();
        let salt = rnd();
        if salt < 0.001 {
            return ::image::Rgb([255, 255, 255]);
        }
        if salt > 0.999 {
            return ::image::Rgb([0, 0, 0]);
        }
        let c = |k: f64| (ambient + k * laser).min(255.0) as u8;
        ::image::Rgb([c(0.35), c(1.0), c(0.35)])
    });
    Frame::Rgb(img)
}

/// The ROI of a loaded frame of the simulator's low-speed preset.
fn simulated_frame() -> Frame {
    let sim = Simulator::from_preset("low-speed", 11).expect("preset");
    sim.frame(sim.frame_count() / 2).roi_image
}

/// The ROI of the most loaded of every 20th frame of `preset` (the most foreground pixels).
fn loaded_frame(preset: &str, threshold: u8) -> Frame {
    let sim = Simulator::from_preset(preset, 11).expect("preset");
    (0..sim.frame_count())
        .step_by(20)
        .map(|k| sim.frame(k).roi_image)
        .max_by_key(|f| {
            let view = RoiView::full(f).expect("view");
            preprocess::binarize(&view, threshold).count_ones()
        })
        .expect("frames")
}

/// The most loaded of every 20th frame of the family's harsh-low scene 60002 (bright ambient), by
/// the foreground above each frame's own threshold.
fn bright_loaded_frame() -> Frame {
    let setting = flowtwin_sim::family::Setting::named("harsh-low").expect("setting");
    let scene = flowtwin_sim::family::draw(setting, 60002, flowtwin_sim::family::FRAMES);
    let sim = Simulator::new(&scene, 60002).expect("scene");
    let params = ImageParams::default();
    (0..sim.frame_count())
        .step_by(20)
        .map(|k| sim.frame(k).roi_image)
        .max_by_key(|f| {
            let view = RoiView::full(f).expect("view");
            let t = params.preprocess.frame_threshold(&view).threshold;
            preprocess::binarize(&view, t).count_ones()
        })
        .expect("frames")
}

/// The thinned ROI of a `harsh` frame with the most skeleton pixels off the topmost line among a few.
fn harsh_thinned(threshold: u8) -> flowtwin_core::image::bitmap::Bitmap {
    let sim = Simulator::from_preset("harsh", 11).expect("preset");
    (0..sim.frame_count())
        .step_by(20)
        .map(|k| {
            let frame = sim.frame(k).roi_image;
            let view = RoiView::full(&frame).expect("view");
            let mut img = preprocess::binarize(&view, threshold);
            thin::thin_in_place(&mut img);
            thin::remove_staircases(&mut img);
            img
        })
        .max_by_key(|img| img.count_ones() - prune::topmost_per_column(img).len())
        .expect("frames")
}

fn bench(c: &mut Criterion) {
    let params = ImageParams::default();
    let stress = stripe_frame(850, 500, 7);
    let stress_view = RoiView::full(&stress).expect("view");
    c.bench_function(
        "image_stage_stress_850x500_rgb/frame_to_features/paper",
        |b| b.iter(|| stage::detect(black_box(&stress_view), &params)),
    );

    let frame = simulated_frame();
    let view = RoiView::full(&frame).expect("view");
    let t = params.preprocess.threshold;

    let mut g = c.benchmark_group("image_stage_850x500_rgb");
    for &method in Method::ALL {
        let p = ImageParams { method, ..params };
        g.bench_function(format!("frame_to_features/{method}"), |b| {
            b.iter(|| stage::detect(black_box(&view), &p))
        });
    }
    // The default line choice is the path; the paper's topmost rule beside it.
    let topmost = ImageParams {
        line_choice: stage::LineChoice::Topmost,
        ..params
    };
    g.bench_function("frame_to_features/paper+topmost", |b| {
        b.iter(|| stage::detect(black_box(&view), &topmost))
    });
    g.bench_function("binarize", |b| {
        b.iter(|| preprocess::binarize(black_box(&view), t))
    });
    let binary = preprocess::binarize(&view, t);
    g.bench_function("thin", |b| {
        b.iter(|| {
            let mut img = binary.clone();
            thin::thin_in_place(&mut img);
            thin::remove_staircases(&mut img);
            img
        })
    });
    let thinned = thin::zhang_suen(&binary);
    g.bench_function("prune", |b| {
        b.iter(|| prune::topmost_per_column(black_box(&thinned)))
    });
    g.bench_function("line_path", |b| {
        b.iter(|| path::choose_line(black_box(&thinned), &params.path))
    });
    // The same two on a frame of the `harsh` preset: dust, reflections, a faint line (more candidates).
    let harsh = harsh_thinned(t);
    g.bench_function("prune/harsh", |b| {
        b.iter(|| prune::topmost_per_column(black_box(&harsh)))
    });
    g.bench_function("line_path/harsh", |b| {
        b.iter(|| path::choose_line(black_box(&harsh), &params.path))
    });
    let skeleton = prune::topmost_per_column(&thinned);
    g.bench_function("features/paper", |b| {
        b.iter(|| features::paper(black_box(&skeleton), &params.paper))
    });
    g.bench_function("features/paper-adjacent", |b| {
        b.iter(|| {
            features::paper_with(
                black_box(&skeleton),
                &params.paper,
                features::SameClass::Adjacent,
            )
        })
    });
    g.bench_function("remove_small_components", |b| {
        b.iter(|| {
            let mut img = thinned.clone();
            prune::remove_small_components(&mut img, params.min_component_px)
        })
    });
    g.bench_function("features/simplify", |b| {
        b.iter(|| features::simplify(black_box(&skeleton), &params.simplify))
    });
    g.finish();

    // `flowtwin run`'s default detector (subpixel) on the hardest frames: the most loaded frame of
    // `harsh` and of `realistic`. Goal: ≤ 0.35 ms.
    let mut g = c.benchmark_group("image_stage_loaded_850x500_rgb");
    let subpixel = ImageParams {
        method: Method::Subpixel,
        ..params
    };
    for preset in ["harsh", "realistic"] {
        let frame = loaded_frame(preset, t);
        let view = RoiView::full(&frame).expect("view");
        g.bench_function(format!("frame_to_features/subpixel/{preset}"), |b| {
            b.iter(|| stage::detect(black_box(&view), &subpixel))
        });
        // The same detector choosing its line among the thinned skeleton's pixels.
        let on_skeleton = ImageParams {
            line_source: LineSource::Skeleton,
            ..subpixel
        };
        g.bench_function(
            format!("frame_to_features/subpixel-skeleton/{preset}"),
            |b| b.iter(|| stage::detect(black_box(&view), &on_skeleton)),
        );
    }
    // A harsh scene of the family under bright ambient light (ambient 45–50 with a gradient: its
    // threshold is raised far above 60), its most loaded frame at that frame's own threshold.
    let bright = bright_loaded_frame();
    let view = RoiView::full(&bright).expect("view");
    g.bench_function("frame_to_features/subpixel/harsh-low-60002", |b| {
        b.iter(|| stage::detect(black_box(&view), &subpixel))
    });
    g.bench_function("frame_threshold/harsh-low-60002", |b| {
        b.iter(|| subpixel.preprocess.frame_threshold(black_box(&view)))
    });
    g.finish();

    // The reference stages (OpenCV-equivalent, per pixel) for comparison.
    let mut r = c.benchmark_group("reference_850x500_rgb");
    r.sample_size(20);
    r.bench_function("grayscale_median_threshold", |b| {
        b.iter(|| {
            preprocess::threshold(
                &preprocess::median3x3(&preprocess::grayscale(black_box(&view))),
                t,
            )
        })
    });
    r.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
