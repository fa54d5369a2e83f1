//! Meshing (§IV-C): each frame's strip — the previous row, the interpolated rows and the current row — is
//! triangulated in the plan view `(x, z)` and appended to the [`Surface`]. Two triangulators:
//! [`Triangulator::Delaunay`] (spade, all rows of the strip at once, the paper's) and
//! [`Triangulator::Zipper`] (the default: the Delaunay triangulation of each pair of consecutive rows, in
//! linear time; on resampled heap strips nearly all its triangles are spade's, at a fraction of the time:
//! docs/method.md, "Meshing").
//!
//! Strips share their boundary rows. With the zipper every row's polyline is an edge chain of the mesh.
//! With Delaunay: the rows of a strip each have one z, and every other point of the strip lies strictly on
//! one side of a boundary row, so its points are collinear points of the convex hull and both strips'
//! triangulations contain the edges between consecutive points of that row. Either way the seam is
//! conforming — no cracks — and the row's vertices are stored once.

use std::collections::VecDeque;

use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

use crate::geometry::cloud::{PlanePoint, Row};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("row at z = {z_mm} mm is not after the previous row at z = {prev_mm} mm")]
    NotIncreasing { z_mm: f64, prev_mm: f64 },
    #[error("row at z = {z_mm} mm has a non-finite point")]
    NonFinite { z_mm: f64 },
    #[error("Delaunay triangulation failed: {0}")]
    Triangulation(String),
}

/// A perceptual colormap for height colouring.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Colormap {
    /// matplotlib's viridis (perceptually uniform, colour-blind safe).
    #[default]
    Viridis,
    /// A plain gray ramp.
    Gray,
}

/// viridis at 0, 0.1, …, 1 (matplotlib's `_viridis_data` sampled), linearly interpolated in between.
const VIRIDIS: [[u8; 3]; 11] = [
    [68, 1, 84],
    [72, 36, 117],
    [65, 68, 135],
    [53, 95, 141],
    [42, 120, 142],
    [33, 145, 140],
    [34, 168, 132],
    [68, 191, 112],
    [122, 209, 81],
    [189, 223, 38],
    [253, 231, 37],
];

impl Colormap {
    /// The colour at `t` (clamped into [0, 1]; NaN counts as 0).
    pub fn color(self, t: f64) -> [u8; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        match self {
            Colormap::Gray => {
                let g = (t * 255.0).round() as u8;
                [g, g, g]
            }
            Colormap::Viridis => {
                let f = t * (VIRIDIS.len() - 1) as f64;
                let i = (f.floor() as usize).min(VIRIDIS.len() - 2);
                let u = f - i as f64;
                let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
                [0, 1, 2].map(|c| {
                    (f64::from(a[c]) + u * (f64::from(b[c]) - f64::from(a[c]))).round() as u8
                })
            }
        }
    }
}

/// How a strip is triangulated in the plan view (`--triangulation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Triangulator {
    /// Delaunay of all rows of the strip at once (spade), as in the paper.
    Delaunay,
    /// Delaunay row pair by row pair ([`zip_rows`]): linear time, no slivers along the convex hull.
    #[default]
    Zipper,
}

crate::choice!(Triangulator {
    Delaunay => "delaunay", "Delaunay of all rows of a strip at once, as the paper";
    Zipper => "zipper", "Delaunay row pair by row pair";
});

/// How a [`Surface`] triangulates, colours and keeps its triangles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceParams {
    pub colormap: Colormap,
    /// Heights `y` (mm) mapped to the two ends of the colormap.
    pub height_range_mm: (f64, f64),
    /// Keep only strips whose far row is within this many mm of the newest row (`None`: keep all), so that
    /// memory stays flat over an endless stream.
    pub keep_mm: Option<f64>,
    /// Hand what leaves the kept window to [`Surface::take_evicted`] (for an export of the whole surface)
    /// instead of forgetting it.
    pub keep_evicted: bool,
    pub triangulator: Triangulator,
}

