//! The mesh-quality experiment of the paper's Figs. 9 and 11 on synthetic heaps: the shares of triangles
//! with aspect ratio below 2 and above 5 for the paper's interpolation and the resampled one, at 100 mm
//! (6 m/s) and 20 mm (1.2 m/s) between frames.
//!
//! `cargo run --release --features experiments --example mesh_quality [FRAMES] [SEED] [CLUSTER_SHARE]`

use flowtwin_core::geometry::interpolate::{
    InterpolationMethod, InterpolationParams, Interpolator,
};
use flowtwin_core::geometry::mesh::{SurfaceParams, Triangulator};
use flowtwin_core::geometry::quality::{QualitySpace, mesh_quality};
use flowtwin_core::geometry::reconstruct::{GeometryParams, Reconstructor};
use flowtwin_core::synthetic::SyntheticHeap;

fn main() {
    let mut args = std::env::args().skip(1);
    let frames: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(300);
    let seed: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(7);
    let cluster_share: f64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(0.0);
    let heap_for = |seed| {
        let mut heap = SyntheticHeap::new(seed);
        heap.cluster_share = cluster_share;
        heap
    };
    println!(
        "frames {frames}, seed {seed}; shares of triangles with aspect < 2 / > 5 (3-D surface; plan view)"
    );
    for (label, speed) in [("6 m/s, 100 mm", 6.0), ("1.2 m/s, 20 mm", 1.2)] {
        for (name, method, z_d) in [
            ("paper", InterpolationMethod::Paper, 20.0),
            (
                "paper, no interpolation",
                InterpolationMethod::Paper,
                f64::INFINITY,
            ),
            ("resampled", InterpolationMethod::Resampled, 20.0),
            (
                "resampled, keep measured (default, spade)",
                InterpolationMethod::Resampled,
                20.0,
            ),
            ("paper + zipper", InterpolationMethod::Paper, 20.0),
            ("resampled + zipper", InterpolationMethod::Resampled, 20.0),
            (
                "default: resampled, keep measured, zipper",
                InterpolationMethod::Resampled,
                20.0,
            ),
        ] {
            let keep_measured = name.contains("keep");
            let triangulator = if name.contains("zipper") {
                Triangulator::Zipper
            } else {
                Triangulator::Delaunay
            };
            let params = GeometryParams {
                interpolation: InterpolationParams {
                    method,
                    z_d,
                    keep_measured,
                    ..InterpolationParams::default()
                },
                surface: SurfaceParams {
                    triangulator,
                    ..SurfaceParams::default()
                },
                ..GeometryParams::default()
            };
            let mut rec = Reconstructor::new(params);
            let mut heap = heap_for(seed);
            let mut features = 0;
            let mut interpolated = 0;
            for k in 0..frames {
                let t = k as f64 / 60.0;
                let z = 1000.0 * speed * t;
                let row = heap.row(z);
                let g = rec.push(t, speed, row.points).expect("geometry");
                features += g.features;
                interpolated += g.interpolated;
            }
            // How far the meshed measured rows are from the measured polylines (at the feature points).
            let mut heap = heap_for(seed);
            let mut interp = Interpolator::new(params.interpolation);
            let (mut sum2, mut n, mut worst) = (0.0, 0usize, 0.0f64);
            let mut prev = heap.row(0.0);
            interp.first_row(&prev);
            for k in 1..frames {
                let cur = heap.row(1000.0 * speed * k as f64 / 60.0);
                let strip = interp.strip(&prev, &cur);
                for p in &cur.points {
                    let d = strip.current.y_at(p.x).unwrap_or(0.0) - p.y;
                    sum2 += d * d;
                    n += 1;
                    worst = worst.max(d.abs());
                }
                prev = cur;
            }
            // Between rows, on the smooth heap (no roughness): interpolated vertices against the true surface,
            // and the floor the row spacing sets (the true rows blended linearly in z at the same (x, z)).
            let mut smooth = heap_for(seed);
            smooth.roughness_mm = 0.0;
            let mut rec_smooth = Reconstructor::new(params);
            let (mut e2, mut f2, mut d2, mut m) = (0.0, 0.0, 0.0, 0usize);
            let mut z_prev = 0.0;
            let mut row_prev = flowtwin_core::geometry::cloud::Row::default();
            for k in 0..frames {
                let t = k as f64 / 60.0;
                let z = 1000.0 * speed * t;
                let row = smooth.row(z);
                let g = rec_smooth
                    .push(t, speed, row.points.clone())
                    .expect("geometry");
                for r in &g.interpolated_rows {
                    let w = (r.z_mm - z_prev) / (z - z_prev);
                    for p in &r.points {
                        let truth = SyntheticHeap::height(p.x, r.z_mm);
                        let floor = (1.0 - w) * SyntheticHeap::height(p.x, z_prev)
                            + w * SyntheticHeap::height(p.x, z);
                        // The data's own floor: the measured polylines blended linearly in z.
                        let data = (1.0 - w) * row_prev.y_at(p.x).unwrap_or(0.0)
                            + w * row.y_at(p.x).unwrap_or(0.0);
                        e2 += (p.y - truth).powi(2);
                        f2 += (floor - truth).powi(2);
                        d2 += (data - truth).powi(2);
                        m += 1;
                    }
                }
                z_prev = z;
                row_prev = row;
            }
            let between = if m > 0 {
                format!(
                    "between rows: RMS {:.3} mm vs floor {:.3} mm (true rows), {:.3} mm (measured polylines)",
                    (e2 / m as f64).sqrt(),
                    (f2 / m as f64).sqrt(),
                    (d2 / m as f64).sqrt()
                )
            } else {
                "between rows: -".to_string()
            };
            let s = rec.surface();
            let pos: Vec<[f64; 3]> = s.positions().collect();
            let q3 = mesh_quality(&pos, s.triangles(), QualitySpace::Surface);
            let qp = mesh_quality(&pos, s.triangles(), QualitySpace::Plan);
            println!(
                "{label:>15} | {name:<42} | {:>6} tri | <2: {:5.1}% >5: {:5.1}% median {:4.2} | plan <2: {:5.1}% >5: {:5.1}% | features/frame {:.1}, interpolated/frame {:.1} | measured rows as meshed: RMS {:.2} mm, max {:.1} mm | {between}",
                q3.triangles,
                100.0 * q3.share_below_2,
                100.0 * q3.share_above_5,
                q3.median,
                100.0 * qp.share_below_2,
                100.0 * qp.share_above_5,
                features as f64 / frames as f64,
                interpolated as f64 / frames as f64,
                (sum2 / n.max(1) as f64).sqrt(),
                worst,
            );
        }
    }
}
