//! The height field as the renderer and the ground truth read it, built in tiles along `z` on demand.
//!
//! The grid (1 mm, heights in 1/100 mm, see [`super::scene`]) covers the belt coordinates the frames can
//! see. It is cut into tiles of [`TILE_ROWS`] rows; a tile is rasterised from the material when first
//! read (a pure function of the scene and the seed, so a tile dropped and built again is the same to the
//! bit) and kept in a small least-recently-used cache ([`TILE_CACHE`] tiles, ≈ 2 MB each). Frames read
//! the tiles near their own `z`, so a scene of any length renders in bounded memory: tiles behind the
//! camera fall out of the cache. The few numbers that need every row before them (the cumulative volume
//! behind [`HeightField::volume_between`]) are kept per tile, one `f64` each, and filled in order on
//! demand, with the same floating-point operations in the same order as a whole-scene grid would use.

use std::sync::{Arc, Mutex, OnceLock};

use super::SimError;
use super::config::SceneConfig;
use super::scene::{
    BLOCK, BeltProfile, GRID_MM, MAX_HEIGHT_MM, Material, Particle, Period, PlacedHeap, QUANTUM_MM,
    quantise,
};

/// Grid rows per tile (a multiple of [`BLOCK`]); a tile also holds the first row of the next one, so
/// bilinear reads and blocks never straddle two tiles.
pub const TILE_ROWS: usize = 1024;
/// Tiles kept in memory for a repeating scene (for one placed once: all of its tiles holding
/// material, up to [`FINITE_CACHE`], as a whole-scene grid would).
pub const TILE_CACHE: usize = 8;
/// Most tiles kept for a scene placed once (≈ 180 MB).
pub const FINITE_CACHE: usize = 96;
/// Repetitions (their particle lists) kept in memory.
const PERIOD_CACHE: usize = 4;
/// Most grid rows a scene may span (10⁹ rows: 1000 km of belt).
const MAX_ROWS: usize = 1_000_000_000;

/// One band of grid rows.
struct Tile {
    /// Heights in 1/100 mm, row-major by z.
    cells: Vec<u16>,
    /// Cross-section area above the empty belt of each row, mm² (trapezoid across): computed on the
    /// first volume query (rendering never needs it).
    row_area: OnceLock<Vec<f64>>,
    /// Max material thickness above the empty belt over each BLOCK×BLOCK block, node-inclusive, mm.
    block_max: Vec<f32>,
    /// Max over each row of blocks, mm.
    row_max: Vec<f32>,
    /// Highest surface point, mm.
    max_height: f64,
}

impl Tile {
    /// The cross-section area of each row (`belt_row`: the empty belt per column), mm².
    fn row_area(&self, belt_row: &[f64]) -> &[f64] {
        self.row_area.get_or_init(|| {
            let nx = belt_row.len();
            self.cells
                .chunks_exact(nx)
                .map(|row| {
                    let above = |i: usize| f64::from(row[i]) * QUANTUM_MM - belt_row[i];
                    // Trapezoid along x: the end nodes count half (nx ≥ 2).
                    let mut area = 0.0;
                    area += 0.5 * above(0);
                    for i in 1..nx - 1 {
                        area += above(i);
                    }
                    area += 0.5 * above(nx - 1);
                    area * GRID_MM
                })
                .collect()
        })
    }
}

type Slot<T> = Arc<OnceLock<Arc<T>>>;

/// A small least-recently-used cache of lazily built values; a value being built by one thread is
/// waited for by the others, not built twice.
struct Lru<T> {
    tick: u64,
    /// (key, last use, the value once built).
    slots: Vec<(u64, u64, Slot<T>)>,
    cap: usize,
}

impl<T> Lru<T> {
    fn new(cap: usize) -> Self {
        Lru {
            tick: 0,
            slots: Vec::with_capacity(cap),
            cap,
        }
    }

    fn len(&self) -> usize {
        self.slots.len()
    }

    fn cap(&self) -> usize {
        self.cap
    }
}

