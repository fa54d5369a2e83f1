//! The report as a Rerun recording (`report.rrd`, application `flowtwin`): the Markdown report, the
//! aspect-ratio histograms as bar charts, and per scene (timeline `scene`) the figures of every table as
//! scalars, beside the paper's published values.
//!
//! Entities (a reconstruction `method@geometry` is the path `<geometry>/<method>`): `eval/report`
//! (TextDocument), `eval/<condition>/aspect_ratio/<geometry>/<method>` (BarChart of the share of triangles
//! per bin, bars as wide as the bins), `eval/<condition>/<geometry>/<method>/<figure>` and
//! `eval/<condition>/table1/<method>/<figure>` (Scalars), `eval/log` (TextLog, one line per scene).

use flowtwin_core::choice::Choice;
use std::path::Path;
use std::time::Duration;

use rerun::archetypes::{BarChart, Scalars, TextDocument, TextLog};
use rerun::{EntityPath, EntityPathPart, RecordingStream, RecordingStreamBuilder};

use super::features::MethodRow;
use super::plots::shares_pct;
use super::report::{ConditionResult, ReconstructionResult, Report, SceneResult};
use flowtwin_core::geometry::quality::HISTOGRAM_EDGES;
use flowtwin_io::output::OutputFile;
use flowtwin_viz::paths::APPLICATION_ID;

/// The scene timeline (scene `i` of a condition).
pub const TIMELINE_SCENE: &str = "scene";

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: cannot create the recording: {reason}")]
    Create { path: String, reason: String },
    #[error("{path}: cannot log {entity}: {reason}")]
    Log {
        path: String,
        entity: String,
        reason: String,
    },
    #[error("{path}: cannot finish the recording: {reason}")]
    Finish { path: String, reason: String },
}

fn entity(parts: &[&str]) -> EntityPath {
    EntityPath::new(parts.iter().map(|p| EntityPathPart::new(*p)).collect())
}

struct Log<'a> {
    rec: RecordingStream,
    path: &'a Path,
}

impl Log<'_> {
    fn put(
        &self,
        parts: &[&str],
        static_: bool,
        arch: &impl rerun::AsComponents,
    ) -> Result<(), RecordError> {
        let e = entity(parts);
        let r = if static_ {
            self.rec.log_static(e.clone(), arch)
        } else {
            self.rec.log(e.clone(), arch)
        };
        r.map_err(|err| RecordError::Log {
            path: self.path.display().to_string(),
            entity: e.to_string(),
            reason: err.to_string(),
        })
    }

    fn scalar(&self, parts: &[&str], v: f64) -> Result<(), RecordError> {
        if v.is_finite() {
            self.put(parts, false, &Scalars::single(v))
        } else {
            Ok(())
        }
    }
}

/// Writes `report` (and its Markdown `markdown`) to the `.rrd` at `path`.
pub fn write_recording(report: &Report, markdown: &str, path: &Path) -> Result<(), RecordError> {
    let where_ = path.display().to_string();
    // Written beside the path, renamed into place when whole.
    let out = OutputFile::create(path).map_err(|e| RecordError::Create {
        path: where_.clone(),
        reason: e.to_string(),
    })?;
    let builder = RecordingStreamBuilder::new(APPLICATION_ID).recording_name("flowtwin eval");
    let (rec, writer) =
        flowtwin_viz::rrd_writer::save(builder, out.temp()).map_err(|e| RecordError::Create {
            path: where_.clone(),
            reason: e.to_string(),
        })?;
    rec.set_log_tick_enabled(false);
    rec.set_log_time_enabled(false);
    let log = Log { rec, path };
    log.put(
        &["eval", "report"],
        true,
        &TextDocument::from_markdown(markdown),
    )?;
    for c in &report.conditions {
        log_histograms(&log, c)?;
        for (i, &seed) in c.seeds.iter().enumerate() {
            log.rec.set_time_sequence(TIMELINE_SCENE, i as i64);
            let mut line = format!("{} seed {seed}:", c.condition.preset);
            for r in &c.reconstructions {
                if let Some(s) = r.scenes.get(i) {
                    line.push_str(&log_scene(&log, c, r, s)?);
                }
            }
            if let Some(rows) = c.table1_per_scene.get(i) {
                log_table1(&log, c.condition.preset, rows)?;
            }
            log.put(&["eval", "log"], false, &TextLog::new(line))?;
        }
    }
    let Log { rec, .. } = log;
    flowtwin_viz::rrd_writer::close(rec, &writer, Duration::MAX).map_err(|e| {
        RecordError::Finish {
            path: where_.clone(),
            reason: e.to_string(),
        }
    })?;
    match out.commit() {
        Ok(bytes) if bytes > 0 => Ok(()),
        Ok(_) => Err(RecordError::Finish {
            path: where_,
            reason: "the file is empty after writing".into(),
        }),
        Err(e) => Err(RecordError::Finish {
            path: where_,
            reason: e.to_string(),
        }),
    }
}

