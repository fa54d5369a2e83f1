//! Writing a simulated scene as a frame sequence (docs/formats.md): the images,
//! `frames.csv`, `calibration.toml` and the ground truth `truth.json` ([`super::truth`]).

use std::path::{Path, PathBuf};

use super::{SimError, Simulator};
use flowtwin_core::frame::Frame;
use flowtwin_io::frames::{FrameRecord, save_frame, write_frame_list};
use flowtwin_io::output::write_atomic;

/// The image files' format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImageFormat {
    /// RGB PNG (lossless; the default).
    #[default]
    Png,
    /// 8-bit gray PGM (BT.601 gray, as the image stage computes it).
    Pgm,
}

impl ImageFormat {
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Pgm => "pgm",
        }
    }
}

/// The BT.601 gray value the image stage uses: `(4899 R + 9617 G + 1868 B + 8192) >> 14`.
pub fn gray_bt601(r: u8, g: u8, b: u8) -> u8 {
    ((4899 * u32::from(r) + 9617 * u32::from(g) + 1868 * u32::from(b) + 8192) >> 14) as u8
}

fn to_gray(frame: Frame) -> Frame {
    match frame {
        Frame::Rgb(c) => Frame::Gray(::image::GrayImage::from_fn(
            c.width(),
            c.height(),
            |x, y| {
                let p = c.get_pixel(x, y).0;
                ::image::Luma([gray_bt601(p[0], p[1], p[2])])
            },
        )),
        g => g,
    }
}

/// The name of frame k's image.
pub fn frame_file_name(k: usize, format: ImageFormat) -> String {
    format!("frame_{k:05}.{}", format.extension())
}

/// Writes every frame of `sim` (full camera frames) to `dir` with `frames.csv`, `calibration.toml`,
/// `truth.json` and `scene.toml` (the scene as built). `progress(k)` is called after each frame.
pub fn write_sequence(
    sim: &Simulator,
    dir: &Path,
    format: ImageFormat,
    mut progress: impl FnMut(usize),
) -> Result<(), SimError> {
    std::fs::create_dir_all(dir).map_err(|source| SimError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let mut records = Vec::with_capacity(sim.frame_count());
    for k in 0..sim.frame_count() {
        let name = frame_file_name(k, format);
        let mut frame = sim.full_frame(k)?;
        if format == ImageFormat::Pgm {
            frame = to_gray(frame);
        }
        save_frame(&dir.join(&name), &frame)?;
        records.push(FrameRecord {
            file: PathBuf::from(&name),
            timestamp_s: sim.timestamp_s(k),
            belt_speed_m_s: sim.belt_speed_m_s(k),
        });
        progress(k);
    }
    write_frame_list(dir, &records)?;
    let cal_path = dir.join("calibration.toml");
    write_atomic(&cal_path, sim.calibration().to_toml().as_bytes())
        .map_err(|e| SimError::Output(e.to_string()))?;
    // Streamed: each frame's profile is made, written and dropped.
    let truth = sim.truth_file(|k| frame_file_name(k, format));
    let truth_path = dir.join("truth.json");
    let io_error = |source| SimError::Io {
        path: truth_path.clone(),
        source,
    };
    let mut out = std::io::BufWriter::new(std::fs::File::create(&truth_path).map_err(io_error)?);
    serde_json::to_writer(&mut out, &truth)
        .map_err(|e| SimError::Output(format!("{}: {e}", truth_path.display())))?;
    std::io::Write::flush(&mut out).map_err(io_error)?;
    let scene_path = dir.join("scene.toml");
    let scene = format!(
        "# the scene flowtwin simulate rendered (seed {})\n{}",
        sim.seed(),
        sim.config().to_toml()
    );
    std::fs::write(&scene_path, scene).map_err(|source| SimError::Io {
        path: scene_path,
        source,
    })?;
    Ok(())
}

/// A colour ramp for heights: dark blue (0) → cyan → green → yellow → red (`max_mm` and above).
pub fn height_colour(y: f64, max_mm: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [20.0, 24.0, 80.0],
        [20.0, 160.0, 200.0],
        [60.0, 190.0, 70.0],
        [240.0, 220.0, 40.0],
        [220.0, 40.0, 30.0],
    ];
    let t = (y / max_mm.max(1e-9)).clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let mut out = [0u8; 3];
    for (ch, o) in out.iter_mut().enumerate() {
        *o = (STOPS[i][ch] + (STOPS[i + 1][ch] - STOPS[i][ch]) * f).round() as u8;
    }
    out
}

/// A picture of the ground truth around frame `k`: the height field in plan view (x across,
/// belt coordinate z up, `z_k - behind_mm .. z_k + ahead_mm`, 2 mm per pixel, frame k's line in
/// white) above a plot of frame k's true profile (visible samples white, hidden ones red).
pub fn truth_picture(
    sim: &Simulator,
    k: usize,
    behind_mm: f64,
    ahead_mm: f64,
) -> ::image::RgbImage {
    let he = sim.belt_half_extent_mm();
    let mm_px = 2.0;
    let w = (2.0 * he / mm_px).round() as u32;
    let plan_h = ((behind_mm + ahead_mm) / mm_px).round() as u32;
    let plot_h = 150u32;
    let gap = 6u32;
    let zk = sim.z_mm(k);
    let max_h = sim.max_height_mm().max(50.0);
    let mut img =
        ::image::RgbImage::from_pixel(w, plan_h + gap + plot_h, ::image::Rgb([12, 12, 16]));
    for r in 0..plan_h {
        // Row 0 at the top is the farthest ahead (material still to come).
        let z = zk + ahead_mm - (r as f64 + 0.5) * mm_px;
        for c in 0..w {
            let x = -he + (c as f64 + 0.5) * mm_px;
            let y = sim.height_at(x, z) - sim.belt_y(x);
            // Hill shading from the z slope makes particles readable.
            let dz = sim.height_at(x, z + mm_px) - sim.height_at(x, z - mm_px);
            let shade = (1.0 + 0.08 * dz).clamp(0.6, 1.3);
            let col = height_colour(y, max_h).map(|v| (f64::from(v) * shade).min(255.0) as u8);
            img.put_pixel(c, r, ::image::Rgb(col));
        }
    }
    let line_r = (ahead_mm / mm_px).round() as u32;
    if line_r < plan_h {
        for c in 0..w {
            img.put_pixel(c, line_r, ::image::Rgb([255, 255, 255]));
        }
    }
    let p = sim.truth_profile(k);
    let y0 = plan_h + gap;
    for (i, &y) in p.y_mm.iter().enumerate() {
        let c = ((p.x_mm(i) + he) / mm_px) as u32;
        if c >= w {
            continue;
        }
        let fy = (y / max_h).clamp(0.0, 1.0);
        let r = y0 + plot_h - 5 - (fy * (plot_h - 10) as f64) as u32;
        let col = if p.visible[i] {
            [255, 255, 255]
        } else {
            [255, 60, 60]
        };
        img.put_pixel(c, r, ::image::Rgb(col));
        img.put_pixel(c, r.saturating_sub(1), ::image::Rgb(col));
    }
    img
}