impl Default for SurfaceParams {
    fn default() -> Self {
        SurfaceParams {
            colormap: Colormap::Viridis,
            height_range_mm: (0.0, 150.0),
            keep_mm: None,
            keep_evicted: false,
            triangulator: Triangulator::Zipper,
        }
    }
}

impl SurfaceParams {
    pub fn color(&self, y: f64) -> [u8; 3] {
        let (lo, hi) = self.height_range_mm;
        let span = hi - lo;
        self.colormap
            .color(if span != 0.0 { (y - lo) / span } else { 0.0 })
    }
}

/// A self-contained triangle mesh: one strip (as logged once to Rerun), or a whole surface.
/// Positions `[x, y, z]` in mm; triangles wind counter-clockwise seen from above (+y), so normals point up.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeshChunk {
    pub positions: Vec<[f32; 3]>,
    pub indices: Vec<[u32; 3]>,
    pub colors: Vec<[u8; 3]>,
}

impl MeshChunk {
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// A vertex handed to spade: its plan position and our index.
#[derive(Debug, Clone, Copy)]
struct PlanVertex {
    pos: Point2<f64>,
    idx: u32,
}

impl HasPosition for PlanVertex {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

/// Delaunay triangulation of rows in the plan view `(x, z)`. Returns triangles as indices into the rows'
/// points concatenated in order, wound counter-clockwise seen from +y (i.e. clockwise in `(x, z)`).
pub(crate) fn triangulate_rows<'a>(
    rows: impl IntoIterator<Item = &'a Row>,
    out: &mut Vec<[u32; 3]>,
) -> Result<(), MeshError> {
    let mut verts = Vec::new();
    for row in rows {
        for p in &row.points {
            if !p.x.is_finite() || !p.y.is_finite() || !row.z_mm.is_finite() {
                return Err(MeshError::NonFinite { z_mm: row.z_mm });
            }
            verts.push(PlanVertex {
                pos: Point2::new(p.x, row.z_mm),
                idx: verts.len() as u32,
            });
        }
    }
    if verts.len() < 3 {
        return Ok(());
    }
    let dt = DelaunayTriangulation::<PlanVertex>::bulk_load(verts)
        .map_err(|e| MeshError::Triangulation(format!("{e:?}")))?;
    out.reserve(dt.num_inner_faces());
    for face in dt.inner_faces() {
        let [a, b, c] = face.vertices().map(|v| v.data().idx);
        // spade gives (x, z) counter-clockwise; seen from +y that is clockwise, so swap.
        out.push([a, c, b]);
    }
    Ok(())
}

/// Triangulates each pair of consecutive rows on its own by a zipper (advancing along both rows, taking
/// the triangle whose circumcircle is empty of the other candidate: the Delaunay triangulation of the two
/// rows). Linear time, every row's polyline is an edge chain of the mesh, and no slivers along the convex
/// hull; the strip as a whole is not globally Delaunay where a row is much sparser than its neighbours.
/// Indices and winding as in [`triangulate_rows`].
pub(crate) fn zip_rows<'a>(
    rows: impl IntoIterator<Item = &'a Row>,
    out: &mut Vec<[u32; 3]>,
) -> Result<(), MeshError> {
    let mut prev: Option<(&Row, u32)> = None;
    let mut base = 0u32;
    for row in rows {
        if row
            .points
            .iter()
            .any(|p| !p.x.is_finite() || !p.y.is_finite())
            || !row.z_mm.is_finite()
        {
            return Err(MeshError::NonFinite { z_mm: row.z_mm });
        }
        if let Some((a, a_base)) = prev
            && !a.is_empty()
            && !row.is_empty()
        {
            zip_pair(a, a_base, row, base, out);
        }
        if !row.is_empty() || prev.is_none() {
            prev = Some((row, base));
        }
        base += row.len() as u32;
    }
    Ok(())
}

