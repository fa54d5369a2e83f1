//! The simulator's optics against its ground truth: the calibration it writes, the stripe where the
//! true profile projects, what the camera cannot see, reflections and dust, and the sensor's
//! exposure, rolling shutter, blooming, glints and shot noise.

use crate::*;

#[test]
fn written_calibration_maps_projected_plane_points_back_within_0_01_mm() {
    check_calibration_round_trip(&bare(1));
}

#[test]
fn written_calibration_round_trips_with_lens_distortion() {
    let mut c = bare(1);
    c.camera.dist = [-0.12, 0.04, 0.0008, -0.0005, 0.0];
    check_calibration_round_trip(&c);
    // And the distortion really moves pixels (the test above would pass without it otherwise).
    let plain = Simulator::new(&bare(1), 3).expect("builds");
    let warped = Simulator::new(&c, 3).expect("builds");
    let (u0, v0) = plain.project_plane(-380.0, 0.0).expect("visible");
    let (u1, v1) = warped.project_plane(-380.0, 0.0).expect("visible");
    assert!((u0 - u1).hypot(v0 - v1) > 2.0);
}

#[test]
fn the_empty_belt_line_and_250_mm_of_material_fall_inside_the_roi() {
    let sim = Simulator::new(&bare(1), 1).expect("builds");
    let roi = sim.calibration().roi;
    let inside = |(u, v): (f64, f64)| {
        u >= roi.x as f64
            && u < (roi.x + roi.width) as f64
            && v >= roi.y as f64
            && v < (roi.y + roi.height) as f64
    };
    for x in [-400.0, 0.0, 400.0] {
        let belt = sim.project_plane(x, 0.0).expect("visible");
        let top = sim.project_plane(x, 250.0).expect("visible");
        assert!(inside(belt) && inside(top), "{x}: {belt:?} {top:?}");
        assert!(top.1 < belt.1 - 150.0, "higher is up in the image");
        assert!(
            belt.1 > (roi.y + roi.height) as f64 - 60.0,
            "belt near the ROI bottom"
        );
    }
}

#[test]
fn rendered_stripe_centres_lie_on_the_projected_true_profile() {
    let cfg = SceneConfig::preset("low-speed").expect("preset");
    // A bed frame, a heap frame and an empty-belt frame.
    check_stripe_on_truth(cfg, &[0, 60, 205]);
}

#[test]
fn stripe_centres_hold_on_a_troughed_belt_with_lens_distortion() {
    let mut cfg = SceneConfig::preset("harsh").expect("preset");
    cfg.camera.dist = [-0.08, 0.02, 0.0, 0.0, 0.0];
    cfg.frames = 80;
    check_stripe_on_truth(cfg, &[10, 70]);
}

#[test]
fn material_between_camera_and_plane_hides_the_line() {
    let (sim, k) = passed_heap(flowtwin_sim::CameraSide::Downstream);
    let truth = sim.truth_profile(k);
    assert!(
        truth.y_mm.iter().all(|&y| y == 0.0),
        "the plane cuts bare belt"
    );
    let hidden: Vec<f64> = (0..truth.len())
        .filter(|&i| !truth.visible[i])
        .map(|i| truth.x_mm(i))
        .collect();
    assert!(hidden.len() > 100, "{} hidden samples", hidden.len());
    assert!(
        hidden.iter().all(|x| x.abs() < 110.0),
        "hidden only behind the heap"
    );
    // The image agrees: dark where hidden, bright where seen.
    let frame = sim.frame(k);
    let img = rgb(&frame.roi_image);
    let roi = sim.calibration().roi;
    let column_max = |x: f64| -> u8 {
        let (u, _) = sim.project_plane(x, 0.0).expect("visible");
        let c = (u.round() as i64 - roi.x as i64) as u32;
        (0..roi.height)
            .map(|r| gray(&img.get_pixel(c, r).0))
            .max()
            .unwrap_or(0)
    };
    assert!(column_max(0.0) < 60, "the line is hidden behind the heap");
    assert!(column_max(300.0) > 150, "the line is seen beside it");
}