/// The value for `key`, built by `build` if missing; a value pushed out of the cache is handed to
/// `recycle` when nothing else holds it (its buffers are reused, so the allocator's arenas stop
/// growing: freed and re-allocated megabyte buffers in several threads' arenas made the resident
/// memory of an hour-long run climb for minutes and then wander by ±10 %).
fn cached<T>(
    cache: &Mutex<Lru<T>>,
    key: u64,
    build: impl FnOnce() -> T,
    recycle: impl FnOnce(T),
) -> Arc<T> {
    let mut evicted = None;
    let slot = {
        let mut lru = cache.lock().unwrap_or_else(|e| e.into_inner());
        lru.tick += 1;
        let tick = lru.tick;
        if let Some(s) = lru.slots.iter_mut().find(|s| s.0 == key) {
            s.1 = tick;
            s.2.clone()
        } else {
            if lru.slots.len() >= lru.cap
                && let Some(oldest) = (0..lru.slots.len()).min_by_key(|&i| lru.slots[i].1)
            {
                evicted = Some(lru.slots.swap_remove(oldest).2);
            }
            let slot = Arc::new(OnceLock::new());
            lru.slots.push((key, tick, slot.clone()));
            slot
        }
    };
    if let Some(old) = evicted
        .and_then(|s| Arc::try_unwrap(s).ok())
        .and_then(OnceLock::into_inner)
        .and_then(|v| Arc::try_unwrap(v).ok())
    {
        recycle(old);
    }
    slot.get_or_init(|| Arc::new(build())).clone()
}

/// The surface `y(x, z)` of a scene, streamed in tiles.
pub struct HeightField {
    pub belt: BeltProfile,
    /// x of grid column 0, mm.
    pub x0: f64,
    /// z of grid row 0, mm.
    pub z0: f64,
    pub nx: usize,
    /// Grid rows in all.
    pub nz: usize,
    pub nbx: usize,
    pub nbz: usize,
    /// Highest surface point, mm: exact for a scene placed once, the grid's ceiling
    /// ([`MAX_HEIGHT_MM`]) for a repeating one (an upper bound; only ever used as one).
    pub max_height: f64,
    /// Whether `max_height` is the exact maximum (else each tile's own maximum bounds its rows).
    max_exact: bool,
    material: Arc<Material>,
    /// Absolute index of grid row 0 (row `r` lies at `z = r · GRID_MM`).
    r_lo: i64,
    tiles_total: usize,
    /// Repetition 0, kept for the whole life of the field.
    first: Arc<Period>,
    tiles: Mutex<Lru<Tile>>,
    /// Height buffers of tiles pushed out of the cache, for the next tiles.
    spare_cells: Mutex<Vec<Vec<u16>>>,
    /// A repetition pushed out of its cache, for the next one.
    spare_period: Mutex<Option<Period>>,
    /// The tile of rows without material (shared by all such tiles: nothing to build or hold).
    empty_tile: Arc<OnceLock<Arc<Tile>>>,
    periods: Mutex<Lru<Period>>,
    /// The cumulative volume at the first row of tiles `0..len`, mm³, filled in order on demand.
    cum_start: Mutex<Vec<f64>>,
    /// The empty belt per grid column, mm.
    belt_row: Vec<f64>,
    /// Area of a row without material (not 0 on a troughed belt: the stored heights are rounded).
    empty_row_area: f64,
    empty_max: f64,
}

impl Clone for HeightField {
    fn clone(&self) -> Self {
        HeightField {
            belt: self.belt,
            x0: self.x0,
            z0: self.z0,
            nx: self.nx,
            nz: self.nz,
            nbx: self.nbx,
            nbz: self.nbz,
            max_height: self.max_height,
            max_exact: self.max_exact,
            material: self.material.clone(),
            r_lo: self.r_lo,
            tiles_total: self.tiles_total,
            first: self.first.clone(),
            tiles: Mutex::new(Lru::new(
                self.tiles.lock().unwrap_or_else(|e| e.into_inner()).cap(),
            )),
            spare_cells: Mutex::new(Vec::new()),
            spare_period: Mutex::new(None),
            empty_tile: self.empty_tile.clone(),
            periods: Mutex::new(Lru::new(PERIOD_CACHE)),
            cum_start: Mutex::new(
                self.cum_start
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .clone(),
            ),
            belt_row: self.belt_row.clone(),
            empty_row_area: self.empty_row_area,
            empty_max: self.empty_max,
        }
    }
}

