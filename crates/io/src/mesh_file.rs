//! The surface as a mesh file (`--export-mesh`): binary little-endian PLY with per-vertex colours, or
//! OBJ. [`MeshWriter`] takes the surface piece by piece as it leaves the window the reconstruction
//! keeps in memory, so an export of any length needs no more memory than that window: vertices and
//! faces wait in two scratch files beside the output until the end, when the header (which needs
//! their counts) and both are written into the file, which is then renamed into place.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::output::{OutputError, OutputFile, describe, temp_path};
use flowtwin_core::geometry::mesh::{MeshChunk, SurfacePiece};

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{path}: cannot write: {}", describe(source))]
    Write { path: PathBuf, source: io::Error },
    #[error("{path}: unknown mesh format (expected .ply or .obj)")]
    UnknownFormat { path: PathBuf },
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// A mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MeshFormat {
    /// Binary little-endian PLY: float x, y, z and uchar red, green, blue per vertex.
    Ply,
    /// Wavefront OBJ (`v x y z r g b` with colours in 0–1, 1-based faces).
    Obj,
}

impl MeshFormat {
    /// From the extension of `path` (case-insensitive).
    fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "ply" => Some(MeshFormat::Ply),
            "obj" => Some(MeshFormat::Obj),
            _ => None,
        }
    }
}

/// Bytes per vertex in the scratch file (and in PLY): x, y, z as f32, then r, g, b.
const VERTEX_BYTES: usize = 15;
/// Bytes per face in the scratch file: three u32 vertex indices.
const FACE_BYTES: usize = 12;

/// A mesh file being written piece by piece; see the module documentation.
#[derive(Debug)]
pub struct MeshWriter {
    format: MeshFormat,
    out: OutputFile,
    vertices: BufWriter<File>,
    faces: BufWriter<File>,
    scratch: Scratch,
    n_vertices: u64,
    n_faces: u64,
}

impl MeshWriter {
    /// Opens the output (locked, written beside the path until [`MeshWriter::finish`]) and its two
    /// scratch files.
    pub fn create(path: &Path) -> Result<MeshWriter, ExportError> {
        let format = MeshFormat::from_path(path).ok_or_else(|| ExportError::UnknownFormat {
            path: path.to_owned(),
        })?;
        let out = OutputFile::create(path)?;
        let base = temp_path(path);
        let scratch = [
            base.with_extension("vertices"),
            base.with_extension("faces"),
        ];
        let open = |p: &Path| {
            File::create(p)
                .map(BufWriter::new)
                .map_err(|source| ExportError::Write {
                    path: p.to_owned(),
                    source,
                })
        };
        Ok(MeshWriter {
            format,
            vertices: open(&scratch[0])?,
            faces: open(&scratch[1])?,
            out,
            scratch: Scratch(scratch),
            n_vertices: 0,
            n_faces: 0,
        })
    }

    fn error(&self, source: io::Error) -> ExportError {
        ExportError::Write {
            path: self.out.path().to_owned(),
            source,
        }
    }

    /// Appends vertices (the next ones in the surface's order) and triangles (by the vertices'
    /// indices over the whole surface).
    pub fn add(&mut self, piece: &SurfacePiece) -> Result<(), ExportError> {
        if piece.first_vertex != self.n_vertices {
            return Err(self.error(io::Error::other(format!(
                "surface pieces out of order: vertex {} after {}",
                piece.first_vertex, self.n_vertices
            ))));
        }
        let mut record = [0u8; VERTEX_BYTES];
        for (i, p) in piece.positions.iter().enumerate() {
            for (k, v) in p.iter().enumerate() {
                record[4 * k..4 * k + 4].copy_from_slice(&(*v as f32).to_le_bytes());
            }
            record[12..].copy_from_slice(&piece.colors.get(i).copied().unwrap_or([255, 255, 255]));
            self.vertices
                .write_all(&record)
                .map_err(|e| self.error(e))?;
        }
        for t in &piece.triangles {
            let mut face = [0u8; FACE_BYTES];
            for (k, &i) in t.iter().enumerate() {
                let i = u32::try_from(i).map_err(|_| {
                    self.error(io::Error::other("more than 2^32 vertices in one mesh"))
                })?;
                face[4 * k..4 * k + 4].copy_from_slice(&i.to_le_bytes());
            }
            self.faces.write_all(&face).map_err(|e| self.error(e))?;
        }
        self.n_vertices += piece.positions.len() as u64;
        self.n_faces += piece.triangles.len() as u64;
        Ok(())
    }

    /// Writes the file from the scratch files and renames it into place; returns its size.
    pub fn finish(mut self) -> Result<u64, ExportError> {
        self.vertices.flush().map_err(|e| self.error(e))?;
        self.faces.flush().map_err(|e| self.error(e))?;
        let open = |p: &Path| File::open(p).map(|f| BufReader::with_capacity(1 << 16, f));
        let vertices = open(&self.scratch.0[0]).map_err(|e| self.error(e))?;
        let faces = open(&self.scratch.0[1]).map_err(|e| self.error(e))?;
        let (nv, nf) = (self.n_vertices, self.n_faces);
        let mut w = BufWriter::with_capacity(1 << 16, &mut self.out);
        let written = match self.format {
            MeshFormat::Ply => assemble_ply(&mut w, nv, nf, vertices, faces),
            MeshFormat::Obj => assemble_obj(&mut w, vertices, faces),
        }
        .and_then(|()| w.flush());
        drop(w);
        written.map_err(|e| self.error(e))?;
        Ok(self.out.commit()?)
    }
}

