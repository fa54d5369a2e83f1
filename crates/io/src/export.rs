//! The per-frame `--metrics` CSV (docs/formats.md), written through an [`OutputFile`]: the old file
//! stays at the path until the run's is whole.

use std::io::{self, BufWriter, Write};
use std::path::Path;

use flowtwin_core::table::{self, Fixed};
use serde::Serialize;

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

/// One `--metrics` line as written: a skipped frame's measurement fields empty.
#[derive(Serialize)]
struct MetricsRow<'a> {
    frame: u64,
    timestamp_s: Fixed,
    z_mm: Fixed,
    skeleton_px: Option<usize>,
    features: Option<usize>,
    interpolated: Option<usize>,
    triangles: Option<usize>,
    area_mm2: Option<Decimals<3>>,
    volume_flow_m3_h: Option<Decimals<6>>,
    cumulative_volume_m3: Decimals<9>,
    image_stage_us: Option<Decimals<1>>,
    geometry_stage_us: Option<Decimals<1>>,
    status: &'a FrameStatus,
}

impl<'a> MetricsRow<'a> {
    fn of(m: &'a FrameMetrics) -> Self {
        // A skipped frame measured nothing; where the belt is and the running total carry on. A
        // timestamp is written as the input gave it, but never as hundreds of digits.
        let measured = !m.status.is_skipped();
        MetricsRow {
            frame: m.frame,
            timestamp_s: Fixed(m.timestamp_s, 6),
            z_mm: Fixed(m.z_mm, 3),
            skeleton_px: measured.then_some(m.skeleton_px),
            features: measured.then_some(m.features),
            interpolated: measured.then_some(m.interpolated),
            triangles: measured.then_some(m.triangles),
            area_mm2: measured.then_some(Decimals(m.area_mm2)),
            volume_flow_m3_h: measured.then_some(Decimals(m.volume_flow_m3_h)),
            cumulative_volume_m3: Decimals(m.cumulative_volume_m3),
            image_stage_us: measured.then_some(Decimals(m.image_stage_us)),
            geometry_stage_us: measured.then_some(Decimals(m.geometry_stage_us)),
            status: &m.status,
        }
    }
}

impl Serialize for FrameStatus {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// A number with `N` decimals as a CSV field.
#[derive(Debug, Clone, Copy)]
struct Decimals<const N: usize>(f64);

impl<const N: usize> Serialize for Decimals<N> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        table::decimals::<N, S>(&self.0, s)
    }
}

/// Writes the `--metrics` CSV: the header (with the first row), then one line per frame.
#[derive(Debug)]
pub struct MetricsWriter<W: Write> {
    w: csv::Writer<W>,
}

impl MetricsWriter<BufWriter<OutputFile>> {
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        Ok(MetricsWriter::new(BufWriter::new(OutputFile::create(
            path,
        )?)))
    }

    /// Flushes the rows and renames the file into place.
    pub fn finish(self) -> Result<u64, OutputError> {
        commit(self.w)
    }
}

impl<W: Write> MetricsWriter<W> {
    pub fn new(w: W) -> Self {
        MetricsWriter {
            w: table::writer(w, true),
        }
    }

    pub fn write(&mut self, m: &FrameMetrics) -> io::Result<()> {
        self.w.serialize(MetricsRow::of(m)).map_err(table::into_io)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }

    /// The inner writer, the rows flushed to it.
    pub fn into_inner(self) -> io::Result<W> {
        self.w.into_inner().map_err(|e| e.into_error())
    }
}

/// The `--features` header (docs/formats.md).
const FEATURES_HEADER: &str = "frame,u,v,x_mm,y_mm";

/// One `--features` row: a feature point, in full-frame pixels and on the laser plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FeatureRow {
    pub frame: u64,
    #[serde(serialize_with = "table::decimals::<3, _>")]
    pub u: f64,
    #[serde(serialize_with = "table::decimals::<3, _>")]
    pub v: f64,
    #[serde(serialize_with = "table::decimals::<3, _>")]
    pub x_mm: f64,
    #[serde(serialize_with = "table::decimals::<3, _>")]
    pub y_mm: f64,
}

/// Writes the `--features` CSV: the header at once (a run without a feature point still names its
/// columns), then one line per point.
#[derive(Debug)]
pub struct FeaturesWriter {
    w: csv::Writer<BufWriter<OutputFile>>,
}

impl FeaturesWriter {
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        let mut w = table::writer(BufWriter::new(OutputFile::create(path)?), false);
        w.write_record(FEATURES_HEADER.split(','))
            .map_err(|e| write_error(&w, table::into_io(e)))?;
        Ok(FeaturesWriter { w })
    }

    pub fn write(&mut self, row: &FeatureRow) -> Result<(), OutputError> {
        let w = &mut self.w;
        w.serialize(row)
            .map_err(|e| write_error(w, table::into_io(e)))
    }

    /// Flushes the rows and renames the file into place.
    pub fn finish(self) -> Result<u64, OutputError> {
        commit(self.w)
    }
}

fn write_error(w: &csv::Writer<BufWriter<OutputFile>>, source: io::Error) -> OutputError {
    OutputError::Write {
        path: w.get_ref().get_ref().path().to_owned(),
        source,
    }
}

/// Flushes a CSV file's rows and renames it into place.
fn commit(w: csv::Writer<BufWriter<OutputFile>>) -> Result<u64, OutputError> {
    let path = w.get_ref().get_ref().path().to_owned();
    let out = w
        .into_inner()
        .map_err(|e| e.into_error())
        .and_then(|b| b.into_inner().map_err(|e| e.into_error()))
        .map_err(|source| OutputError::Write { path, source })?;
    out.commit()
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
        let text = String::from_utf8(w.into_inner().expect("flushed")).expect("utf8");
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
        let text = String::from_utf8(w.into_inner().expect("flushed")).expect("utf8");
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

    #[test]
    fn features_csv_names_its_columns_even_without_a_point() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (empty, two) = (dir.path().join("none.csv"), dir.path().join("two.csv"));
        FeaturesWriter::create(&empty)
            .and_then(FeaturesWriter::finish)
            .expect("writes");
        assert_eq!(
            std::fs::read_to_string(&empty).expect("written"),
            format!("{FEATURES_HEADER}\n")
        );
        let mut w = FeaturesWriter::create(&two).expect("creates");
        for (frame, x_mm) in [(0, -399.8884), (4, f64::NAN)] {
            let row = FeatureRow {
                frame,
                u: 301.0,
                v: 612.6764,
                x_mm,
                y_mm: -0.0234,
            };
            w.write(&row).expect("writes");
        }
        w.finish().expect("finishes");
        assert_eq!(
            std::fs::read_to_string(&two).expect("written"),
            format!(
                "{FEATURES_HEADER}\n0,301.000,612.676,-399.888,-0.023\n4,301.000,612.676,NaN,-0.023\n"
            )
        );
    }
}
