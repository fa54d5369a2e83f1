//! The simulator against its own ground truth: calibration, stripe position, volume, determinism.

use flowtwin_core::frame::{Frame, Roi};
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_sim::{
    BedConfig, HeapConfig, ImageFormat, ScatterConfig, SceneConfig, SimError, Simulator,
    preset_names, write_sequence,
};

mod optics;
mod scene;

pub(crate) fn gray(p: &[u8]) -> u8 {
    ((4899 * u32::from(p[0]) + 9617 * u32::from(p[1]) + 1868 * u32::from(p[2]) + 8192) >> 14) as u8
}

pub(crate) fn rgb(frame: &Frame) -> &::image::RgbImage {
    match frame {
        Frame::Rgb(c) => c,
        Frame::Gray(_) => panic!("the simulator renders RGB"),
    }
}

/// A bare scene: flat belt, no material, few frames.
pub(crate) fn bare(frames: usize) -> SceneConfig {
    let mut c = SceneConfig {
        frames,
        ..Default::default()
    };
    c.material.surface_particles = 0.0;
    c
}

pub(crate) fn check_calibration_round_trip(config: &SceneConfig) {
    let sim = Simulator::new(config, 3).expect("builds");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("calibration.toml");
    flowtwin_io::output::write_atomic(&path, sim.calibration().to_toml().as_bytes())
        .expect("saves");
    let cal = Calibration::load(&path).expect("loads");
    assert_eq!(cal.roi, Roi::PAPER);
    let mut checked = 0;
    let mut worst = 0.0f64;
    for xi in -9..=9 {
        for yi in 0..=13 {
            let (x, y) = (xi as f64 * 50.0, -20.0 + yi as f64 * 20.0);
            let (u, v) = sim.project_plane(x, y).expect("in front of the camera");
            let (bx, by) = cal.pixel_to_plane(u, v).expect("finite");
            worst = worst.max((bx - x).hypot(by - y));
            checked += 1;
        }
    }
    assert_eq!(checked, 19 * 14);
    eprintln!("calibration: worst {worst:e} mm");
    assert!(worst < 0.01, "worst round-trip error {worst} mm");
}

/// Intensity-weighted row centroid of each ROI column (background subtracted), where the column
/// holds exactly one lit run.
pub(crate) fn column_centroids(img: &::image::RgbImage, ambient: f64) -> Vec<Option<f64>> {
    (0..img.width())
        .map(|c| {
            let vals: Vec<f64> = (0..img.height())
                .map(|r| (f64::from(gray(&img.get_pixel(c, r).0)) - ambient).max(0.0))
                .collect();
            let lit: Vec<usize> = (0..vals.len()).filter(|&r| vals[r] > 2.0).collect();
            let (&first, &last) = (lit.first()?, lit.last()?);
            if last - first + 1 != lit.len() {
                return None; // two crossings or a gap: not a single stripe
            }
            let lo = first.saturating_sub(1);
            let hi = (last + 1).min(vals.len() - 1);
            let (mut s, mut sw) = (0.0, 0.0);
            for (r, &v) in vals.iter().enumerate().take(hi + 1).skip(lo) {
                s += r as f64 * v;
                sw += v;
            }
            (sw > 0.0).then(|| s / sw)
        })
        .collect()
}

pub(crate) fn check_stripe_on_truth(config: SceneConfig, frames: &[usize]) {
    let config = config.noise_free();
    let ambient = config.image.ambient;
    let sim = Simulator::new(&config, 5).expect("builds");
    let cal = sim.calibration().clone();
    let roi = cal.roi;
    let mut checked = 0;
    let mut worst = 0.0f64;
    for &k in frames {
        let frame = sim.frame(k);
        let cents = column_centroids(rgb(&frame.roi_image), ambient.round());
        let truth = sim.truth_profile(k);
        // The projected true profile, through the written calibration (not the renderer's camera).
        let px: Vec<Option<(f64, f64)>> = (0..truth.len())
            .map(|i| {
                truth.visible[i]
                    .then(|| cal.plane_to_pixel(truth.x_mm(i), truth.y_mm[i]))
                    .flatten()
            })
            .collect();
        for i in 3..truth.len().saturating_sub(4) {
            // Only well inside visible runs, on gentle slopes (|dv/du| < 1).
            if !(i - 3..=i + 4).all(|j| px[j].is_some()) {
                continue;
            }
            let (u0, v0) = px[i].expect("checked");
            let (u1, v1) = px[i + 1].expect("checked");
            if u1 <= u0 || ((v1 - v0) / (u1 - u0)).abs() >= 1.0 {
                continue;
            }
            let slopes_ok = (i - 3..i + 4).all(|j| {
                let (a, b) = (px[j].expect("checked"), px[j + 1].expect("checked"));
                b.0 > a.0 && ((b.1 - a.1) / (b.0 - a.0)).abs() < 1.0
            });
            if !slopes_ok {
                continue;
            }
            let c = u0.ceil();
            if c >= u1 {
                continue;
            }
            let v_true = v0 + (v1 - v0) * (c - u0) / (u1 - u0);
            let col = c as i64 - roi.x as i64;
            if col < 0 || col >= roi.width as i64 {
                continue;
            }
            let Some(v_img) = cents[col as usize] else {
                continue;
            };
            let err = (v_img + roi.y as f64 - v_true).abs();
            worst = worst.max(err);
            checked += 1;
        }
    }
    eprintln!("stripe: {checked} columns, worst {worst:.3} px");
    assert!(
        checked > 300 * frames.len(),
        "only {checked} columns checked"
    );
    assert!(worst < 0.5, "worst stripe-centre error {worst} px");
}

/// A tall heap that has just passed the laser plane, between it and a downstream camera.
pub(crate) fn passed_heap(side: flowtwin_sim::CameraSide) -> (Simulator, usize) {
    let mut cfg = bare(30).noise_free();
    cfg.camera.side = side;
    let (mass, a, h, p) = (2.0, 100.0, 150.0, 1.5);
    let c = mass / 1600.0 * 1e9 * (p + 1.0) / (std::f64::consts::PI * a * h);
    let k = 20; // z = 400 mm
    // Downstream cameras see material that has passed: belt coordinates below z_k.
    cfg.material.heaps = vec![HeapConfig {
        z_mm: 400.0 - c - 10.0,
        mass_kg: mass,
        height_mm: h,
        width_mm: 2.0 * a,
        shape_exponent: p,
        ..Default::default()
    }];
    (Simulator::new(&cfg, 1).expect("builds"), k)
}

/// The soak's scene: `high-speed` (6 m/s, 100 mm between frames) repeating every 28 m for an hour.
pub(crate) fn hour_long(frames: usize) -> SceneConfig {
    let mut cfg = SceneConfig::preset("high-speed").expect("preset");
    cfg.frames = frames;
    cfg.material.repeat_mm = 28_000.0;
    cfg
}

/// The green channel of every pixel of frame `k` of `cfg` (seed 3).
pub(crate) fn green_of(cfg: &SceneConfig, k: usize) -> (Vec<u8>, u32, u32) {
    let sim = Simulator::new(cfg, 3).expect("builds");
    let img = rgb(&sim.frame(k).roi_image).clone();
    let (w, h) = img.dimensions();
    (img.pixels().map(|p| p.0[1]).collect(), w, h)
}