/// The two scratch files, removed however the writer ends.
#[derive(Debug)]
struct Scratch([PathBuf; 2]);

impl Drop for Scratch {
    fn drop(&mut self) {
        for p in &self.0 {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn assemble_ply(
    w: &mut impl Write,
    n_vertices: u64,
    n_faces: u64,
    mut vertices: impl Read,
    mut faces: impl Read,
) -> io::Result<()> {
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment flowtwin surface, mm; x across the belt, y height, z along it\n\
         element vertex {n_vertices}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {n_faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )?;
    io::copy(&mut vertices, w)?;
    let mut face = [0u8; FACE_BYTES];
    loop {
        match faces.read_exact(&mut face) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(e),
        }
        // PLY's face list: a count, then signed 32-bit indices.
        w.write_all(&[3])?;
        w.write_all(&face)?;
    }
}

fn assemble_obj(
    w: &mut impl Write,
    mut vertices: impl Read,
    mut faces: impl Read,
) -> io::Result<()> {
    writeln!(
        w,
        "# flowtwin surface, mm; x across the belt, y height, z along it"
    )?;
    let f32_at = |b: &[u8], k: usize| {
        f32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]])
    };
    let mut v = [0u8; VERTEX_BYTES];
    while read_record(&mut vertices, &mut v)? {
        writeln!(
            w,
            "v {} {} {} {:.4} {:.4} {:.4}",
            f32_at(&v, 0),
            f32_at(&v, 1),
            f32_at(&v, 2),
            f32::from(v[12]) / 255.0,
            f32::from(v[13]) / 255.0,
            f32::from(v[14]) / 255.0
        )?;
    }
    let mut f = [0u8; FACE_BYTES];
    let u32_at = |b: &[u8], k: usize| {
        u32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]])
    };
    while read_record(&mut faces, &mut f)? {
        writeln!(
            w,
            "f {} {} {}",
            u64::from(u32_at(&f, 0)) + 1,
            u64::from(u32_at(&f, 1)) + 1,
            u64::from(u32_at(&f, 2)) + 1
        )?;
    }
    Ok(())
}

/// Reads one whole record; `false` at the end of the file.
fn read_record(r: &mut impl Read, buf: &mut [u8]) -> io::Result<bool> {
    match r.read_exact(buf) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => Ok(false),
        Err(e) => Err(e),
    }
}

/// Writes a whole mesh to `path` in the format of its extension (`.ply` or `.obj`).
pub fn export_mesh(path: &Path, mesh: &MeshChunk) -> Result<u64, ExportError> {
    let mut w = MeshWriter::create(path)?;
    w.add(&SurfacePiece {
        first_vertex: 0,
        positions: mesh.positions.iter().map(|p| p.map(f64::from)).collect(),
        colors: mesh.colors.clone(),
        triangles: mesh.indices.iter().map(|t| t.map(u64::from)).collect(),
    })?;
    w.finish()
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
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.ply");
        export_mesh(&path, &quad()).expect("write");
        let out = std::fs::read(&path).unwrap();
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
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "no scratch or temporary file is left");
    }

    #[test]
    fn obj_is_one_based() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.obj");
        export_mesh(&path, &quad()).expect("write");
        let text = std::fs::read_to_string(&path).expect("utf8");
        assert!(text.contains("\nv 1 2 1 0.0275 0.0314 0.0353\n"), "{text}");
        assert!(text.trim_end().ends_with("f 1 4 3"), "{text}");
        assert!(MeshFormat::from_path(Path::new("a/b.PLY")) == Some(MeshFormat::Ply));
        assert!(matches!(
            export_mesh(&dir.path().join("x.stl"), &quad()),
            Err(ExportError::UnknownFormat { .. })
        ));
    }

    #[test]
    fn pieces_make_the_same_file_as_the_whole() {
        let dir = tempfile::tempdir().unwrap();
        let whole = dir.path().join("whole.ply");
        export_mesh(&whole, &quad()).expect("whole");
        // The same mesh in two pieces, as a surface hands it over: the first two vertices and the
        // first triangle (which already names vertex 2), then the rest.
        let q = quad();
        let piece = |vs: std::ops::Range<usize>, ts: std::ops::Range<usize>| SurfacePiece {
            first_vertex: vs.start as u64,
            positions: q.positions[vs.clone()]
                .iter()
                .map(|p| p.map(f64::from))
                .collect(),
            colors: q.colors[vs].to_vec(),
            triangles: q.indices[ts].iter().map(|t| t.map(u64::from)).collect(),
        };
        let parts = dir.path().join("parts.ply");
        let mut w = MeshWriter::create(&parts).unwrap();
        w.add(&piece(0..2, 0..1)).unwrap();
        w.add(&piece(2..4, 1..2)).unwrap();
        w.finish().unwrap();
        assert_eq!(
            std::fs::read(&whole).unwrap(),
            std::fs::read(&parts).unwrap()
        );
    }
}
