//! The per-frame `--metrics` CSV (docs/formats.md), written through an [`OutputFile`]: the old file
//! stays at the path until the run's is whole.

use std::io::{self, BufWriter, Write};
use std::path::Path;

use super::output::{OutputError, OutputFile};

/// The `--metrics` header (docs/formats.md): the measurement columns, then what became of the frame.
pub const METRICS_HEADER: &str = "frame,timestamp_s,z_mm,skeleton_px,features,interpolated,triangles,area_mm2,volume_flow_m3_h,cumulative_volume_m3,image_stage_us,geometry_stage_us,status";

/// What became of a frame: the `status` column of `--metrics`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum FrameStatus {
    /// Measured.
    #[default]
    Ok,
    /// The frame could not be used (unreadable, another size, the ROI outside it, the image stage
    /// failed): its measurement fields are empty, the belt still moves.
    Skipped(&'static str),
    /// No laser line was found: no row.
    NoLine,
    /// Most of the ROI was above the threshold: no row.
    Saturated,
    /// The frame's time or speed was refused (not a number, back in time, repeated, negative): no row.
    Rejected(&'static str),
    /// The belt stood still: no row, no volume.
    Stopped,
}

impl FrameStatus {
    /// Whether the frame's measurement fields are unknown (empty in the CSV, not logged).
    pub fn is_skipped(&self) -> bool {
        matches!(self, FrameStatus::Skipped(_))
    }
}

impl std::fmt::Display for FrameStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FrameStatus::Ok => f.write_str("ok"),
            FrameStatus::Skipped(why) => write!(f, "skipped: {why}"),
            FrameStatus::NoLine => f.write_str("no-line"),
            FrameStatus::Saturated => f.write_str("saturated"),
            FrameStatus::Rejected(why) => write!(f, "rejected: {why}"),
            FrameStatus::Stopped => f.write_str("stopped"),
        }
    }
}

/// One `--metrics` row.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameMetrics {
    pub frame: u64,
    pub timestamp_s: f64,
    pub z_mm: f64,
    pub skeleton_px: usize,
    pub features: usize,
    /// Interpolated points added by this frame.
    pub interpolated: usize,
    /// Triangles added by this frame.
    pub triangles: usize,
    /// Cross-section above the empty-belt profile (0 where none is known).
    pub area_mm2: f64,
    pub volume_flow_m3_h: f64,
    pub cumulative_volume_m3: f64,
    pub image_stage_us: f64,
    pub geometry_stage_us: f64,
    pub status: FrameStatus,
}

/// A number with `.1` digits after the point, in exponent notation beyond 1e12 (a timestamp of
/// 1e300 s from a broken clock is 1e300 in the file, not 301 digits).
struct Fixed(f64, usize);

impl std::fmt::Display for Fixed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.abs() < 1e12 || !self.0.is_finite() {
            write!(f, "{:.*}", self.1, self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// Writes the `--metrics` CSV: the header, then one line per frame.
#[derive(Debug)]
pub struct MetricsWriter<W: Write> {
    w: W,
    header_written: bool,
}

impl MetricsWriter<BufWriter<OutputFile>> {
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        Ok(MetricsWriter::new(BufWriter::new(OutputFile::create(
            path,
        )?)))
    }

    /// Flushes the rows and renames the file into place.
    pub fn finish(self) -> Result<u64, OutputError> {
        let path = self.w.get_ref().path().to_owned();
        let out = self.w.into_inner().map_err(|e| OutputError::Write {
            path,
            source: e.into_error(),
        })?;
        out.commit()
    }
}

impl<W: Write> MetricsWriter<W> {
    pub fn new(w: W) -> Self {
        MetricsWriter {
            w,
            header_written: false,
        }
    }

    pub fn write(&mut self, m: &FrameMetrics) -> io::Result<()> {
        if !self.header_written {
            writeln!(self.w, "{METRICS_HEADER}")?;
            self.header_written = true;
        }
        // A skipped frame measured nothing: its fields are empty; where the belt is and the running
        // total carry on.
        let (f, total) = (m.frame, m.cumulative_volume_m3);
        // A timestamp is written as the input gave it, but never as hundreds of digits.
        let (t, z) = (Fixed(m.timestamp_s, 6), Fixed(m.z_mm, 3));
        if m.status.is_skipped() {
            writeln!(self.w, "{f},{t},{z},,,,,,,{total:.9},,,{}", m.status)
        } else {
            writeln!(
                self.w,
                "{f},{t},{z},{},{},{},{},{:.3},{:.6},{total:.9},{:.1},{:.1},{}",
                m.skeleton_px,
                m.features,
                m.interpolated,
                m.triangles,
                m.area_mm2,
                m.volume_flow_m3_h,
                m.image_stage_us,
                m.geometry_stage_us,
                m.status
            )
        }
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }

    pub fn into_inner(self) -> W {
        self.w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_csv_has_the_documented_header() {
        let mut w = MetricsWriter::new(Vec::new());
        w.write(&FrameMetrics {
            frame: 3,
            timestamp_s: 0.05,
            z_mm: 300.0,
            features: 54,
            ..Default::default()
        })
        .expect("write");
        let text = String::from_utf8(w.into_inner()).expect("utf8");
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(METRICS_HEADER));
        let row: Vec<&str> = lines.next().expect("row").split(',').collect();
        assert_eq!(row.len(), METRICS_HEADER.split(',').count());
        assert_eq!((row[0], row[2], row[4]), ("3", "300.000", "54"));
        assert_eq!(row[12], "ok");
    }

    #[test]
    fn a_skipped_frame_has_empty_fields_and_carries_the_totals_on() {
        let mut w = MetricsWriter::new(Vec::new());
        w.write(&FrameMetrics {
            frame: 7,
            timestamp_s: 0.1,
            z_mm: 120.0,
            cumulative_volume_m3: 0.25,
            status: FrameStatus::Skipped("unreadable"),
            ..Default::default()
        })
        .expect("write");
        let text = String::from_utf8(w.into_inner()).expect("utf8");
        let row: Vec<&str> = text.lines().nth(1).expect("row").split(',').collect();
        assert_eq!(row.len(), METRICS_HEADER.split(',').count());
        assert_eq!(row[..3], ["7", "0.100000", "120.000"]);
        assert_eq!(row[9], "0.250000000");
        assert!(
            row[3..9].iter().chain(&row[10..12]).all(|f| f.is_empty()),
            "{row:?}"
        );
        assert_eq!(row[12], "skipped: unreadable");
    }
}