impl std::fmt::Debug for HeightField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeightField")
            .field("belt", &self.belt)
            .field("x0", &self.x0)
            .field("z0", &self.z0)
            .field("nx", &self.nx)
            .field("nz", &self.nz)
            .field("tiles", &self.tiles_total)
            .field("tiles_cached", &self.cached_tiles())
            .field("max_height", &self.max_height)
            .field("repeats", &self.material.repeats())
            .field("particles", &self.first.particles.len())
            .field("heaps", &self.first.layout.heaps)
            .finish_non_exhaustive()
    }
}

impl HeightField {
    /// The scene's material over belt coordinates `[z_lo, z_hi]`. Nothing is rasterised for good:
    /// a scene placed once is swept tile by tile here for its highest point, then tiles are built
    /// as they are read.
    pub fn build(cfg: &SceneConfig, seed: u64, z_lo: f64, z_hi: f64) -> Result<Self, SimError> {
        let z0 = (z_lo / GRID_MM).floor() * GRID_MM;
        let span = ((z_hi - z0) / GRID_MM).ceil();
        if !(span.is_finite() && span >= 0.0 && span < MAX_ROWS as f64 && z0.is_finite()) {
            return Err(SimError::TooLarge(format!(
                "the scene spans {:.1} km of belt (at most {} km)",
                (z_hi - z_lo) / 1e6,
                MAX_ROWS as f64 * GRID_MM / 1e6
            )));
        }
        let nz = span as usize + 2;
        let r_lo = (z0 / GRID_MM) as i64;
        let material = Material::new(cfg, seed, (r_lo, r_lo + nz as i64 - 1));
        let first = Arc::new(material.period(0, None));
        let (nx, x0, belt) = (material.nx, material.x0, material.belt);
        let belt_f64: Vec<f64> = (0..nx).map(|i| belt.y(x0 + i as f64 * GRID_MM)).collect();
        let (mut empty_row_area, mut empty_max) = (0.0, 0.0f64);
        for (i, &b) in material.belt_row.iter().enumerate() {
            let y = f64::from(quantise(b)) * QUANTUM_MM;
            empty_max = empty_max.max(y);
            let w = if i == 0 || i + 1 == nx { 0.5 } else { 1.0 };
            empty_row_area += w * (y - belt_f64[i]);
        }
        empty_row_area *= GRID_MM;
        let tiles_total = (nz - 1).div_ceil(TILE_ROWS);
        let mut field = HeightField {
            belt,
            x0,
            z0,
            nx,
            nz,
            nbx: (nx - 1).div_ceil(BLOCK).max(1),
            nbz: (nz - 1).div_ceil(BLOCK).max(1),
            max_height: empty_max,
            max_exact: true,
            material: Arc::new(material),
            r_lo,
            tiles_total,
            first,
            tiles: Mutex::new(Lru::new(TILE_CACHE)),
            spare_cells: Mutex::new(Vec::new()),
            spare_period: Mutex::new(None),
            empty_tile: Arc::new(OnceLock::new()),
            periods: Mutex::new(Lru::new(PERIOD_CACHE)),
            cum_start: Mutex::new(vec![0.0]),
            belt_row: belt_f64,
            empty_row_area,
            empty_max,
        };
        if field.material.repeats() && field.material.extent().is_some() {
            field.max_height = MAX_HEIGHT_MM;
            field.max_exact = false;
        } else if let Some((_, hi)) = field.material.extent() {
            // Sweep the tiles holding material (in order, filling the cumulative volume on the way)
            // and keep them, as a whole-scene grid would (up to FINITE_CACHE of them).
            let last_row = ((hi / GRID_MM).ceil() as i64 + 1 - r_lo).clamp(0, nz as i64 - 1);
            let last = (last_row as usize / TILE_ROWS).min(tiles_total - 1);
            let holding = (0..=last).filter(|&t| field.has_material(t)).count();
            field.tiles = Mutex::new(Lru::new(holding.clamp(TILE_CACHE, FINITE_CACHE)));
            let mut max = empty_max;
            for t in 0..=last {
                if field.has_material(t) {
                    max = max.max(field.tile(t).max_height);
                }
                field.cum_start_of(t + 1);
            }
            field.max_height = max;
        }
        Ok(field)
    }

    /// Absolute rows of tile `t` (inclusive).
    fn tile_rows(&self, t: usize) -> (i64, usize) {
        let rel0 = t * TILE_ROWS;
        let rel1 = (rel0 + TILE_ROWS).min(self.nz - 1);
        (self.r_lo + rel0 as i64, rel1 - rel0 + 1)
    }