/// Each reconstruction's aspect-ratio histogram as a bar chart, bars as wide as the bins.
fn log_histograms(log: &Log<'_>, c: &ConditionResult) -> Result<(), RecordError> {
    let bins = HISTOGRAM_EDGES.len() - 1;
    let lower: Vec<f64> = HISTOGRAM_EDGES[..bins].to_vec();
    let widths: Vec<f32> = (0..bins)
        .map(|k| {
            let w = HISTOGRAM_EDGES[k + 1] - HISTOGRAM_EDGES[k];
            if w.is_finite() { w as f32 } else { 2.5 }
        })
        .collect();
    for r in &c.reconstructions {
        let (geometry, method) = (
            r.reconstruction.geometry.name(),
            r.reconstruction.method.name(),
        );
        log.put(
            &["eval", c.condition.preset, "aspect_ratio", geometry, method],
            true,
            &BarChart::new(shares_pct(&r.summary.histogram))
                .with_abscissa(lower.clone())
                .with_widths(widths.clone()),
        )?;
    }
    Ok(())
}

/// One scene's figures of one reconstruction as scalars (with the paper's time beside); gives the
/// scene's part of the log line.
fn log_scene(
    log: &Log<'_>,
    c: &ConditionResult,
    r: &ReconstructionResult,
    s: &SceneResult,
) -> Result<String, RecordError> {
    let (geometry, method) = (
        r.reconstruction.geometry.name(),
        r.reconstruction.method.name(),
    );
    let (b, a) = (&s.bench, &s.accuracy);
    let frames = b.frames.max(1) as f64;
    let p = |fig: &'static str| ["eval", c.condition.preset, geometry, method, fig];
    log.scalar(&p("time_ms"), b.frame_mean_ms.mean)?;
    log.scalar(&p("time_median_ms"), b.frame_ms)?;
    if let Some(pub_row) = r.reconstruction.paper_row(&c.condition) {
        log.scalar(&p("paper_time_ms"), pub_row.time_ms.mean)?;
    }
    log.scalar(&p("features_per_frame"), b.features_per_frame)?;
    log.scalar(&p("interpolated_per_frame"), b.interpolated_per_frame)?;
    log.scalar(&p("triangles_per_frame"), b.triangles as f64 / frames)?;
    log.scalar(&p("below_2_pct"), 100.0 * b.mesh_share_below_2)?;
    log.scalar(&p("above_5_pct"), 100.0 * b.mesh_share_above_5)?;
    log.scalar(&p("row_rmse_mm"), a.row_rmse_mm())?;
    log.scalar(&p("between_rmse_mm"), a.between_rmse_mm())?;
    log.scalar(&p("floor_rmse_mm"), a.floor_rmse_mm())?;
    log.scalar(&p("volume_error_pct"), a.volume_error_pct())?;
    Ok(format!(
        " {} {:.3} ms, rows {:.2} mm, volume {:+.2}%;",
        r.reconstruction.name,
        b.frame_mean_ms.mean,
        a.row_rmse_mm(),
        a.volume_error_pct()
    ))
}

/// One scene's Table I rows as scalars, beside the paper's published values.
fn log_table1(log: &Log<'_>, cond: &str, rows: &[MethodRow]) -> Result<(), RecordError> {
    for m in rows {
        let p = |fig: &'static str| ["eval", cond, "table1", m.method.name(), fig];
        log.scalar(&p("features"), m.features.mean)?;
        log.scalar(&p("skeleton_px"), m.skeleton_px.mean)?;
        if let Some(a) = m.error_area_mm2 {
            log.scalar(&p("error_area_mm2"), a.mean)?;
        }
        log.scalar(&p("time_ms"), m.time_ms.mean)?;
        if let Some(pub_row) = super::paper::table1(m.method.name()) {
            log.scalar(&p("paper_features"), pub_row.features.mean)?;
            log.scalar(&p("paper_error_area_mm2"), pub_row.error_mm2.mean)?;
        }
    }
    Ok(())
}
