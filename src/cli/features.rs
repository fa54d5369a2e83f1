//! `flowtwin features`: the paper's Table I on a frame sequence — per method, features and skeleton
//! pixels per frame, refining rate, error area and time per frame (mean ± standard deviation).

use std::path::PathBuf;

use anyhow::Context;

use flowtwin::geometry::calibration::Calibration;
use flowtwin::image::stage::{self, Method};
use flowtwin::image::{Frame, Roi, measure};
use flowtwin::io::frames;

use super::common::ImageArgs;

#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// The frame-sequence directory (images and frames.csv).
    #[arg(long)]
    pub frames: PathBuf,
    /// Feature detector(s) to compare; repeat the flag or separate by commas (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub method: Vec<Method>,
    /// Calibration file (default: DIR/calibration.toml when present); gives the ROI and error areas in mm².
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// ROI as X,Y,WIDTH,HEIGHT in full-frame pixels (default: the calibration's, else the whole frame).
    #[arg(long, value_parser = parse_roi)]
    pub roi: Option<Roi>,
    /// Process at most this many frames.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub image: ImageArgs,
}

pub fn parse_roi(s: &str) -> Result<Roi, String> {
    let v: Vec<u32> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<u32>()
                .map_err(|_| format!("`{p}` is not a whole number"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, width, height] if width > 0 && height > 0 => Ok(Roi {
            x,
            y,
            width,
            height,
        }),
        [_, _, _, _] => Err("the ROI's width and height must be positive".into()),
        _ => Err(format!("expected X,Y,WIDTH,HEIGHT, got `{s}`")),
    }
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Stat {
    pub mean: f64,
    pub std: f64,
}

impl Stat {
    pub fn of(values: &[f64]) -> Stat {
        let n = values.len() as f64;
        if values.is_empty() {
            return Stat::default();
        }
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Stat {
            mean,
            std: var.sqrt(),
        }
    }
}

impl std::fmt::Display for Stat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = f.precision().unwrap_or(2);
        write!(f, "{:.p$} ± {:.p$}", self.mean, self.std)
    }
}

/// One row of Table I.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MethodRow {
    pub method: Method,
    pub frames: usize,
    pub skeleton_px: Stat,
    pub features: Stat,
    pub refining_rate: f64,
    pub error_area_px2: Stat,
    pub error_area_mm2: Option<Stat>,
    pub time_ms: Stat,
    pub time_median_ms: f64,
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
    let params: Vec<_> = methods
        .iter()
        .map(|&m| args.image.params(m))
        .collect::<anyhow::Result<_>>()?;

    let mut decoded: Vec<(usize, Frame)> = Vec::new();
    for (k, rec) in list
        .records
        .iter()
        .enumerate()
        .take(args.limit.unwrap_or(usize::MAX))
    {
        let path = list.path_of(rec);
        match frames::load_frame(&path) {
            Ok(f) => decoded.push((k, f)),
            Err(e) => eprintln!("flowtwin features: warning: frame {k}: {e}; skipped"),
        }
    }
    anyhow::ensure!(
        !decoded.is_empty(),
        "{}: no frame could be read",
        args.frames.display()
    );
    let (w0, h0) = (decoded[0].1.width(), decoded[0].1.height());
    let roi = args
        .roi
        .or(calibration.as_ref().map(|c| c.roi))
        .unwrap_or(Roi::full(w0, h0));

    let mut rows = Vec::new();
    for p in &params {
        let (mut skel, mut feats, mut area_px, mut area_mm, mut times) =
            (vec![], vec![], vec![], vec![], vec![]);
        for (k, frame) in &decoded {
            let out = match stage::process_frame(frame, roi, p) {
                Ok(out) => out,
                Err(e) => {
                    eprintln!(
                        "flowtwin features: warning: {}: frame {k}: {e}; skipped",
                        args.frames.display()
                    );
                    continue;
                }
            };
            skel.push(out.skeleton.len() as f64);
            feats.push(out.features.len() as f64);
            // The contour line the features stand for: the skeleton, or the sub-pixel centres.
            area_px.push(measure::error_area_px(&out.dense, &out.features));
            if let Some(cal) = &calibration {
                area_mm.push(measure::error_area_mm2(&out.dense, &out.features, roi, cal));
            }
            times.push(out.timings.total_us() / 1000.0);
        }
        let total_skel: f64 = skel.iter().sum();
        let total_feat: f64 = feats.iter().sum();
        let mut sorted = times.clone();
        sorted.sort_by(f64::total_cmp);
        rows.push(MethodRow {
            method: p.method,
            frames: skel.len(),
            skeleton_px: Stat::of(&skel),
            features: Stat::of(&feats),
            refining_rate: if total_skel > 0.0 {
                total_feat / total_skel
            } else {
                0.0
            },
            error_area_px2: Stat::of(&area_px),
            error_area_mm2: calibration.as_ref().map(|_| Stat::of(&area_mm)),
            time_ms: Stat::of(&times),
            time_median_ms: sorted.get(sorted.len() / 2).copied().unwrap_or(0.0),
        });
    }

    if args.json {
        let out = serde_json::json!({ "frames_dir": args.frames, "roi": roi, "methods": rows });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).context("serialising the table")?
        );
        return Ok(());
    }
    println!(
        "Table I on {} ({} frames, ROI {roi}):",
        args.frames.display(),
        decoded.len()
    );
    println!(
        "| {:<8} | {:>16} | {:>16} | {:>8} | {:>18} | {:>18} | {:>15} |",
        "method",
        "skeleton px",
        "features",
        "refining",
        "error area (px²)",
        "error area (mm²)",
        "time (ms)"
    );
    println!(
        "|{:-<10}|{:-<18}|{:-<18}|{:-<10}|{:-<20}|{:-<20}|{:-<17}|",
        "", "", "", "", "", "", ""
    );
    for r in &rows {
        let mm = r
            .error_area_mm2
            .map(|s| format!("{s:.1}"))
            .unwrap_or_else(|| "n/a".into());
        println!(
            "| {:<8} | {:>16} | {:>16} | {:>7.2}% | {:>18} | {:>18} | {:>15} |",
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