fn zip_pair(a: &Row, a_base: u32, b: &Row, b_base: u32, out: &mut Vec<[u32; 3]>) {
    let (za, zb) = (a.z_mm, b.z_mm);
    let (pa, pb) = (&a.points, &b.points);
    let (mut i, mut j) = (0, 0);
    while i + 1 < pa.len() || j + 1 < pb.len() {
        let advance_a = if i + 1 >= pa.len() {
            false
        } else if j + 1 >= pb.len() {
            true
        } else {
            // (a_i, a_{i+1}, b_j) is counter-clockwise in (x, z); take it unless b_{j+1} is inside its circle.
            !in_circle(
                (pa[i].x, za),
                (pa[i + 1].x, za),
                (pb[j].x, zb),
                (pb[j + 1].x, zb),
            )
        };
        let (ia, ib) = (a_base + i as u32, b_base + j as u32);
        if advance_a {
            // (a_i, a_{i+1}, b_j) counter-clockwise in (x, z) → (a_i, b_j, a_{i+1}) seen from +y.
            out.push([ia, ib, ia + 1]);
            i += 1;
        } else {
            // (a_i, b_{j+1}, b_j) counter-clockwise in (x, z) → (a_i, b_j, b_{j+1}) seen from +y.
            out.push([ia, ib, ib + 1]);
            j += 1;
        }
    }
}

/// Whether `s` lies strictly inside the circle through the counter-clockwise `p, q, r`.
fn in_circle(p: (f64, f64), q: (f64, f64), r: (f64, f64), s: (f64, f64)) -> bool {
    let row = |a: (f64, f64)| {
        let (dx, dy) = (a.0 - s.0, a.1 - s.1);
        (dx, dy, dx * dx + dy * dy)
    };
    let (a, b, c) = (row(p), row(q), row(r));
    let det = a.0 * (b.1 * c.2 - b.2 * c.1) - a.1 * (b.0 * c.2 - b.2 * c.0)
        + a.2 * (b.0 * c.1 - b.1 * c.0);
    det > 0.0
}

/// What [`Surface::append`] added.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StripMesh {
    /// The strip on its own (its boundary row included), ready to log once.
    pub chunk: MeshChunk,
    /// Rows newly stored (the strip's rows except the shared boundary row).
    pub rows: usize,
    pub triangles: usize,
    /// The same strip between its first and last rows only (the measured rows, its interpolated rows
    /// left out), when it has rows in between: what a recording shows by default. The interpolated
    /// rows blend the measured ones, so this is the same surface with a fifth of the triangles at
    /// 6 m/s; the volume is always measured on the full strip.
    pub coarse: Option<MeshChunk>,
}

#[derive(Debug, Clone, Copy)]
struct StripRecord {
    /// z of the strip's last row.
    z_top: f64,
    /// Global index of the first vertex of the strip's first (shared) row.
    first_vertex: u64,
    triangles: usize,
}

/// The reconstructed surface, append-only by strips, with the boundary row of each strip shared with
/// the next. Vertex indices are global (they keep counting when old strips are dropped).
#[derive(Debug, Clone, Default)]
pub struct Surface {
    params: SurfaceParams,
    positions: VecDeque<[f64; 3]>,
    colors: VecDeque<[u8; 3]>,
    /// Global index of `positions[0]`.
    base: u64,
    triangles: VecDeque<[u64; 3]>,
    strips: VecDeque<StripRecord>,
    /// The last row: its z and the global index of its first vertex and its length.
    boundary: Option<(f64, u64, usize)>,
    scratch: Vec<[u32; 3]>,
    scratch_row: Row,
    /// What left the kept window since the last [`Surface::take_evicted`] (with `keep_evicted`).
    evicted: SurfacePiece,
}

/// Part of a surface in the surface's own numbering: its vertices in order (the first is vertex
/// number `first_vertex` of the whole surface) and its triangles by those global numbers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurfacePiece {
    pub first_vertex: u64,
    pub positions: Vec<[f64; 3]>,
    pub colors: Vec<[u8; 3]>,
    pub triangles: Vec<[u64; 3]>,
}