#[test]
fn an_upstream_camera_is_not_blocked_by_material_that_has_passed() {
    let (sim, k) = passed_heap(flowtwin_sim::CameraSide::Upstream);
    let truth = sim.truth_profile(k);
    assert!(truth.visible.iter().all(|&v| v));
}

#[test]
fn secondary_reflections_appear_below_the_line_and_dust_anywhere() {
    let mut cfg = bare(3).noise_free();
    cfg.image.reflection_probability = 1.0;
    cfg.image.reflection_offset_px = 25.0;
    cfg.image.reflection_strength = 0.45;
    let sim = Simulator::new(&cfg, 3).expect("builds");
    let img = rgb(&sim.frame(1).roi_image).clone();
    let roi = sim.calibration().roi;
    let (_, v_line) = sim.project_plane(0.0, 0.0).expect("visible");
    let v_line = v_line - roi.y as f64;
    let (mut with_reflection, mut above) = (0, 0);
    for c in 0..roi.width {
        let lit = |dv: std::ops::Range<i64>| {
            dv.into_iter().any(|d| {
                let r = v_line.round() as i64 + d;
                (0..roi.height as i64).contains(&r) && gray(&img.get_pixel(c, r as u32).0) > 60
            })
        };
        if lit(15..36) {
            with_reflection += 1;
        }
        if lit(-60..-8) {
            above += 1;
        }
    }
    assert!(
        with_reflection > 100,
        "{with_reflection} columns with a reflection"
    );
    assert_eq!(
        above, 0,
        "nothing bright above the line of a flat empty belt"
    );
    // Dust: bright blobs away from the line.
    let mut dusty = bare(3).noise_free();
    dusty.image.dust_per_frame = 20.0;
    let sim = Simulator::new(&dusty, 3).expect("builds");
    let img = rgb(&sim.frame(1).roi_image).clone();
    let bright_far = (0..roi.height)
        .filter(|&r| (r as f64 - v_line).abs() > 20.0)
        .flat_map(|r| (0..roi.width).map(move |c| (c, r)))
        .filter(|&(c, r)| gray(&img.get_pixel(c, r).0) > 60)
        .count();
    assert!(bright_far > 10, "{bright_far} dust pixels");
}

#[test]
fn an_exposure_of_a_standing_belt_is_the_instant_image() {
    // Standing still, the belt looks the same at every instant of the exposure and every row's
    // readout: the integrated image is the instant one (to the rounding of one gray level).
    let mut still = SceneConfig::preset("low-speed")
        .expect("preset")
        .noise_free();
    still.frames = 3;
    still.motion.speed_m_s = 0.0;
    let (plain, _, _) = green_of(&still, 1);
    let mut exposed = still.clone();
    exposed.sensor.exposure_s = 0.004;
    exposed.sensor.line_time_s = 0.00001;
    let (integrated, _, _) = green_of(&exposed, 1);
    let worst = plain
        .iter()
        .zip(&integrated)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .expect("pixels");
    assert!(
        worst <= 1,
        "the integrated image differs by {worst} gray levels"
    );
}

#[test]
fn motion_blur_and_a_rolling_shutter_keep_the_stripe_on_the_truth_at_1_2_m_s() {
    // 0.5 ms at 1.2 m/s is 0.6 mm of belt, and the readout across the stripe a little more: the
    // stripe stays within half a pixel of the true profile at the frame's time.
    let mut cfg = SceneConfig::preset("low-speed").expect("preset");
    cfg.sensor.exposure_s = 0.0005;
    cfg.sensor.line_time_s = 0.000002;
    check_stripe_on_truth(cfg, &[0, 60, 205]);
}

