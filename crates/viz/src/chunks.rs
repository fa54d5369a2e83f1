//! Mesh chunks: the per-frame mesh strips merged into chunks of a few frames (fewer, larger entities:
//! cheaper to log and to render), each logged once at the frame that completes it, with vertex colours
//! (and normals for the live view), on one of a ring of slots `world/belt/mesh/<slot>`.
//!
//! A chunk whose last row has passed the conveyor's end frees its slot, and the next chunk is logged
//! there, replacing it: the view holds only what is on the belt, the number of entities stays that of
//! the chunks on the conveyor (a viewer's cost grows with its entities; a new entity per chunk made an
//! hour of the live view 72 000 of them), and no `Clear` is logged for it (half the file's chunks, and
//! of its footer, were those). A freed slot that no new chunk takes within a chunk's frames (the mesh
//! stopped) is cleared.

use std::collections::VecDeque;

use rerun::EntityPath;
use rerun::archetypes::{Clear, Mesh3D};

use super::items::{For, FrameItems};
use flowtwin_core::geometry::mesh::MeshChunk;

/// The mesh strips waiting for their chunk and the chunks still on the conveyor, for one sink.
#[derive(Debug, Default)]
pub(crate) struct MeshChunks {
    /// The sink the chunks are for, and the entity the chunks go under (`world/belt/mesh` for the
    /// file, `world/belt/mesh/live` for the live view, whose chunks are smaller).
    to: For,
    parent: &'static str,
    /// Log vertex normals (smooth shading). The file leaves them out: they are a fifth of its size and
    /// the viewer draws a mesh without them, its relief shown by the height colours.
    normals: bool,
    pending: PendingChunk,
    /// Chunks still on the conveyor: (slot, largest belt z).
    on_belt: VecDeque<(u64, f32)>,
    /// Slots whose chunk has left the conveyor, oldest first, for the next chunks.
    free: VecDeque<FreeSlot>,
    /// Slots used so far (the next new one).
    slots: u64,
    /// Chunks logged, their triangles, and chunks that left the view (replaced in their slot by a
    /// newer chunk, or cleared).
    pub logged: u64,
    pub triangles: u64,
    pub cleared: u64,
}

/// The entity of mesh slot `slot` under `parent`.
fn slot_path(parent: &str, slot: u64) -> EntityPath {
    EntityPath::from(format!("{parent}/{slot:06}"))
}

/// A slot whose chunk has passed the conveyor's end.
#[derive(Debug)]
struct FreeSlot {
    slot: u64,
    /// Frames since it was freed.
    waited: usize,
    /// A `Clear` was logged on it (no chunk came to replace its old one in time).
    cleared: bool,
}

impl MeshChunks {
    pub fn new(to: For, parent: &'static str, normals: bool) -> MeshChunks {
        MeshChunks {
            to,
            parent,
            normals,
            ..Default::default()
        }
    }

    /// Adds a frame's strip (if any), logs the chunk when it holds `frames_per_chunk` frames, and
    /// frees the slots of the chunks that lie more than `conveyor_mm` behind the scanner (at belt
    /// travel `z`), clearing those no new chunk took within `frames_per_chunk` frames.
    pub fn frame(
        &mut self,
        strip: Option<&MeshChunk>,
        frames_per_chunk: usize,
        z: f32,
        conveyor_mm: f32,
        items: &mut FrameItems,
    ) {
        if let Some(m) = strip.filter(|m| !m.is_empty()) {
            self.pending.add(m);
            self.pending.frames += 1;
        }
        if self.pending.frames >= frames_per_chunk.max(1) {
            self.flush(items);
        }
        while let Some(&(slot, z_max)) = self.on_belt.front() {
            if z - z_max <= conveyor_mm {
                break;
            }
            self.on_belt.pop_front();
            self.free.push_back(FreeSlot {
                slot,
                waited: 0,
                cleared: false,
            });
            self.cleared += 1;
        }
        for f in self.free.iter_mut().filter(|f| !f.cleared) {
            f.waited += 1;
            if f.waited > frames_per_chunk.max(1) {
                items.push_for(
                    &slot_path(self.parent, f.slot),
                    &Clear::flat(),
                    false,
                    self.to,
                );
                f.cleared = true;
            }
        }
    }

