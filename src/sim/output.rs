//! Writing a simulated scene as a frame sequence (`../shared/CONTRACT.md`): the images,
//! `frames.csv`, `calibration.toml` and the ground truth `truth.json` ([`super::truth`]).

use std::path::{Path, PathBuf};

use super::{SimError, Simulator};
use crate::image::Frame;
use crate::io::frames::{FrameRecord, save_frame, write_frame_list};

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
    sim.calibration()
        .save(&cal_path)
        .map_err(|e| SimError::Output(e.to_string()))?;
    let truth = sim.truth_file(|k| frame_file_name(k, format));
    let json = serde_json::to_string(&truth).map_err(|e| SimError::Output(e.to_string()))?;
    let truth_path = dir.join("truth.json");
    std::fs::write(&truth_path, json).map_err(|source| SimError::Io {
        path: truth_path,
        source,
    })?;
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