    fn has_material(&self, t: usize) -> bool {
        let (r0, rows) = self.tile_rows(t);
        self.material
            .periods_in_rows(r0, r0 + rows as i64 - 1)
            .is_some()
    }

    fn period(&self, p: u64) -> Arc<Period> {
        if p == 0 {
            return self.first.clone();
        }
        let lock = |m: &Mutex<Option<Period>>| {
            let mut g = m.lock().unwrap_or_else(|e| e.into_inner());
            g.take()
        };
        cached(
            &self.periods,
            p,
            || self.material.period(p, lock(&self.spare_period)),
            |old| *self.spare_period.lock().unwrap_or_else(|e| e.into_inner()) = Some(old),
        )
    }

    /// Tile `t` (`t < tiles_total`), built if it is not in the cache.
    fn tile(&self, t: usize) -> Arc<Tile> {
        if !self.has_material(t) {
            return self
                .empty_tile
                .get_or_init(|| Arc::new(self.build_tile(None)))
                .clone();
        }
        cached(
            &self.tiles,
            t as u64,
            || self.build_tile(Some(t)),
            |old| {
                let mut spare = self.spare_cells.lock().unwrap_or_else(|e| e.into_inner());
                if spare.len() < 2 {
                    spare.push(old.cells);
                }
            },
        )
    }

    /// Whether [`HeightField::max_height`] is the exact maximum (a scene placed once) rather than
    /// the grid's ceiling (a repeating scene: then [`FieldView::max_height`] bounds a stretch).
    pub fn max_height_is_exact(&self) -> bool {
        self.max_exact
    }

    /// Tiles now in memory.
    pub fn cached_tiles(&self) -> usize {
        self.tiles.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Rasterises tile `t`, or a tile of empty belt (`None`).
    fn build_tile(&self, t: Option<usize>) -> Tile {
        let (r0, rows) = match t {
            Some(t) => self.tile_rows(t),
            None => (0, TILE_ROWS + 1),
        };
        let nx = self.nx;
        let m = &self.material;
        let empty: Vec<u16> = m.belt_row.iter().map(|&b| quantise(b)).collect();
        let spare = t.and_then(|_| {
            self.spare_cells
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .pop()
        });
        let mut cells: Vec<u16> = spare.unwrap_or_default();
        cells.clear();
        cells.reserve(rows * nx);
        for _ in 0..rows {
            cells.extend_from_slice(&empty);
        }
        if let Some((p0, p1)) = t.and_then(|_| m.periods_in_rows(r0, r0 + rows as i64 - 1)) {
            let periods: Vec<Arc<Period>> = (p0..=p1).map(|p| self.period(p)).collect();
            let refs: Vec<&Period> = periods.iter().map(|p| p.as_ref()).collect();
            m.raster_rows(&refs, r0, &mut cells);
        }
        let belt_row = &self.belt_row;
        // max(q · QUANTUM) = max(q) · QUANTUM: the multiplication is monotonic.
        let max_height = f64::from(cells.iter().copied().max().unwrap_or(0)) * QUANTUM_MM;
        // Material thickness (above the empty belt) per node, maxed per block (blocks share their
        // edge nodes), one row of blocks at a time.
        let nbx = self.nbx;
        let nbz = (rows - 1).div_ceil(BLOCK).max(1);
        let belt_q: Vec<f64> = belt_row.iter().map(|b| b / QUANTUM_MM).collect();
        let mut thick = vec![0.0f64; nx];
        let mut acc = vec![0.0f64; nbx];
        // No value is NaN, so `if v > m` is the maximum (a signed zero cannot change the result).
        let fmax = |m: f64, v: f64| if v > m { v } else { m };
        let mut block_max = vec![0.0f32; nbx * nbz];
        for bz in 0..nbz {
            let r1 = ((bz + 1) * BLOCK).min(rows - 1);
            acc.fill(0.0);
            for r in bz * BLOCK..=r1 {
                let row = &cells[r * nx..(r + 1) * nx];
                for ((t, &q), &b) in thick.iter_mut().zip(row).zip(&belt_q) {
                    *t = f64::from(q) - b;
                }
                for (bx, a) in acc.iter_mut().enumerate() {
                    let c1 = ((bx + 1) * BLOCK).min(nx - 1);
                    *a = thick[bx * BLOCK..=c1].iter().copied().fold(*a, fmax);
                }
            }
            for (bx, &m) in acc.iter().enumerate() {
                block_max[bz * nbx + bx] = (m * QUANTUM_MM) as f32 + 0.02;
            }
        }
        let row_max = block_max
            .chunks_exact(nbx)
            .map(|r| r.iter().copied().fold(0.0f32, f32::max))
            .collect();
        Tile {
            cells,
            row_area: OnceLock::new(),
            block_max,
            row_max,
            max_height,
        }
    }

    /// A read-only view holding the tiles over belt coordinates `[z_a, z_b]`: reads there take no lock.
    pub fn view(&self, z_a: f64, z_b: f64) -> FieldView<'_> {
        let (lo, hi) = if z_a <= z_b { (z_a, z_b) } else { (z_b, z_a) };
        let tile_of = |z: f64| -> usize {
            let f = ((z - self.z0) / GRID_MM).floor();
            if f.is_nan() || f <= 0.0 {
                0
            } else {
                (f as usize / TILE_ROWS).min(self.tiles_total - 1)
            }
        };
        let (t0, t1) = (tile_of(lo), tile_of(hi));
        FieldView {
            field: self,
            first: t0,
            tiles: (t0..=t1).map(|t| self.tile(t)).collect(),
        }
    }

