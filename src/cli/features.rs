//! `flowtwin features`: the paper's Table I on a frame sequence — per method, features and skeleton
//! pixels per frame, refining rate, error area and time per frame (mean ± standard deviation). The
//! figures come from `flowtwin_eval::feature_table`, as `flowtwin eval`'s Table I.

use flowtwin_core::choice::Choice;
use std::path::PathBuf;

use anyhow::Context;

use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::image::stage::Method;
use flowtwin_eval::{MethodRow, feature_table, load_source};
use flowtwin_io::frames;

use super::options::{self, ImageArgs};

#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// The frame-sequence directory (images and frames.csv).
    #[arg(long)]
    pub frames: PathBuf,
    /// Feature detector(s) to compare; repeat the flag or separate by commas (default: all).
    #[arg(long, value_parser = super::values::choice::<Method>(), value_delimiter = ',')]
    pub method: Vec<Method>,
    /// Calibration file (default: DIR/calibration.toml when present); gives the ROI and error areas in mm².
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// ROI as X,Y,WIDTH,HEIGHT in full-frame pixels (default: the calibration's, else the whole frame).
    #[arg(long, value_parser = super::values::roi)]
    pub roi: Option<Roi>,
    /// Process at most this many frames.
    #[arg(long, value_parser = super::values::at_least_one)]
    pub limit: Option<usize>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub image: ImageArgs,
}

pub fn run(args: FeaturesArgs) -> anyhow::Result<()> {
    let list = frames::read_frame_list(&args.frames)?;
    for w in &list.warnings {
        eprintln!("flowtwin features: warning: {w}");
    }
    let calib_path = args.calib.clone().or_else(|| {
        let p = args.frames.join("calibration.toml");
        p.exists().then_some(p)
    });
    let calibration = calib_path.as_deref().map(Calibration::load).transpose()?;
    let methods = if args.method.is_empty() {
        Method::ALL.to_vec()
    } else {
        args.method.clone()
    };
    let params: Vec<_> = methods.iter().map(|&m| args.image.params(m)).collect();

    let roi = args.roi.or(calibration.as_ref().map(|c| c.roi));
    let set = load_source(&list, roi, args.limit, options::workers(None));
    for w in &set.warnings {
        eprintln!("flowtwin features: warning: {}: {w}", args.frames.display());
    }
    anyhow::ensure!(
        !set.is_empty(),
        "{}: no frame could be read",
        args.frames.display()
    );
    let table = feature_table(&set, calibration.as_ref(), &params);
    for w in &table.warnings {
        eprintln!("flowtwin features: warning: {}: {w}", args.frames.display());
    }
    let rows = table.rows;
    let roi = set.origin;

    if args.json {
        let out = serde_json::json!({ "frames_dir": args.frames, "roi": roi, "methods": rows });
        out!(
            "{}",
            serde_json::to_string_pretty(&out).context("serialising the table")?
        );
        return Ok(());
    }
    out!(
        "Table I on {} ({} frames, ROI {roi}):",
        args.frames.display(),
        set.len()
    );
    print_table(&rows)
}

/// Table I as a Markdown table on stdout.
fn print_table(rows: &[MethodRow]) -> anyhow::Result<()> {
    out!(
        "| {:<14} | {:>16} | {:>16} | {:>8} | {:>18} | {:>18} | {:>15} |",
        "method",
        "skeleton px",
        "features",
        "refining",
        "error area (px²)",
        "error area (mm²)",
        "time (ms)"
    );
    out!(
        "|{:-<16}|{:-<18}|{:-<18}|{:-<10}|{:-<20}|{:-<20}|{:-<17}|",
        "",
        "",
        "",
        "",
        "",
        "",
        ""
    );
    for r in rows {
        let mm = r
            .error_area_mm2
            .map(|s| format!("{s:.1}"))
            .unwrap_or_else(|| "n/a".into());
        out!(
            "| {:<14} | {:>16} | {:>16} | {:>7.2}% | {:>18} | {:>18} | {:>15} |",
            r.method.name(),
            format!("{:.1}", r.skeleton_px),
            format!("{:.1}", r.features),
            100.0 * r.refining_rate,
            format!("{:.1}", r.error_area_px2),
            mm,
            format!("{:.3}", r.time_ms),
        );
    }
    Ok(())
}