    /// Logs the pending chunk, if it has any triangle.
    pub fn flush(&mut self, items: &mut FrameItems) {
        let pending = std::mem::take(&mut self.pending);
        if pending.mesh.indices.is_empty() {
            return;
        }
        // The oldest freed slot, or a new one while the conveyor fills.
        let slot = self.free.pop_front().map_or_else(
            || {
                self.slots += 1;
                self.slots - 1
            },
            |f| f.slot,
        );
        let path = slot_path(self.parent, slot);
        self.logged += 1;
        self.triangles += pending.mesh.indices.len() as u64;
        let MeshChunk {
            positions,
            indices,
            colors,
        } = pending.mesh;
        let normals = self.normals.then(|| vertex_normals(&positions, &indices));
        let mut mesh = Mesh3D::new(positions)
            .with_triangle_indices(indices)
            .with_vertex_colors(colors);
        if let Some(n) = normals {
            mesh = mesh.with_vertex_normals(n);
        }
        items.push_for(&path, &mesh, false, self.to);
        self.on_belt.push_back((slot, pending.z_max));
    }
}

/// A merged run of per-frame mesh strips, waiting to be logged as one chunk.
#[derive(Debug, Default)]
struct PendingChunk {
    mesh: MeshChunk,
    frames: usize,
    z_max: f32,
}

impl PendingChunk {
    /// Appends a strip. A strip starts with its boundary row, the last row of the strip before it:
    /// when that is the chunk's last row, its vertices are stored once.
    fn add(&mut self, m: &MeshChunk) {
        let shared = self.shared_row(m);
        let base = self.mesh.positions.len() as u32;
        // Strip vertex k is chunk vertex base - shared + k (k ≥ shared), or the chunk's own copy.
        let at = |k: u32| {
            if (k as usize) < shared {
                base - shared as u32 + k
            } else {
                base + k - shared as u32
            }
        };
        self.mesh
            .positions
            .extend_from_slice(&m.positions[shared..]);
        self.mesh
            .indices
            .extend(m.indices.iter().map(|t| t.map(at)));
        if m.colors.len() == m.positions.len() {
            self.mesh.colors.extend_from_slice(&m.colors[shared..]);
        } else {
            self.mesh.colors.extend(std::iter::repeat_n(
                [200, 200, 200],
                m.positions.len() - shared,
            ));
        }
        for p in &m.positions {
            if p[2] > self.z_max {
                self.z_max = p[2];
            }
        }
    }
}

impl PendingChunk {
    /// How many of `m`'s first vertices are the chunk's last row: the vertices at `m`'s smallest z
    /// equal, in order, to those at the chunk's largest z (0 when they are not).
    fn shared_row(&self, m: &MeshChunk) -> usize {
        let (tail, head) = (&self.mesh.positions, &m.positions);
        let (Some(last), Some(first)) = (tail.last(), head.first()) else {
            return 0;
        };
        let n_tail = tail.iter().rev().take_while(|p| p[2] == last[2]).count();
        let n_head = head.iter().take_while(|p| p[2] == first[2]).count();
        if n_tail == n_head && tail[tail.len() - n_tail..] == head[..n_head] {
            n_head
        } else {
            0
        }
    }
}

