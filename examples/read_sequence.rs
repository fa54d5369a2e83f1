//! Read a frame sequence with the library: the directory's `frames.csv` and images as a
//! [`FrameSource`], the pipeline over it, and what each frame measured.
//!
//! ```text
//! flowtwin simulate --out /tmp/seq --preset high-speed --frames 60    # a sequence to read
//! cargo run --release --example read_sequence -- /tmp/seq
//! ```
//! The sequence's `calibration.toml` maps pixels to the laser plane; without an empty-belt profile
//! there are no cross-sections, so the example prints the points and the belt travel.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::{ImageParams, Method};
use flowtwin_io::FrameSource;
use flowtwin_io::frames;
use flowtwin_pipeline::{Flow, PipelineConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .ok_or("usage: read_sequence DIR (a directory with frames.csv and calibration.toml)")?;
    // `frames.csv` → the frames' files, times and belt speeds; bad rows are warnings, not errors.
    let mut list = frames::read_frame_list(&dir)?;
    for w in &list.warnings {
        eprintln!("warning: {w}");
    }
    // The first readable image sets the size every frame must have.
    for w in frames::probe_reference(&mut list, 10) {
        eprintln!("warning: {w}");
    }
    let calibration = Calibration::load(&dir.join("calibration.toml"))?;
    println!(
        "{}: {} frames, ROI {}",
        list.name(),
        list.frame_count().unwrap_or(0),
        calibration.roi
    );

    let image = ImageParams {
        method: Method::Subpixel,
        ..Default::default()
    };
    let mut config = PipelineConfig::new(image, GeometryParams::default(), calibration);
    config.workers = 2;
    let stop = AtomicBool::new(false);
    let (summary, recon) = flowtwin_pipeline::run(&list, &config, &stop, |out| {
        let top = out.profile.iter().map(|p| p.y).fold(f64::NAN, f64::max);
        println!(
            "frame {:3}  t {:.3} s  z {:7.1} mm  {:3} feature points  highest {:6.1} mm  {} interpolated rows  {}",
            out.index,
            out.capture_time_s,
            out.z_mm,
            out.profile.len(),
            top,
            out.interpolated.len(),
            out.metrics.status
        );
        for w in &out.warnings {
            eprintln!("warning: {w}");
        }
        Flow::Continue
    })?;
    println!(
        "{} frames in {:.2} s; the surface holds {} triangles over {:.1} m of belt",
        summary.frames,
        summary.wall_s,
        recon.surface().triangles().len(),
        summary.belt_travel_mm / 1000.0
    );
    Ok(())
}
