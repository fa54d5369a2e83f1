//! `flowtwin calibrate`: the pixel → laser-plane homography from point correspondences (normalised DLT).

use std::path::PathBuf;

use anyhow::Context;
use flowtwin::geometry::calibration::{Calibration, read_correspondences};
use flowtwin::image::Roi;

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// CSV of correspondences `u,v,x_mm,y_mm` (full-frame pixels ↔ laser-plane millimetres), ≥ 4 rows.
    #[arg(long)]
    pub points: PathBuf,
    /// Where to write `calibration.toml`.
    #[arg(long)]
    pub out: PathBuf,
    /// The region of interest `X,Y,W,H` in full-frame pixels (default: the paper's 850 × 500 at 215,150).
    #[arg(long, value_parser = parse_roi)]
    pub roi: Option<Roi>,
}

fn parse_roi(text: &str) -> Result<Roi, String> {
    let v: Vec<u32> = text
        .split(',')
        .map(|f| f.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{text}`: {e} (expected X,Y,W,H)"))?;
    match v[..] {
        [x, y, width, height] if width > 0 && height > 0 => Ok(Roi {
            x,
            y,
            width,
            height,
        }),
        _ => Err(format!("`{text}`: expected X,Y,W,H with W, H > 0")),
    }
}

pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    let points = read_correspondences(&args.points)?;
    let (cal, fit) = Calibration::fit(&points, args.roi.unwrap_or(Roi::PAPER), None)
        .with_context(|| format!("{}", args.points.display()))?;
    cal.save(&args.out)?;
    println!(
        "{}: {} points, reprojection RMS {:.3} mm (max {:.3} mm) -> {}",
        args.points.display(),
        points.len(),
        fit.rms_mm,
        fit.max_mm,
        args.out.display()
    );
    Ok(())
}