/// Area-weighted vertex normals, oriented up (+y) for the height field.
fn vertex_normals(positions: &[[f32; 3]], indices: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut n = vec![[0.0f32; 3]; positions.len()];
    for t in indices {
        let (Some(a), Some(b), Some(c)) = (
            positions.get(t[0] as usize),
            positions.get(t[1] as usize),
            positions.get(t[2] as usize),
        ) else {
            continue;
        };
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let mut f = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        if f[1] < 0.0 {
            f = [-f[0], -f[1], -f[2]];
        }
        for &i in t {
            let ni = &mut n[i as usize];
            ni[0] += f[0];
            ni[1] += f[1];
            ni[2] += f[2];
        }
    }
    for ni in &mut n {
        let l = (ni[0] * ni[0] + ni[1] * ni[1] + ni[2] * ni[2]).sqrt();
        *ni = if l > 0.0 {
            [ni[0] / l, ni[1] / l, ni[2] / l]
        } else {
            [0.0, 1.0, 0.0]
        };
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paths;

    #[test]
    fn normals_point_up() {
        let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let n = vertex_normals(&pos, &[[0, 1, 2]]);
        assert!(n.iter().all(|v| (v[1] - 1.0).abs() < 1e-6));
    }

    fn strip(z: f32) -> MeshChunk {
        MeshChunk {
            positions: vec![[0.0, 0.0, z], [1.0, 0.0, z], [0.0, 0.0, z + 10.0]],
            indices: vec![[0, 1, 2]],
            colors: Vec::new(),
        }
    }

    /// A strip of two rows of `n` points at z and z + 10 (the first its boundary row).
    fn two_rows(z: f32, n: u32) -> MeshChunk {
        let mut m = MeshChunk::default();
        for dz in [0.0, 10.0] {
            for i in 0..n {
                m.positions.push([i as f32, 1.0, z + dz]);
                m.colors.push([1, 2, 3]);
            }
        }
        for i in 0..n - 1 {
            m.indices.push([i, n + i, i + 1]);
            m.indices.push([i + 1, n + i, n + i + 1]);
        }
        m
    }

    #[test]
    fn a_chunk_stores_the_row_two_strips_share_once() {
        let mut p = PendingChunk::default();
        p.add(&two_rows(0.0, 4));
        p.add(&two_rows(10.0, 4));
        // Rows at z = 0, 10, 20: 12 vertices, not 16; the second strip's triangles on the shared row.
        assert_eq!(p.mesh.positions.len(), 12);
        assert_eq!(p.mesh.colors.len(), 12);
        assert_eq!(p.mesh.indices.len(), 12);
        assert_eq!(p.mesh.indices[6], [4, 8, 5]);
        for t in &p.mesh.indices {
            assert!(t.iter().all(|&i| (i as usize) < p.mesh.positions.len()));
        }
        // A strip that does not start on the last row (a hole in the surface) keeps its own copy.
        p.add(&two_rows(100.0, 4));
        assert_eq!(p.mesh.positions.len(), 20);
        // Nor does one whose first row differs (another count of points).
        p.add(&two_rows(110.0, 3));
        assert_eq!(p.mesh.positions.len(), 26);
    }

    #[test]
    fn chunks_past_the_conveyor_give_their_slot_to_the_next_or_are_cleared() {
        let mut chunks = MeshChunks::new(For::File, paths::BELT_MESH, false);
        let mut logged = Vec::new();
        for k in 0..7 {
            let z = 10.0 * k as f32;
            let mut items = FrameItems::at(k, 0.0);
            chunks.frame(Some(&strip(z)), 3, z, 25.0, &mut items);
            logged.extend(items.items.iter().map(|i| (k, i.path.to_string())));
        }
        // Chunk 0 (frames 0-2, z ≤ 30) is logged at frame 2 on slot 0, chunk 1 at frame 5 on slot 1;
        // chunk 0 leaves the view when the belt has moved 25 mm past its last row (z = 60 at frame 6),
        // freeing slot 0: nothing is logged for it.
        assert_eq!(
            logged,
            [
                (2, "/world/belt/mesh/000000".to_owned()),
                (5, "/world/belt/mesh/000001".to_owned())
            ]
        );
        assert_eq!((chunks.logged, chunks.triangles, chunks.cleared), (2, 6, 1));
        // The next chunk replaces chunk 0 in its slot.
        let mut end = FrameItems::at(7, 0.0);
        chunks.flush(&mut end);
        assert_eq!(end.items.len(), 1, "the last frame's strip");
        assert_eq!(
            end.items[0].path,
            EntityPath::from("world/belt/mesh/000000")
        );
        // The mesh stops (no strips) while the belt moves on: slot 1's chunk (z ≤ 60) leaves at
        // z = 90 (frame 9) and, no chunk coming to take its slot, is cleared when it has waited more
        // than a chunk's 3 frames (frame 12); slot 0's (the frame-6 strip, z ≤ 70) a frame later.
        let mut cleared = Vec::new();
        for k in 8..16 {
            let z = 10.0 * k as f32;
            let mut items = FrameItems::at(k, 0.0);
            chunks.frame(None, 3, z, 25.0, &mut items);
            cleared.extend(items.items.iter().map(|i| (k, i.path.to_string())));
        }
        assert_eq!(
            cleared,
            [
                (12, "/world/belt/mesh/000001".to_owned()),
                (13, "/world/belt/mesh/000000".to_owned())
            ]
        );
        assert_eq!(chunks.cleared, 3);
    }
}