impl SurfacePiece {
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty() && self.triangles.is_empty()
    }
}

/// Rows that may be appended after a row at `prev_z`: z increasing, every coordinate finite.
fn check_rows(rows: &[&Row], mut prev_z: Option<f64>) -> Result<(), MeshError> {
    for r in rows {
        if let Some(p) = prev_z
            && (r.z_mm.is_nan() || r.z_mm <= p)
        {
            return Err(MeshError::NotIncreasing {
                z_mm: r.z_mm,
                prev_mm: p,
            });
        }
        if r.points
            .iter()
            .any(|q| !q.x.is_finite() || !q.y.is_finite())
            || !r.z_mm.is_finite()
        {
            return Err(MeshError::NonFinite { z_mm: r.z_mm });
        }
        prev_z = Some(r.z_mm);
    }
    Ok(())
}

impl Surface {
    pub fn new(params: SurfaceParams) -> Self {
        Surface {
            params,
            ..Default::default()
        }
    }

    pub fn params(&self) -> &SurfaceParams {
        &self.params
    }

    /// Appends rows (increasing z, after the last row) as one strip meshed together with the last row.
    /// On an empty surface the first row only becomes the boundary.
    pub fn append<'a>(
        &mut self,
        rows: impl IntoIterator<Item = &'a Row>,
    ) -> Result<StripMesh, MeshError> {
        self.append_placed(rows, &|_| 0.0)
    }

    /// [`Surface::append`] with each new vertex placed `offset(point)` mm along the belt from its row
    /// (where a rolling shutter saw it). The strip is triangulated on the rows' own z, so offsets well
    /// below the row spacing move vertices without changing the topology: both grow with the belt
    /// speed, and a sensor's readout is a small part of a frame's interval.
    pub(crate) fn append_placed<'a>(
        &mut self,
        rows: impl IntoIterator<Item = &'a Row>,
        offset: &dyn Fn(&PlanePoint) -> f64,
    ) -> Result<StripMesh, MeshError> {
        let rows: Vec<&Row> = rows.into_iter().collect();
        check_rows(&rows, self.boundary.map(|b| b.0))?;
        let Some(&last) = rows.last() else {
            return Ok(StripMesh::default());
        };
        let first_global = match self.boundary {
            Some((_, first, _)) => first,
            None => self.base + self.positions.len() as u64,
        };
        let boundary_row = self.stored_boundary();
        let mut tris = std::mem::take(&mut self.scratch);
        tris.clear();
        let strip_rows = boundary_row.iter().chain(rows.iter().copied());
        if boundary_row.is_some() || rows.len() > 1 {
            match self.params.triangulator {
                Triangulator::Delaunay => triangulate_rows(strip_rows, &mut tris)?,
                Triangulator::Zipper => zip_rows(strip_rows, &mut tris)?,
            }
        }
        let mut chunk = self.add_vertices(&rows, offset);
        // Local index k maps to global first_global + k: the boundary row is stored right before the new rows,
        // or (first strip) the first new row starts at first_global.
        for t in &tris {
            self.triangles
                .push_back(t.map(|k| first_global + u64::from(k)));
        }
        chunk.indices.extend_from_slice(&tris);
        let triangles = tris.len();
        let first_row = boundary_row.as_ref().or(rows.first().copied());
        let coarse = match first_row {
            Some(first) if chunk.positions.len() > first.len() + last.len() => {
                Some(self.coarse_strip(first, last))
            }
            _ => None,
        };
        self.scratch = tris;
        if let Some(b) = boundary_row {
            self.scratch_row = b;
        }
        self.close_strip(first_global, last, rows.len(), triangles);
        Ok(StripMesh {
            chunk,
            rows: rows.len(),
            triangles,
            coarse,
        })
    }

    /// The last row rebuilt from its stored vertices (they are the truth for the seam), in the
    /// scratch row's buffer; `None` on an empty surface.
    fn stored_boundary(&mut self) -> Option<Row> {
        let (z, first, len) = self.boundary?;
        let mut b = std::mem::take(&mut self.scratch_row);
        b.z_mm = z;
        b.points.clear();
        let start = (first - self.base) as usize;
        b.points.extend(
            self.positions
                .range(start..start + len)
                .map(|p| PlanePoint::new(p[0], p[1])),
        );
        Some(b)
    }

    /// The strip's chunk without its triangles: the boundary's vertices as stored (their z is where
    /// they were placed), then the new rows' vertices, stored too, each placed `offset` along the belt.
    fn add_vertices(
        &mut self,
        new_rows: &[&Row],
        offset: &dyn Fn(&PlanePoint) -> f64,
    ) -> MeshChunk {
        let mut chunk = MeshChunk::default();
        let boundary_len = self.boundary.map_or(0, |b| b.2);
        let n_new: usize = new_rows.iter().map(|r| r.len()).sum();
        chunk.positions.reserve(boundary_len + n_new);
        chunk.colors.reserve(boundary_len + n_new);
        if let Some((_, first, len)) = self.boundary {
            let start = (first - self.base) as usize;
            for p in self.positions.range(start..start + len) {
                chunk
                    .positions
                    .push([p[0] as f32, p[1] as f32, p[2] as f32]);
                chunk.colors.push(self.params.color(p[1]));
            }
        }
        for r in new_rows {
            for p in &r.points {
                let c = self.params.color(p.y);
                let z = r.z_mm + Some(offset(p)).filter(|o| o.is_finite()).unwrap_or(0.0);
                self.positions.push_back([p.x, p.y, z]);
                self.colors.push_back(c);
                chunk.positions.push([p.x as f32, p.y as f32, z as f32]);
                chunk.colors.push(c);
            }
        }
        chunk
    }

    /// Records the strip just stored (from global vertex `first_global`, ending with row `last`),
    /// makes `last` the boundary and trims the kept window.
    fn close_strip(&mut self, first_global: u64, last: &Row, new_rows: usize, triangles: usize) {
        let last_first = self.base + self.positions.len() as u64 - last.len() as u64;
        // A piece's first row alone (after a hole) is recorded too, without triangles, so that trimming
        // drops it with the strips before it.
        let had_vertices = first_global > self.base;
        if self.boundary.is_some() || new_rows > 1 || had_vertices {
            self.strips.push_back(StripRecord {
                z_top: last.z_mm,
                first_vertex: first_global,
                triangles,
            });
        }
        self.boundary = Some((last.z_mm, last_first, last.len()));
        self.trim();
    }

    /// Two rows zipped into a strip of their own (the Delaunay triangulation of two rows, whichever
    /// triangulator the surface uses), coloured like the surface.
    fn coarse_strip(&self, first: &Row, last: &Row) -> MeshChunk {
        let mut m = MeshChunk::default();
        // Both rows are checked finite above, so the zipper cannot fail.
        if zip_rows([first, last], &mut m.indices).is_err() {
            m.indices.clear();
        }
        for r in [first, last] {
            for p in &r.points {
                m.positions.push([p.x as f32, p.y as f32, r.z_mm as f32]);
                m.colors.push(self.params.color(p.y));
            }
        }
        m
    }

    /// Ends the surface's current piece: the next row appended is not joined to the last one (a hole in
    /// the surface where rows are missing) but starts a new piece as its boundary. Until then
    /// [`Surface::last_z`] is `None`, and the next row's z is not checked against the old piece's.
    pub(crate) fn break_piece(&mut self) {
        self.boundary = None;
    }

    /// Drops the oldest strips beyond `keep_mm`; the boundary row of the oldest kept strip stays.
    fn trim(&mut self) {
        let (Some(keep), Some((z_new, ..))) = (self.params.keep_mm, self.boundary) else {
            return;
        };
        while self.strips.len() > 1 && z_new - self.strips[0].z_top > keep {
            let old = self.strips.pop_front().expect("len > 1");
            let keep_from = self.strips[0].first_vertex;
            let n = (keep_from - self.base) as usize;
            let triangles = self.triangles.drain(..old.triangles);
            let positions = self.positions.drain(..n);
            let colors = self.colors.drain(..n);
            if self.params.keep_evicted {
                let e = &mut self.evicted;
                if e.positions.is_empty() {
                    e.first_vertex = self.base;
                }
                e.triangles.extend(triangles);
                e.positions.extend(positions);
                e.colors.extend(colors);
            }
            self.base = keep_from;
        }
    }

    /// What left the kept window since the last call (with [`SurfaceParams::keep_evicted`]), in
    /// order: the pieces of successive calls, then [`Surface::kept`], make the whole surface.
    pub fn take_evicted(&mut self) -> Option<SurfacePiece> {
        (!self.evicted.is_empty()).then(|| std::mem::take(&mut self.evicted))
    }

    /// The kept window in the surface's own numbering.
    pub fn kept(&self) -> SurfacePiece {
        SurfacePiece {
            first_vertex: self.base,
            positions: self.positions.iter().copied().collect(),
            colors: self.colors.iter().copied().collect(),
            triangles: self.triangles.iter().copied().collect(),
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    pub fn strip_count(&self) -> usize {
        self.strips.len()
    }

    /// z (mm) of the last row, if any.
    pub fn last_z(&self) -> Option<f64> {
        self.boundary.map(|b| b.0)
    }

    /// The vertex positions (mm, f64) in storage order.
    pub fn positions(&self) -> impl ExactSizeIterator<Item = [f64; 3]> + '_ {
        self.positions.iter().copied()
    }

    /// Triangles as indices into [`Surface::positions`].
    pub fn triangles(&self) -> impl ExactSizeIterator<Item = [usize; 3]> + '_ {
        let base = self.base;
        self.triangles
            .iter()
            .map(move |t| t.map(|g| (g - base) as usize))
    }

    /// The whole kept surface as one mesh.
    pub fn to_mesh(&self) -> MeshChunk {
        self.to_mesh_shifted(0.0)
    }

    /// The kept surface with `z_origin_mm` subtracted from every z: f32 positions resolve 1 mm only up to
    /// ~16 km of belt travel, so long streams should export relative to a recent origin.
    pub fn to_mesh_shifted(&self, z_origin_mm: f64) -> MeshChunk {
        MeshChunk {
            positions: self
                .positions
                .iter()
                .map(|p| [p[0] as f32, p[1] as f32, (p[2] - z_origin_mm) as f32])
                .collect(),
            indices: self.triangles().map(|t| t.map(|i| i as u32)).collect(),
            colors: self.colors.iter().copied().collect(),
        }
    }

    /// The volume (mm³) between the surface and a datum `floor(x)` below it: the height field integrated
    /// over the plan view, triangle by triangle (plan area × mean height above the floor, clipped at 0).
    pub fn volume_above(&self, floor: impl Fn(f64) -> f64) -> f64 {
        self.triangles()
            .map(|[a, b, c]| {
                let (a, b, c) = (self.positions[a], self.positions[b], self.positions[c]);
                let area =
                    0.5 * ((b[0] - a[0]) * (c[2] - a[2]) - (c[0] - a[0]) * (b[2] - a[2])).abs();
                let h = [a, b, c]
                    .iter()
                    .map(|p| (p[1] - floor(p[0])).max(0.0))
                    .sum::<f64>()
                    / 3.0;
                area * h
            })
            .sum()
    }

    /// Heap bytes held (for the memory benchmark).
    pub fn heap_bytes(&self) -> usize {
        self.positions.capacity() * 24
            + self.colors.capacity() * 3
            + self.triangles.capacity() * 24
            + self.strips.capacity() * std::mem::size_of::<StripRecord>()
            + self.scratch.capacity() * 12
            + self.scratch_row.points.capacity() * 16
    }
}

#[cfg(test)]
mod tests;