#[test]
fn blooming_widens_a_saturated_stripe_and_sunlight_brightens_its_patch() {
    let mut cfg = bare(3).noise_free();
    cfg.laser.peak = 2500.0;
    let saturated = |cfg: &SceneConfig| green_of(cfg, 1).0.iter().filter(|&&g| g == 255).count();
    let clipped = saturated(&cfg);
    cfg.sensor.blooming = 0.6;
    let bloomed = saturated(&cfg);
    // About a row more of every column saturates (4753 → 5432 pixels here, over ≈ 850 columns).
    assert!(
        bloomed > clipped + clipped / 10,
        "saturated pixels: {clipped} clipped, {bloomed} bloomed"
    );

    let dark = bare(3).noise_free();
    let mut sunny = dark.clone();
    sunny.image.sunlight = 80.0;
    let (a, _, _) = green_of(&dark, 1);
    let (b, _, _) = green_of(&sunny, 1);
    let brightest_gain = a
        .iter()
        .zip(&b)
        .map(|(x, y)| i32::from(*y) - i32::from(*x))
        .max();
    assert!(
        brightest_gain.is_some_and(|g| (70..=85).contains(&g)),
        "the sunlit patch adds {brightest_gain:?} at its centre (80 asked)"
    );
}

#[test]
fn glints_and_shot_noise_vary_the_stripe_along_the_line() {
    // A flat, uniform, unsaturated stripe: every column's peak is the same...
    let mut cfg = bare(3).noise_free();
    cfg.laser.peak = 150.0;
    let peaks = |cfg: &SceneConfig| -> Vec<u8> {
        let (g, w, h) = green_of(cfg, 1);
        (0..w as usize)
            .map(|c| {
                (0..h as usize)
                    .map(|r| g[r * w as usize + c])
                    .max()
                    .unwrap_or(0)
            })
            .filter(|&p| p > 60)
            .collect()
    };
    let spread = |p: &[u8]| {
        let m = p.iter().map(|&v| f64::from(v)).sum::<f64>() / p.len() as f64;
        (p.iter().map(|&v| (f64::from(v) - m).powi(2)).sum::<f64>() / p.len() as f64).sqrt()
    };
    let flat = peaks(&cfg);
    assert!(
        spread(&flat) < 1.0,
        "a uniform stripe: peak spread {}",
        spread(&flat)
    );
    // ...shot noise spreads them by about sqrt(shot × signal) gray levels...
    let mut noisy = cfg.clone();
    noisy.sensor.shot_noise = 2.0;
    let s = spread(&peaks(&noisy));
    assert!(
        (8.0..30.0).contains(&s),
        "shot noise: peak spread {s} (sqrt(2 × 160) ≈ 18)"
    );
    // ...and glints make a few pieces of the line several times brighter.
    let mut glinting = cfg.clone();
    glinting.laser.glints_per_frame = 20.0;
    glinting.laser.glint_gain = 6.0;
    let bright = peaks(&glinting).iter().filter(|&&p| p == 255).count();
    assert!(bright >= 10, "{bright} columns of glints");
    assert_eq!(flat.iter().filter(|&&p| p == 255).count(), 0);
}

#[test]
fn the_realistic_presets_render_and_their_sensor_knobs_are_checked() {
    for name in ["realistic", "realistic-slow"] {
        let cfg = SceneConfig::preset(name).expect("preset");
        assert!(cfg.sensor.any(), "{name} turns the sensor on");
        let mut short = cfg.clone();
        short.frames = 2;
        let sim = Simulator::new(&short, 9).expect("builds");
        assert_eq!(sim.frame(1).roi_image.width(), cfg.camera.roi.width);
    }
    let mut bad = bare(3);
    bad.sensor.exposure_s = 0.05; // longer than a 60 fps frame
    let err = Simulator::new(&bad, 1).expect_err("refused").to_string();
    assert!(err.contains("sensor.exposure_s"), "{err}");
    let mut bad = bare(3);
    bad.sensor.line_time_s = 0.0001; // 720 rows take 72 ms
    let err = Simulator::new(&bad, 1).expect_err("refused").to_string();
    assert!(err.contains("sensor.line_time_s"), "{err}");
}
