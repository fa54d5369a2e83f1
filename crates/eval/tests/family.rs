//! Scenes drawn from the simulator's family (`flowtwin_sim::family`) under bright ambient light:
//! the paper's fixed threshold cannot read them (the background is above it), the background-aware
//! threshold (the default) measures them. The seeds are of the development set (60001–60030), not
//! of the held-out figures in docs/accuracy.md.

use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::preprocess::RoiView;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_core::image::threshold::ThresholdMode;
use flowtwin_eval::{EvalError, EvalOptions, evaluate_scene};
use flowtwin_sim::Simulator;
use flowtwin_sim::family::{FRAMES, Setting, draw};

fn harsh_low() -> Setting {
    Setting::named("harsh-low").expect("a setting")
}

fn params(mode: ThresholdMode) -> ImageParams {
    let mut p = ImageParams::default();
    p.preprocess.mode = mode;
    p
}

#[test]
fn a_background_above_the_fixed_threshold_stops_the_tare_and_the_raised_one_reads_the_scene() {
    // harsh-low 60002: ambient 45–50 with a gradient, the family's 300 frames.
    let scene = draw(harsh_low(), 60002, FRAMES);
    let sim = Simulator::new(&scene, 60002).expect("scene");
    // The background (the 96th percentile of the background samples) is above 60 on a frame in
    // the middle, and the raised threshold lies between it and the laser line's core.
    let frame = sim.frame(60).roi_image;
    let view = RoiView::full(&frame).expect("view");
    let t = params(ThresholdMode::Background)
        .preprocess
        .frame_threshold(&view);
    assert!(t.background > 60 && t.threshold > t.background, "{t:?}");

    let fixed = evaluate_scene(
        &scene,
        60002,
        params(ThresholdMode::Fixed),
        GeometryParams::default(),
        &EvalOptions::default(),
    );
    assert!(matches!(fixed, Err(EvalError::Tare(_))), "{fixed:?}");

    let r = evaluate_scene(
        &scene,
        60002,
        params(ThresholdMode::Background),
        GeometryParams::default(),
        &EvalOptions::default(),
    )
    .expect("measured");
    eprintln!("{}", r.summary());
    assert!(r.rows.n > 5_000, "{}", r.summary());
    assert!(r.row_rmse_mm() < 1.0, "{}", r.summary());
    assert!(r.volume_error_pct().abs() < 1.0, "{}", r.summary());
    // Better than the plain centroid of the same frames where both read the line.
    assert!(r.dense_ratio() < 1.0, "{}", r.summary());
}

#[test]
fn on_a_dark_scene_the_two_modes_measure_the_same() {
    // clean-low 60003: the background stays far below 60, so the raised threshold is 60 on every
    // frame and every figure is the same to the bit.
    let scene = draw(Setting::named("clean-low").expect("a setting"), 60003, 80);
    let run = |mode| {
        evaluate_scene(
            &scene,
            60003,
            params(mode),
            GeometryParams::default(),
            &EvalOptions::default(),
        )
        .expect("measured")
    };
    let (a, b) = (run(ThresholdMode::Fixed), run(ThresholdMode::Background));
    assert_eq!(a.rows, b.rows);
    assert_eq!(a.dense_rows, b.dense_rows);
    assert_eq!(a.volume, b.volume);
}
