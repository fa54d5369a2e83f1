//! The geometry stage per frame at 6 m/s (100 mm between frames, 60 fps): projection of ~50 feature pixels,
//! interpolation (5 rows), Delaunay of the strip and the append to the surface. Goal ≤ 0.15 ms median.
//! After the timings, an hour-long stream (216 000 frames) with only the latest 10 m kept checks that
//! memory stays flat.
//!
//! `cargo bench --bench geometry` (set `FLOWTWIN_NO_STREAM=1` to skip the hour-long stream)

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::cloud::PixelOrigin;
use flowtwin_core::geometry::interpolate::{InterpolationMethod, InterpolationParams};
use flowtwin_core::geometry::mesh::{SurfaceParams, Triangulator};
use flowtwin_core::geometry::reconstruct::{GeometryParams, Reconstructor};
use flowtwin_core::synthetic::SyntheticHeap;
use nalgebra::Matrix3;

const FPS: f64 = 60.0;
const SPEED: f64 = 6.0;

fn calibration() -> Calibration {
    // Roughly the paper's set-up: ~1 mm per pixel, a slight perspective.
    let h = Matrix3::new(0.95, 0.01, -610.0, 0.002, -1.05, 640.0, 1e-6, 2e-5, 1.0);
    Calibration::new(h, Roi::PAPER, None).expect("valid calibration")
}

/// Feature pixels (full frame) of synthetic heap rows at 6 m/s.
fn frames(cal: &Calibration, n: usize) -> Vec<Vec<(f64, f64)>> {
    let mut heap = SyntheticHeap::new(42);
    (0..n)
        .map(|k| {
            heap.row(1000.0 * SPEED * k as f64 / FPS)
                .points
                .iter()
                .filter_map(|p| cal.plane_to_pixel(p.x, p.y))
                .collect()
        })
        .collect()
}

fn params(method: InterpolationMethod, triangulator: Triangulator) -> GeometryParams {
    GeometryParams {
        interpolation: InterpolationParams {
            method,
            ..InterpolationParams::default()
        },
        surface: SurfaceParams {
            keep_mm: Some(10_000.0),
            triangulator,
            ..SurfaceParams::default()
        },
        ..GeometryParams::default()
    }
}

fn bench_geometry(c: &mut Criterion) {
    let cal = calibration();
    let pixels = frames(&cal, 600);
    for (name, method, triangulator) in [
        (
            "geometry_per_frame_6ms/resampled_delaunay",
            InterpolationMethod::Resampled,
            Triangulator::Delaunay,
        ),
        (
            "geometry_per_frame_6ms/resampled_zipper",
            InterpolationMethod::Resampled,
            Triangulator::Zipper,
        ),
        (
            "geometry_per_frame_6ms/paper_delaunay",
            InterpolationMethod::Paper,
            Triangulator::Delaunay,
        ),
    ] {
        let mut rec = Reconstructor::new(params(method, triangulator));
        let mut k = 0usize;
        c.bench_function(name, |b| {
            b.iter(|| {
                let px = &pixels[k % pixels.len()];
                let g = rec
                    .push_pixels(&cal, px, PixelOrigin::FullFrame, k as f64 / FPS, SPEED)
                    .expect("geometry");
                k += 1;
                black_box(g.strip.triangles)
            })
        });
    }
}

fn hour_stream() {
    let cal = calibration();
    let pixels = frames(&cal, 600);
    let defaults = GeometryParams::default();
    let mut rec = Reconstructor::new(params(
        defaults.interpolation.method,
        defaults.surface.triangulator,
    ));
    let frames_per_hour = (3600.0 * FPS) as usize;
    let start = std::time::Instant::now();
    println!("hour-long stream at 6 m/s, keeping the latest 10 m:");
    for k in 0..frames_per_hour {
        rec.push_pixels(
            &cal,
            &pixels[k % pixels.len()],
            PixelOrigin::FullFrame,
            k as f64 / FPS,
            SPEED,
        )
        .expect("geometry");
        if (k + 1) % (frames_per_hour / 6) == 0 {
            let s = rec.surface();
            println!(
                "  {:>3} min: {:>7} vertices, {:>7} triangles, {:>6.2} MB surface",
                (k + 1) / (60 * FPS as usize),
                s.vertex_count(),
                s.triangle_count(),
                s.heap_bytes() as f64 / 1e6
            );
        }
    }
    println!(
        "  {frames_per_hour} frames in {:.1} s ({:.3} ms per frame)",
        start.elapsed().as_secs_f64(),
        start.elapsed().as_secs_f64() * 1e3 / frames_per_hour as f64
    );
}

criterion_group!(benches, bench_geometry);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    if std::env::var_os("FLOWTWIN_NO_STREAM").is_none() {
        hour_stream();
    }
}
