//! `flowtwin calibrate`: the pixel → laser-plane homography from point correspondences (normalised DLT).

use std::path::PathBuf;

use anyhow::Context;
use flowtwin::frame::Roi;
use flowtwin::geometry::calibration::{Calibration, read_correspondences};

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// CSV of correspondences `u,v,x_mm,y_mm` (full-frame pixels ↔ laser-plane millimetres), ≥ 4 rows.
    #[arg(long)]
    pub points: PathBuf,
    /// Where to write `calibration.toml`.
    #[arg(long)]
    pub out: PathBuf,
    /// The region of interest `X,Y,W,H` in full-frame pixels (default: the paper's 850 × 500 at 215,150).
    #[arg(long, value_parser = super::values::roi)]
    pub roi: Option<Roi>,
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
