//! The accuracy figures on simulated scenes: rows, between rows against the floor, volume, mesh quality,
//! with the belt tared first from the simulated empty belt (same camera, same method).
//!
//! `cargo run --release --features experiments --example accuracy -- [PRESET] [METHOD] [SEED...]` (default: both presets, paper and
//! subpixel, seed 101); `FRAMES=N` renders only the first N frames, `EPSILON=PX` sets the
//! simplification tolerance of `simplify`/`subpixel`, `MIN_COMPONENT=PX` the smallest skeleton component kept,
//! `LINE_CHOICE=topmost|path` how the line is chosen in each column (`PATH_*` set the path's costs),
//! `ESTIMATOR=half-max|centroid` the centre across the stripe, `OUTLIER=F` the outlier factor of the
//! centres (0: none), `NOISE_FACTOR=F` how far the simplification's bound follows the centre noise,
//! `LINE_SOURCE=stripe|skeleton` what `subpixel` chooses its line among.
//! `TRUE_BELT=1` measures above the simulator's own belt instead of a tared one. PRESET may be a scene file
//! (`*.toml`).

mod support;

use flowtwin_core::choice::Choice;
use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::{ImageParams, Method};
use flowtwin_eval::{EvalError, EvalOptions, evaluate, evaluate_scene};
use flowtwin_pipeline::PipelineConfig;
use flowtwin_sim::Simulator;
use flowtwin_sim::config::SceneConfig;
use support::env_f64;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let presets: Vec<String> = match args.first() {
        Some(p) if p != "all" => vec![p.clone()],
        _ => vec!["low-speed".into(), "high-speed".into()],
    };
    let methods: Vec<Method> = match args.get(1).map(String::as_str) {
        Some("all") | None => vec![Method::Paper, Method::Subpixel],
        Some(m) => match Method::ALL.iter().find(|x| x.name() == m) {
            Some(&x) => vec![x],
            None => {
                eprintln!("unknown method `{m}`");
                std::process::exit(2);
            }
        },
    };
    let seeds: Vec<u64> = if args.len() > 2 {
        args[2..].iter().filter_map(|s| s.parse().ok()).collect()
    } else {
        vec![101]
    };
    let frames = std::env::var("FRAMES").ok().and_then(|f| f.parse().ok());
    for preset in &presets {
        for &method in &methods {
            for &seed in &seeds {
                let mut image = ImageParams {
                    method,
                    ..Default::default()
                };
                if let Some(m) = std::env::var("MIN_COMPONENT")
                    .ok()
                    .and_then(|e| e.parse().ok())
                {
                    image.min_component_px = m;
                }
                if let Some(m) = env_f64("MAX_PIECE") {
                    image.continuity.max_piece_px = m as usize;
                }
                if let Some(m) = env_f64("MAX_SUNK") {
                    image.continuity.max_sunk_piece_px = m as usize;
                }
                if let Some(m) = env_f64("MAX_OFFSET") {
                    image.continuity.max_offset_px = m as u16;
                }
                if let Some(v) = support::env_choice("LINE_CHOICE") {
                    image.line_choice = v;
                }
                support::path_params_from_env(&mut image.path);
                support::path_params_from_env(&mut image.stripe_path);
                if let Some(v) = support::env_choice("LINE_SOURCE") {
                    image.line_source = v;
                }
                if let Some(v) = support::env_choice("ESTIMATOR") {
                    image.subpixel.estimator = v;
                }
                if let Some(f) = env_f64("OUTLIER") {
                    image.subpixel.outlier_factor = f;
                }
                if let Some(f) = env_f64("NOISE_FACTOR") {
                    image.subpixel.noise_factor = f;
                }
                if let Some(eps) = std::env::var("EPSILON").ok().and_then(|e| e.parse().ok()) {
                    image.simplify.epsilon = eps;
                    image.subpixel.epsilon = eps;
                }
                let t = std::time::Instant::now();
                let loaded = if preset.ends_with(".toml") {
                    std::fs::read_to_string(preset)
                        .map_err(|e| e.to_string())
                        .and_then(|t| SceneConfig::from_toml(&t).map_err(|e| e.to_string()))
                } else {
                    SceneConfig::preset(preset).map_err(|e| e.to_string())
                };
                let mut scene = match loaded {
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("{preset}: {e}");
                        std::process::exit(2);
                    }
                };
                if let Some(n) = frames {
                    scene.frames = n;
                }
                if let Some(s) = env_f64("SURFACE_PARTICLES") {
                    scene.material.surface_particles = s;
                }
                let result = if std::env::var("TRUE_BELT").is_ok() {
                    true_belt(&scene, seed, image)
                } else {
                    evaluate_scene(
                        &scene,
                        seed,
                        image,
                        GeometryParams::default(),
                        &EvalOptions::default(),
                    )
                };
                match result {
                    Ok(r) => println!("{} [{:.1} s]", r.summary(), t.elapsed().as_secs_f64()),
                    Err(e) => eprintln!("{preset} {method} seed {seed}: {e}"),
                }
            }
        }
    }
}

/// The scene measured above the simulator's own belt (1 mm samples) instead of a tared one: what the tare
/// costs.
fn true_belt(
    scene: &SceneConfig,
    seed: u64,
    image: ImageParams,
) -> Result<flowtwin_eval::AccuracyReport, flowtwin_eval::EvalError> {
    let sim = std::sync::Arc::new(Simulator::new(scene, seed)?);
    let he = sim.belt_half_extent_mm();
    let points = (0..=(2.0 * he) as usize)
        .map(|i| {
            let x = -he + i as f64;
            PlanePoint::new(x, sim.belt_y(x))
        })
        .collect();
    let mut config =
        PipelineConfig::new(image, GeometryParams::default(), sim.calibration().clone());
    config.belt = Some(BeltProfile::new(points).map_err(|e| EvalError::Invalid(e.to_string()))?);
    evaluate(&sim, &config, &EvalOptions::default())
}
