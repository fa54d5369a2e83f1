//! The files `flowtwin run` writes besides the recording: the surface as binary little-endian PLY with
//! per-vertex colours or as OBJ (`--export-mesh`), and the per-frame `--metrics` CSV (docs/formats.md).

use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::geometry::mesh::MeshChunk;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{path}: cannot write: {source}")]
    Write { path: PathBuf, source: io::Error },
    #[error("{path}: unknown mesh format (expected .ply or .obj)")]
    UnknownFormat { path: PathBuf },
}

/// A mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// Binary little-endian PLY: float x, y, z and uchar red, green, blue per vertex.
    Ply,
    /// Wavefront OBJ (`v x y z r g b` with colours in 0–1, 1-based faces).
    Obj,
}

impl MeshFormat {
    /// From the extension of `path` (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "ply" => Some(MeshFormat::Ply),
            "obj" => Some(MeshFormat::Obj),
            _ => None,
        }
    }
}

/// Writes binary little-endian PLY.
pub fn write_ply<W: Write>(mut w: W, mesh: &MeshChunk) -> io::Result<()> {
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment flowtwin surface, mm; x across the belt, y height, z along it\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.indices.len()
    )?;
    let mut buf = Vec::with_capacity(mesh.positions.len() * 15 + mesh.indices.len() * 13);
    for (i, p) in mesh.positions.iter().enumerate() {
        for v in p {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        buf.extend_from_slice(&mesh.colors.get(i).copied().unwrap_or([255, 255, 255]));
    }
    for t in &mesh.indices {
        buf.push(3);
        for &i in t {
            buf.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    w.write_all(&buf)?;
    w.flush()
}

/// Writes OBJ with vertex colours (the common `v x y z r g b` extension).
pub fn write_obj<W: Write>(w: W, mesh: &MeshChunk) -> io::Result<()> {
    let mut w = BufWriter::new(w);
    writeln!(
        w,
        "# flowtwin surface, mm; x across the belt, y height, z along it"
    )?;
    for (i, p) in mesh.positions.iter().enumerate() {
        match mesh.colors.get(i) {
            Some(c) => writeln!(
                w,
                "v {} {} {} {:.4} {:.4} {:.4}",
                p[0],
                p[1],
                p[2],
                f32::from(c[0]) / 255.0,
                f32::from(c[1]) / 255.0,
                f32::from(c[2]) / 255.0
            )?,
            None => writeln!(w, "v {} {} {}", p[0], p[1], p[2])?,
        }
    }
    for t in &mesh.indices {
        writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    w.flush()
}

/// Writes `mesh` to `path` in the format of its extension (`.ply` or `.obj`).
pub fn export_mesh(path: &Path, mesh: &MeshChunk) -> Result<(), ExportError> {
    let format = MeshFormat::from_path(path).ok_or_else(|| ExportError::UnknownFormat {
        path: path.to_owned(),
    })?;
    let err = |source| ExportError::Write {
        path: path.to_owned(),
        source,
    };
    let file = std::fs::File::create(path).map_err(err)?;
    match format {
        MeshFormat::Ply => write_ply(BufWriter::new(file), mesh),
        MeshFormat::Obj => write_obj(file, mesh),
    }
    .map_err(err)
}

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

/// Writes the `--metrics` CSV: the header, then one line per frame.
#[derive(Debug)]
pub struct MetricsWriter<W: Write> {
    w: W,
    header_written: bool,
}

impl MetricsWriter<BufWriter<std::fs::File>> {
    pub fn create(path: &Path) -> Result<Self, ExportError> {
        let file = std::fs::File::create(path).map_err(|source| ExportError::Write {
            path: path.to_owned(),
            source,
        })?;
        Ok(MetricsWriter::new(BufWriter::new(file)))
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
        let (f, t, z, total) = (m.frame, m.timestamp_s, m.z_mm, m.cumulative_volume_m3);
        if m.status.is_skipped() {
            writeln!(self.w, "{f},{t:.6},{z:.3},,,,,,,{total:.9},,,{}", m.status)
        } else {
            writeln!(
                self.w,
                "{f},{t:.6},{z:.3},{},{},{},{},{:.3},{:.6},{total:.9},{:.1},{:.1},{}",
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

    fn quad() -> MeshChunk {
        MeshChunk {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 2.0, 1.0],
                [0.0, 0.0, 1.0],
            ],
            indices: vec![[0, 2, 1], [0, 3, 2]],
            colors: vec![[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12]],
        }
    }

    #[test]
    fn ply_is_binary_little_endian_with_colours() {
        let mut out = Vec::new();
        write_ply(&mut out, &quad()).expect("write");
        let end = b"end_header\n";
        let at = out
            .windows(end.len())
            .position(|w| w == end)
            .expect("header")
            + end.len();
        let header = std::str::from_utf8(&out[..at]).expect("ascii");
        assert!(header.contains("format binary_little_endian 1.0"));
        assert!(header.contains("element vertex 4") && header.contains("element face 2"));
        let body = &out[at..];
        assert_eq!(body.len(), 4 * 15 + 2 * 13);
        // Vertex 2: (1, 2, 1) then colour 7 8 9.
        let v2 = &body[30..45];
        assert_eq!(f32::from_le_bytes(v2[4..8].try_into().expect("4")), 2.0);
        assert_eq!(&v2[12..], &[7, 8, 9]);
        // Face 1: 3, then 0 3 2.
        let f1 = &body[60 + 13..];
        assert_eq!(f1[0], 3);
        assert_eq!(i32::from_le_bytes(f1[5..9].try_into().expect("4")), 3);
    }

    #[test]
    fn obj_is_one_based() {
        let mut out = Vec::new();
        write_obj(&mut out, &quad()).expect("write");
        let text = String::from_utf8(out).expect("utf8");
        assert!(text.contains("\nv 1 2 1 0.0275 0.0314 0.0353\n"), "{text}");
        assert!(text.trim_end().ends_with("f 1 4 3"), "{text}");
        assert!(MeshFormat::from_path(Path::new("a/b.PLY")) == Some(MeshFormat::Ply));
        assert!(export_mesh(Path::new("x.stl"), &quad()).is_err());
    }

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
