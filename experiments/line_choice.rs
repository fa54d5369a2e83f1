//! Where each line choice goes wrong, column by column, against the simulator's true line in the image.
//!
//! `cargo run --release --features experiments --example line_choice -- [PRESET] [SEED...]` (default `harsh 2026`): for every frame
//! the true surface's visible samples are projected into the ROI; a chosen column is *right* within 3 rows
//! of the true line there, *wrong* (above or below) further, *spurious* where the camera sees no line;
//! a true column with nothing chosen is *missed*. Same environment variables as `accuracy` for the path's
//! costs (`PATH_*`) and the continuity test (`MAX_PIECE`, `MAX_SUNK`).

mod support;

use flowtwin_core::image::preprocess::RoiView;
use flowtwin_core::image::stage::{self, ImageParams, LineChoice};
use flowtwin_sim::tare::TARE_SEED_OFFSET;
use flowtwin_sim::{SceneConfig, Simulator};
use support::env_f64;

#[derive(Default, Debug)]
struct Tally {
    right: usize,
    above: usize,
    below: usize,
    spurious: usize,
    missed: usize,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().cloned().unwrap_or_else(|| "harsh".into());
    let seeds: Vec<u64> = if args.len() > 1 {
        args[1..].iter().filter_map(|s| s.parse().ok()).collect()
    } else {
        vec![2026]
    };
    let mut choices = Vec::new();
    for choice in [LineChoice::Topmost, LineChoice::Path] {
        let mut p = ImageParams {
            line_choice: choice,
            ..Default::default()
        };
        support::path_params_from_env(&mut p.path);
        if choice == LineChoice::Path {
            if let Some(v) = env_f64("MAX_PIECE") {
                p.continuity.max_piece_px = v as usize;
            }
            if let Some(v) = env_f64("MAX_SUNK") {
                p.continuity.max_sunk_piece_px = v as usize;
            }
        }
        choices.push((choice, p));
    }
    for seed in seeds {
        // EMPTY=1: the empty belt under the preset's conditions, as the accuracy example tares on it.
        let sim = if std::env::var("EMPTY").is_ok_and(|v| v == "1") {
            SceneConfig::preset(&preset)
                .and_then(|scene| scene.emptied())
                .and_then(|empty| Simulator::new(&empty, seed + TARE_SEED_OFFSET))
        } else {
            Simulator::from_preset(&preset, seed)
        };
        let sim = match sim {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{preset}: {e}");
                std::process::exit(2);
            }
        };
        let roi = sim.calibration().roi;
        let (w, _) = (roi.width as usize, roi.height as usize);
        let mut tallies: Vec<Tally> = choices.iter().map(|_| Tally::default()).collect();
        let mut worst: Vec<(usize, usize, usize)> = Vec::new(); // (frame, wrong topmost, wrong path)
        for k in 0..sim.frame_count() {
            let frame = sim.frame(k);
            let Ok(view) = RoiView::full(&frame.roi_image) else {
                continue;
            };
            // The true line's rows per ROI column (min and max over the visible samples there).
            let truth = sim.truth_profile(k);
            let mut span: Vec<Option<(f64, f64)>> = vec![None; w];
            for i in 0..truth.len() {
                if !truth.visible[i] {
                    continue;
                }
                let Some((u, v)) = sim.project_plane(truth.x_mm(i), truth.y_mm[i]) else {
                    continue;
                };
                let (u, v) = (u - f64::from(roi.x), v - f64::from(roi.y));
                let col = u.round();
                if col < 0.0 || col >= w as f64 {
                    continue;
                }
                let s = &mut span[col as usize];
                *s = Some(s.map_or((v, v), |(a, b)| (a.min(v), b.max(v))));
            }
            let mut wrong = [0usize; 2];
            for (j, (_, p)) in choices.iter().enumerate() {
                let out = stage::detect(&view, p);
                let t = &mut tallies[j];
                for (u, s) in span.iter().enumerate() {
                    match (s, out.skeleton.row(u)) {
                        (Some(_), None) => t.missed += 1,
                        (None, Some(_)) => t.spurious += 1,
                        (Some((a, b)), Some(r)) => {
                            let r = f64::from(r);
                            if r < a - 3.0 {
                                t.above += 1;
                                wrong[j] += 1;
                            } else if r > b + 3.0 {
                                t.below += 1;
                                wrong[j] += 1;
                            } else {
                                t.right += 1;
                            }
                        }
                        (None, None) => {}
                    }
                }
            }
            worst.push((k, wrong[0], wrong[1]));
        }
        for ((choice, _), t) in choices.iter().zip(&tallies) {
            println!("{preset} seed {seed} {choice:?}: {t:?}");
        }
        worst.sort_by_key(|w| std::cmp::Reverse(w.2.max(w.1)));
        println!(
            "frames with the most wrong columns (frame, topmost, path): {:?}",
            &worst[..worst.len().min(12)]
        );
    }
}
