//! `flowtwin calibrate`: the pixel → laser-plane homography from point correspondences (normalised DLT).

use std::path::PathBuf;

use anyhow::Context;
use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::calibration::{
    Calibration, Correspondence, Readout, read_correspondences,
};
use flowtwin_io::output::{OutputKind, PlannedOutput, check_outputs, write_atomic};

use super::values;

/// A fit whose points lie further than this from it on average (mm) is refused: a mistyped point or
/// swapped columns, not a calibration (a good fit of a line-laser rig is well under a millimetre).
const MAX_RMS_MM: f64 = 5.0;

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// CSV of correspondences `u,v,x_mm,y_mm` (full-frame pixels ↔ laser-plane millimetres), ≥ 4 rows.
    #[arg(long, value_name = "FILE.csv")]
    pub points: PathBuf,
    /// Where to write `calibration.toml`.
    #[arg(long, value_name = "FILE.toml")]
    pub out: PathBuf,
    /// The region of interest `X,Y,W,H` in full-frame pixels (default: the paper's 850 × 500 at 215,150).
    #[arg(long, value_parser = values::roi)]
    pub roi: Option<Roi>,
    /// The largest reprojection RMS (mm) accepted; a worse fit is refused.
    #[arg(long, value_name = "MM", default_value_t = MAX_RMS_MM, value_parser = values::positive_mm)]
    pub max_rms: f64,
    /// A rolling-shutter camera: seconds between the exposure starts of two successive sensor rows
    /// (its data sheet's line time). The surface then places each point where its row saw the belt.
    #[arg(long, value_name = "SECONDS", value_parser = values::positive)]
    pub line_time: Option<f64>,
    /// With --line-time: the full-frame row whose exposure the frames' timestamps mark (default: the
    /// ROI's middle row).
    #[arg(long, value_name = "ROW", requires = "line_time", value_parser = values::non_negative)]
    pub timestamp_row: Option<f64>,
}

/// The fit's RMS error in image pixels: the plane points mapped back into the image against the
/// measured pixels.
fn rms_px(cal: &Calibration, points: &[Correspondence]) -> f64 {
    let sq: Vec<f64> = points
        .iter()
        .filter_map(|c| {
            let (u, v) = cal.plane_to_pixel(c.plane.0, c.plane.1)?;
            Some((u - c.pixel.0).powi(2) + (v - c.pixel.1).powi(2))
        })
        .collect();
    if sq.is_empty() {
        return f64::NAN;
    }
    (sq.iter().sum::<f64>() / sq.len() as f64).sqrt()
}

pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    check_outputs(
        &[PlannedOutput::new("--out", &args.out, OutputKind::Toml)],
        &[&args.points],
        None,
    )?;
    let points = read_correspondences(&args.points)?;
    let (cal, fit) = Calibration::fit(&points, args.roi.unwrap_or(Roi::PAPER), None)
        .with_context(|| format!("{}", args.points.display()))?;
    let readout = args.line_time.map(|line_time_s| Readout {
        line_time_s,
        timestamp_row: args.timestamp_row,
    });
    let cal = cal.with_readout(readout)?;
    let px = rms_px(&cal, &points);
    anyhow::ensure!(
        fit.rms_mm <= args.max_rms,
        "{}: the fit is {:.1} mm RMS ({px:.1} px; largest {:.1} mm) off its own points, more than \
         --max-rms {} mm: a point is mistyped or two columns are swapped; {} not written",
        args.points.display(),
        fit.rms_mm,
        fit.max_mm,
        args.max_rms,
        args.out.display()
    );
    write_atomic(&args.out, cal.to_toml().as_bytes())?;
    out!(
        "{}: {} points, reprojection RMS {:.3} mm / {px:.3} px (max {:.3} mm) -> {}",
        args.points.display(),
        points.len(),
        fit.rms_mm,
        fit.max_mm,
        args.out.display()
    );
    Ok(())
}
