//! Writes a [`Report`]: `report.json` (every figure), the histogram PNGs, `report.md`, `report.rrd`, and on
//! request the README's results block.

use std::path::{Path, PathBuf};

use super::markdown::{self, Pictures};
use super::plots::{self, Series};
#[cfg(feature = "recording")]
use super::record;
use super::report::{ConditionResult, Report};
use flowtwin_io::output::write_atomic;

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
    #[cfg(feature = "recording")]
    #[error(transparent)]
    Record(#[from] record::RecordError),
}

fn io(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// What was written.
#[derive(Debug, Clone, Default)]
pub struct Written {
    pub files: Vec<PathBuf>,
}

/// The reconstructions drawn in the histograms: the paper's two, and Algorithm 1 and the best with the
/// project's geometry (all of them when none of these ran).
const PLOTTED: [&str; 4] = ["paper@paper", "harris@paper", "paper@ours", "subpixel@ours"];

/// The file name of a condition's histogram.
pub fn histogram_file(preset: &str) -> String {
    format!("aspect_ratio_{preset}.png")
}

/// Writes everything into `dir` (created if needed); with `readme`, rewrites its results block.
pub fn write_all(
    report: &Report,
    dir: &Path,
    readme: Option<&Path>,
) -> Result<Written, OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let mut written = Written::default();

    let json_path = dir.join("report.json");
    let json = serde_json::to_string_pretty(report).map_err(|e| io(&json_path, e))?;
    write_atomic(&json_path, (json + "\n").as_bytes()).map_err(|e| io(&json_path, e))?;
    written.files.push(json_path);

    let mut pictures = Pictures::default();
    for c in &report.conditions {
        if let Some(file) = write_histogram(c, dir)? {
            pictures
                .aspect_ratio
                .push((c.condition.preset.to_string(), file.clone()));
            written.files.push(dir.join(file));
        }
    }

    let md = markdown::render(report, 1, &pictures);
    let md_path = dir.join("report.md");
    write_atomic(&md_path, md.as_bytes()).map_err(|e| io(&md_path, e))?;
    written.files.push(md_path);

    #[cfg(feature = "recording")]
    {
        let rrd = dir.join("report.rrd");
        record::write_recording(report, &md, &rrd)?;
        written.files.push(rrd);
    }

    if let Some(readme) = readme {
        rewrite_results_block(report, dir, &pictures, readme)?;
        written.files.push(readme.to_path_buf());
    }
    Ok(written)
}

/// The series a condition's histogram draws: the plotted reconstructions, or every one when none of
/// them ran.
fn histogram_series(c: &ConditionResult) -> Vec<Series> {
    let series = |all: bool| -> Vec<Series> {
        c.reconstructions
            .iter()
            .filter(|r| all || PLOTTED.contains(&r.reconstruction.name.as_str()))
            .map(|r| Series {
                name: r.reconstruction.name.clone(),
                counts: r.summary.histogram.clone(),
            })
            .collect()
    };
    let plotted = series(false);
    if plotted.is_empty() {
        series(true)
    } else {
        plotted
    }
}

/// Writes a condition's aspect-ratio histogram (Figs. 9/11) beside the paper's published shares;
/// gives its file name, or `None` when nothing was reconstructed.
fn write_histogram(c: &ConditionResult, dir: &Path) -> Result<Option<String>, OutputError> {
    let series = histogram_series(c);
    if series.is_empty() {
        return Ok(None);
    }
    let cond = &c.condition;
    let file = histogram_file(cond.preset);
    let published: Vec<String> = cond
        .paper_rows()
        .iter()
        .map(|p| {
            format!(
                "{} {:.0}% below 2, {:.0}% above 5",
                if p.method == "paper" {
                    "Algorithm 1"
                } else {
                    "Harris"
                },
                100.0 * p.below_2,
                100.0 * p.above_5
            )
        })
        .collect();
    let ours: Vec<String> = c
        .reconstructions
        .iter()
        .filter(|r| series.iter().any(|s| s.name == r.reconstruction.name))
        .map(|r| {
            format!(
                "{} {:.0}%/{:.0}%",
                r.reconstruction.name,
                100.0 * r.summary.below_2,
                100.0 * r.summary.above_5
            )
        })
        .collect();
    plots::aspect_ratio_png(
        &dir.join(&file),
        &format!(
            "Fig. {}: triangle aspect ratios at {} m/s ({}, {} scene{})",
            cond.figure,
            cond.speed_m_s,
            cond.preset,
            c.seeds.len(),
            if c.seeds.len() == 1 { "" } else { "s" }
        ),
        &[
            format!("ours, below 2 / above 5: {}", ours.join(", ")),
            format!(
                "published (the paper's Fig. {}): {}",
                cond.figure,
                published.join("; ")
            ),
        ],
        &series,
    )?;
    Ok(Some(file))
}

/// Rewrites the results block between the markers of `readme`, its pictures relative to it.
fn rewrite_results_block(
    report: &Report,
    dir: &Path,
    pictures: &Pictures,
    readme: &Path,
) -> Result<(), OutputError> {
    let text = std::fs::read_to_string(readme).map_err(|e| io(readme, e))?;
    let base = readme.parent().unwrap_or(Path::new(""));
    let readme_pictures = Pictures {
        aspect_ratio: match relative(dir, base) {
            Some(r) => pictures
                .aspect_ratio
                .iter()
                .map(|(p, f)| (p.clone(), r.join(f).display().to_string()))
                .collect(),
            None => Vec::new(),
        },
    };
    let block = markdown::render(report, 3, &readme_pictures);
    let new = markdown::rewrite_readme(&text, &block).map_err(|e| io(readme, e))?;
    write_atomic(readme, new.as_bytes()).map_err(|e| io(readme, e))?;
    Ok(())
}

/// `dir` relative to `base` (both made absolute first), climbing out of `base` with `..` where
/// needed: `results/eval` seen from `docs/` is `../results/eval`.
fn relative(dir: &Path, base: &Path) -> Option<PathBuf> {
    let abs = |p: &Path| {
        if p.as_os_str().is_empty() {
            std::env::current_dir().ok()
        } else {
            std::fs::canonicalize(p).ok()
        }
    };
    let (d, b) = (abs(dir)?, abs(base)?);
    let common = d
        .components()
        .zip(b.components())
        .take_while(|(x, y)| x == y)
        .count();
    let mut rel = PathBuf::new();
    for _ in b.components().skip(common) {
        rel.push("..");
    }
    for c in d.components().skip(common) {
        rel.push(c);
    }
    Some(rel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_out_where_needed() {
        let root = tempfile::tempdir().expect("tempdir");
        let (docs, results) = (root.path().join("docs"), root.path().join("results/eval"));
        std::fs::create_dir_all(&docs).expect("docs");
        std::fs::create_dir_all(&results).expect("results");
        assert_eq!(
            relative(&results, &docs),
            Some(PathBuf::from("../results/eval"))
        );
        assert_eq!(
            relative(&results, root.path()),
            Some(PathBuf::from("results/eval"))
        );
        assert_eq!(relative(&results, &results), Some(PathBuf::new()));
    }
}