    /// The surface height at `(x, z)`, bilinear; outside the grid the empty belt.
    pub fn height_at(&self, x: f64, z: f64) -> f64 {
        FieldView {
            field: self,
            first: 0,
            tiles: Vec::new(),
        }
        .height_at(x, z)
    }

    /// Volume above the empty belt between belt coordinates `z_a` and `z_b`, mm³ (exact for the
    /// bilinear surface along z, trapezoid across).
    pub fn volume_between(&self, z_a: f64, z_b: f64) -> f64 {
        let (lo, hi) = if z_a <= z_b { (z_a, z_b) } else { (z_b, z_a) };
        let v = self.cum_at(hi) - self.cum_at(lo);
        if z_a <= z_b { v } else { -v }
    }

    /// The cumulative volume at the first row of tile `t` (`t ≤ tiles_total`), computing the tiles
    /// before it in order if needed (a tile without material costs one addition per row).
    fn cum_start_of(&self, t: usize) -> f64 {
        let mut known = self.cum_start.lock().unwrap_or_else(|e| e.into_inner());
        while known.len() <= t {
            let u = known.len() - 1;
            let mut acc = known[u];
            let (_, rows) = self.tile_rows(u);
            if self.has_material(u) {
                let tile = self.tile(u);
                let area = tile.row_area(&self.belt_row);
                for r in 1..rows {
                    acc += 0.5 * (area[r - 1] + area[r]) * GRID_MM;
                }
            } else {
                let a = self.empty_row_area;
                for _ in 1..rows {
                    acc += 0.5 * (a + a) * GRID_MM;
                }
            }
            known.push(acc);
        }
        known[t]
    }

    fn cum_at(&self, z: f64) -> f64 {
        if self.nz < 2 {
            return 0.0;
        }
        let f = ((z - self.z0) / GRID_MM).clamp(0.0, (self.nz - 1) as f64);
        let r = (f as usize).min(self.nz - 2);
        let t = f - r as f64;
        let ti = r / TILE_ROWS;
        let mut acc = self.cum_start_of(ti);
        let tile = self.tile(ti);
        let area = tile.row_area(&self.belt_row);
        let local = r - ti * TILE_ROWS;
        for j in 1..=local {
            acc += 0.5 * (area[j - 1] + area[j]) * GRID_MM;
        }
        // Area is linear between rows: integrate the partial trapezoid.
        let a0 = area[local];
        let a1 = area[local + 1];
        acc + GRID_MM * (a0 * t + 0.5 * (a1 - a0) * t * t)
    }

    /// Repetition 0's particles (surface particles and scatter), in belt coordinates: all of them
    /// when the material does not repeat.
    pub fn particles(&self) -> &[Particle] {
        &self.first.particles
    }

    /// Repetition 0's heaps, in belt coordinates.
    pub fn heaps(&self) -> &[PlacedHeap] {
        &self.first.layout.heaps
    }
}

