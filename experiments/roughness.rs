//! How rough a scene's surface is along the belt: the RMS change of the true height over a shift of
//! `dz` mm, on the loaded samples (more than 5 mm above the belt) every third frame. It sets what a
//! rolling shutter costs a reconstruction that keeps each frame's points on its row (docs/method.md).
//!
//! `cargo run --release --features experiments --example roughness -- [PRESET] [SEED]` (default:
//! high-speed, seed 8101).

use flowtwin_sim::Simulator;
use flowtwin_sim::config::SceneConfig;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map_or("high-speed", String::as_str);
    let seed = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(8101);
    let sim = SceneConfig::preset(preset)
        .map_err(|e| e.to_string())
        .and_then(|cfg| Simulator::new(&cfg, seed).map_err(|e| e.to_string()));
    let sim = match sim {
        Ok(sim) => sim,
        Err(e) => {
            eprintln!("{preset}: {e}");
            std::process::exit(2);
        }
    };
    for dz in [0.1, 0.5, 1.0, 2.0, 5.0, 20.0] {
        let (mut sum_sq, mut n) = (0.0, 0usize);
        for k in (0..sim.frame_count()).step_by(3) {
            let here = sim.truth_profile(k);
            let there = sim.profile_at(k, sim.z_mm(k) + dz);
            for i in 0..here.len() {
                if here.y_mm[i] - here.belt_y_mm[i] > 5.0 && here.visible[i] && there.visible[i] {
                    let d = there.y_mm[i] - here.y_mm[i];
                    sum_sq += d * d;
                    n += 1;
                }
            }
        }
        let rms = (sum_sq / n.max(1) as f64).sqrt();
        println!("{preset} seed {seed}: dz {dz} mm: height change {rms:.3} mm RMS (n {n})");
    }
}