/// Tiles of a [`HeightField`] held for a run of reads (one frame's profile and occlusion); a read
/// outside them goes to the field's cache.
pub struct FieldView<'a> {
    field: &'a HeightField,
    first: usize,
    tiles: Vec<Arc<Tile>>,
}

impl FieldView<'_> {
    #[inline]
    fn with_tile<R>(&self, t: usize, f: impl FnOnce(&Tile) -> R) -> R {
        match t.checked_sub(self.first).and_then(|i| self.tiles.get(i)) {
            Some(tile) => f(tile),
            None => f(&self.field.tile(t)),
        }
    }

    /// The surface height at `(x, z)`, bilinear; outside the grid the empty belt.
    #[inline]
    pub fn height_at(&self, x: f64, z: f64) -> f64 {
        let g = self.field;
        let fx = (x - g.x0) / GRID_MM;
        let fz = (z - g.z0) / GRID_MM;
        if !(fx >= 0.0 && fz >= 0.0) {
            return g.belt.y(x);
        }
        let (ix, iz) = (fx as usize, fz as usize);
        if ix + 1 >= g.nx || iz + 1 >= g.nz {
            return g.belt.y(x);
        }
        let (tx, tz) = (fx - ix as f64, fz - iz as f64);
        let t = iz / TILE_ROWS;
        let nx = g.nx;
        self.with_tile(t, |tile| {
            let i = (iz - t * TILE_ROWS) * nx + ix;
            let c = &tile.cells;
            let q00 = f64::from(c[i]);
            let q01 = f64::from(c[i + 1]);
            let q10 = f64::from(c[i + nx]);
            let q11 = f64::from(c[i + nx + 1]);
            let top = q00 + (q01 - q00) * tx;
            let bottom = q10 + (q11 - q10) * tx;
            (top + (bottom - top) * tz) * QUANTUM_MM
        })
    }

    /// Max material thickness (above the empty belt) over belt coordinates `[z_a, z_b]` (whole block
    /// rows), mm.
    pub fn max_between(&self, z_a: f64, z_b: f64) -> f64 {
        let g = self.field;
        let (lo, hi) = if z_a <= z_b { (z_a, z_b) } else { (z_b, z_a) };
        let size = GRID_MM * BLOCK as f64;
        let b0 = ((lo - g.z0) / size).floor().max(0.0) as usize;
        let b1 = ((hi - g.z0) / size).floor().max(0.0) as usize;
        let b1 = b1.min(g.nbz - 1);
        if b0 > b1 {
            return 0.0;
        }
        let per_tile = TILE_ROWS / BLOCK;
        let mut m = 0.0f32;
        let mut b = b0;
        while b <= b1 {
            let t = b / per_tile;
            let end = ((t + 1) * per_tile - 1).min(b1);
            m = self.with_tile(t, |tile| {
                tile.row_max[b - t * per_tile..=end - t * per_tile]
                    .iter()
                    .copied()
                    .fold(m, f32::max)
            });
            b = end + 1;
        }
        m as f64
    }

    /// Max material thickness over the block holding `(x, z)`, or `None` outside the grid (empty belt
    /// there).
    #[inline]
    pub fn block_max_at(&self, x: f64, z: f64) -> Option<f64> {
        let g = self.field;
        let fx = (x - g.x0) / (GRID_MM * BLOCK as f64);
        let fz = (z - g.z0) / (GRID_MM * BLOCK as f64);
        if !(fx >= 0.0 && fz >= 0.0) {
            return None;
        }
        let (bx, bz) = (fx as usize, fz as usize);
        if bx >= g.nbx || bz >= g.nbz {
            return None;
        }
        let per_tile = TILE_ROWS / BLOCK;
        let t = bz / per_tile;
        Some(self.with_tile(t, |tile| {
            f64::from(tile.block_max[(bz - t * per_tile) * g.nbx + bx])
        }))
    }

    /// The highest surface point over the tiles held (a bound for the stretch they cover), mm.
    pub fn max_height(&self) -> f64 {
        self.tiles
            .iter()
            .map(|t| t.max_height)
            .fold(self.field.empty_max, f64::max)
    }
}

const _: () = assert!(TILE_ROWS.is_multiple_of(BLOCK));
