//! The belt and the material on it: the surface height field `y(x, z)` in belt coordinates.
//!
//! `z` here is the belt coordinate: the material at `z` crosses the laser plane when the belt has
//! travelled `z` since frame 0, so frame `k` sees the cross-section `y(x, z_k)`. The surface is
//! rasterised once, at construction, on a 1 mm grid (heights stored in 1/100 mm), and read
//! bilinearly; that grid *is* the ground truth, so the truth volume, the truth profiles and the
//! rendered line all come from the same surface.

use super::SimError;
use super::config::{BedConfig, MaterialConfig, SceneConfig};
use super::rng::Rng;

/// Grid spacing of the height field, mm.
pub const GRID_MM: f64 = 1.0;
/// Height quantum of the stored grid, mm.
const QUANTUM_MM: f64 = 0.01;
/// Largest surface height the grid can hold, mm.
pub const MAX_HEIGHT_MM: f64 = 650.0;
/// Side of the blocks of the max-pooled grid used to skip empty space when ray marching, in cells.
pub const BLOCK: usize = 16;
/// Most grid cells the simulator will allocate (2 bytes each).
const MAX_CELLS: usize = 160_000_000;
/// Free belt beyond each belt edge covered by the grid, mm.
const EDGE_MARGIN_MM: f64 = 40.0;

/// The empty belt's cross-section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeltProfile {
    /// Half the centre roll length (flat belt: half the belt width), mm.
    pub half_flat: f64,
    /// tan(trough angle).
    pub slope: f64,
    /// Horizontal half-extent of the belt (edge at ±), mm.
    pub half_extent: f64,
}

impl BeltProfile {
    pub fn new(width: f64, trough_deg: f64, centre_roll: f64) -> BeltProfile {
        if trough_deg <= 0.0 {
            return BeltProfile {
                half_flat: width / 2.0,
                slope: 0.0,
                half_extent: width / 2.0,
            };
        }
        let a = trough_deg.to_radians();
        let wing = (width - centre_roll) / 2.0;
        BeltProfile {
            half_flat: centre_roll / 2.0,
            slope: a.tan(),
            half_extent: centre_roll / 2.0 + wing * a.cos(),
        }
    }

    /// Height of the empty belt surface at `x` (0 on the centre roll).
    #[inline]
    pub fn y(&self, x: f64) -> f64 {
        let ax = x.abs().min(self.half_extent);
        if ax <= self.half_flat {
            0.0
        } else {
            (ax - self.half_flat) * self.slope
        }
    }
}

/// One particle: an ellipsoid, semi-axes `a` (across, before rotation), `b` (along), `c` (up),
/// rotated by `angle` about the vertical, centred at `(x, y, z)`, sheared onto its base plane's
/// tilt; only its top half shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub angle: f64,
    /// Slope of the particle's base plane across (`dy/dx`) and along (`dy/dz`): a particle lying on
    /// a slope is tilted with it (0 on a flat belt).
    pub tilt_x: f64,
    pub tilt_z: f64,
}

impl Particle {
    /// Volume of the part above `y = centre height`: the upper half-ellipsoid, `2/3 π a b c`.
    pub fn half_volume(&self) -> f64 {
        2.0 / 3.0 * std::f64::consts::PI * self.a * self.b * self.c
    }
}

/// One heap as placed: centre, semi-axes and exponent (`y = h (1 - r²)^p`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedHeap {
    pub x: f64,
    pub z: f64,
    pub a: f64,
    pub c: f64,
    pub height: f64,
    pub exponent: f64,
}

impl PlacedHeap {
    /// `π a c h / (p + 1)`, mm³.
    pub fn volume(&self) -> f64 {
        std::f64::consts::PI * self.a * self.c * self.height / (self.exponent + 1.0)
    }
}

/// The rasterised surface.
#[derive(Clone)]
pub struct HeightField {
    pub belt: BeltProfile,
    /// x of grid column 0, mm.
    pub x0: f64,
    /// z of grid row 0, mm.
    pub z0: f64,
    pub nx: usize,
    pub nz: usize,
    /// Heights in 1/100 mm, row-major by z (each row one cross-section).
    cells: Vec<u16>,
    /// Max material thickness above the empty belt (mm) over each BLOCK×BLOCK block, node-inclusive,
    /// for ray marching.
    block_max: Vec<f32>,
    /// Max material thickness over each row of blocks (all x), mm.
    row_max: Vec<f32>,
    pub nbx: usize,
    pub nbz: usize,
    /// Cumulative volume above the belt from row 0 to row i, mm³ (trapezoid along z).
    cum_volume: Vec<f64>,
    /// Highest surface point, mm.
    pub max_height: f64,
    pub particles: Vec<Particle>,
    pub heaps: Vec<PlacedHeap>,
}

impl std::fmt::Debug for HeightField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeightField")
            .field("belt", &self.belt)
            .field("x0", &self.x0)
            .field("z0", &self.z0)
            .field("nx", &self.nx)
            .field("nz", &self.nz)
            .field("max_height", &self.max_height)
            .field("particles", &self.particles.len())
            .field("heaps", &self.heaps)
            .finish_non_exhaustive()
    }
}

impl HeightField {
    /// Rasterises the scene's material over belt coordinates `[z_lo, z_hi]`.
    pub fn build(cfg: &SceneConfig, seed: u64, z_lo: f64, z_hi: f64) -> Result<Self, SimError> {
        let belt = BeltProfile::new(
            cfg.belt.width_mm,
            cfg.belt.trough_angle_deg,
            cfg.belt.centre_roll_mm,
        );
        let x0 = -(belt.half_extent + EDGE_MARGIN_MM).ceil();
        let nx = (2.0 * -x0 / GRID_MM).round() as usize + 1;
        let z0 = (z_lo / GRID_MM).floor() * GRID_MM;
        let nz = ((z_hi - z0) / GRID_MM).ceil() as usize + 2;
        if nx.saturating_mul(nz) > MAX_CELLS {
            return Err(SimError::TooLarge(format!(
                "the scene spans {:.1} m of belt, the height field would need {} M cells (at most {} M): use fewer frames or a lower speed",
                (z_hi - z_lo) / 1000.0,
                nx * nz / 1_000_000,
                MAX_CELLS / 1_000_000
            )));
        }
        // Work in f32 while placing, quantise at the end.
        let belt_row: Vec<f32> = (0..nx)
            .map(|i| belt.y(x0 + i as f64 * GRID_MM) as f32)
            .collect();
        let mut grid = Raster {
            x0,
            z0,
            nx,
            nz,
            h: Vec::with_capacity(nx * nz),
            belt,
        };
        for _ in 0..nz {
            grid.h.extend_from_slice(&belt_row);
        }
        let mat = &cfg.material;
        let mut heaps = Vec::new();
        let mut particles = Vec::new();
        let mut surface_sites: Vec<(f64, f64)> = Vec::new();
        let mean_d = 0.5 * (mat.particle_min_mm + mat.particle_max_mm);
        let mut rng = Rng::stream(seed, 0x5CE4E, 0);

        for (bi, bed) in mat.beds.iter().enumerate() {
            let mut brng = Rng::stream(seed, 0xBED, bi as u64);
            grid.bed(bed, cfg, &mut brng);
            let width = bed.width_fraction * cfg.belt.width_mm;
            let n = (mat.surface_particles * bed.length_mm * width / (mean_d * mean_d)) as usize;
            for _ in 0..n {
                let z = bed.start_mm + brng.f64() * bed.length_mm;
                let x = bed.x_offset_mm + (brng.f64() - 0.5) * width;
                surface_sites.push((x, z));
            }
        }
        for (hi, hc) in mat.heaps.iter().enumerate() {
            let mut hrng = Rng::stream(seed, 0x4EA9, hi as u64);
            for j in 0..hc.count {
                let a = hc.width_mm / 2.0;
                let volume = hc.mass_kg / mat.bulk_density_kg_m3 * 1e9;
                let c =
                    volume * (hc.shape_exponent + 1.0) / (std::f64::consts::PI * a * hc.height_mm);
                let jitter = if hc.x_jitter_mm > 0.0 {
                    hrng.range(-hc.x_jitter_mm, hc.x_jitter_mm)
                } else {
                    0.0
                };
                let heap = PlacedHeap {
                    x: hc.x_mm + jitter,
                    z: hc.z_mm + j as f64 * hc.spacing_mm,
                    a,
                    c,
                    height: hc.height_mm,
                    exponent: hc.shape_exponent,
                };
                grid.heap(&heap);
                let n = (mat.surface_particles * std::f64::consts::PI * a * c / (mean_d * mean_d))
                    as usize;
                for _ in 0..n {
                    // Uniform in the ellipse.
                    let r = hrng.f64().sqrt();
                    let t = hrng.f64() * std::f64::consts::TAU;
                    surface_sites.push((heap.x + a * r * t.cos(), heap.z + c * r * t.sin()));
                }
                heaps.push(heap);
            }
        }
        // Surface particles sit on the surface of beds and heaps, partly embedded.
        let (dmin, dmax) = (mat.particle_min_mm, mat.particle_max_mm);
        let mut placed: Vec<Particle> = Vec::with_capacity(surface_sites.len());
        for &(x, z) in &surface_sites {
            let d = rng.range(dmin, dmax.max(dmin + 1e-9));
            let a = 0.5 * d * rng.range(0.8, 1.2);
            let b = 0.5 * d * rng.range(0.8, 1.2);
            let c = 0.5 * d * mat.particle_flatness * rng.range(0.85, 1.15);
            let angle = rng.f64() * std::f64::consts::PI;
            let embed = rng.range(0.25, 0.65);
            let base = grid.at(x, z);
            if base.is_nan() || base - belt.y(x) < 0.5 * c {
                continue; // off the grid, or too thin a layer to hold a particle
            }
            let slope = |d1: f64, d2: f64, dx: f64, dz: f64| -> f64 {
                let (h1, h2) = (
                    grid.at(x + d1 * dx, z + d1 * dz),
                    grid.at(x + d2 * dx, z + d2 * dz),
                );
                if h1.is_nan() || h2.is_nan() {
                    0.0
                } else {
                    ((h2 - h1) / (d2 - d1)).clamp(-1.5, 1.5)
                }
            };
            placed.push(Particle {
                x,
                y: base - embed * c,
                z,
                a,
                b,
                c,
                angle,
                tilt_x: slope(-3.0, 3.0, 1.0, 0.0),
                tilt_z: slope(-3.0, 3.0, 0.0, 1.0),
            });
        }
        for (si, sc) in mat.scatter.iter().enumerate() {
            let mut srng = Rng::stream(seed, 0x5CA7, si as u64);
            let ncx = (sc.width_mm / sc.spacing_mm).floor().max(1.0) as usize;
            let ncz = (sc.length_mm / sc.spacing_mm).floor().max(1.0) as usize;
            for iz in 0..ncz {
                for ix in 0..ncx {
                    let fill = srng.f64();
                    let d = srng.range(dmin, dmax.max(dmin + 1e-9));
                    let a = 0.5 * d * srng.range(0.85, 1.0);
                    let b = 0.5 * d * srng.range(0.85, 1.0);
                    let c = 0.5 * d * mat.particle_flatness * srng.range(0.85, 1.15);
                    let angle = srng.f64() * std::f64::consts::PI;
                    let room = (0.5 * sc.spacing_mm - a.max(b)).max(0.0);
                    let jx = srng.range(-room, room);
                    let jz = srng.range(-room, room);
                    if fill >= sc.fill {
                        continue;
                    }
                    let x = sc.x_offset_mm - 0.5 * ncx as f64 * sc.spacing_mm
                        + (ix as f64 + 0.5) * sc.spacing_mm
                        + jx;
                    let z = sc.start_mm + (iz as f64 + 0.5) * sc.spacing_mm + jz;
                    placed.push(Particle {
                        x,
                        y: belt.y(x),
                        z,
                        a,
                        b,
                        c,
                        angle,
                        tilt_x: 0.0,
                        tilt_z: 0.0,
                    });
                }
            }
        }
        for p in &placed {
            grid.particle(p);
        }
        particles.extend(placed);
        Ok(HeightField::from_raster(grid, particles, heaps))
    }

    fn from_raster(grid: Raster, particles: Vec<Particle>, heaps: Vec<PlacedHeap>) -> Self {
        let Raster {
            x0,
            z0,
            nx,
            nz,
            h,
            belt,
        } = grid;
        let cells: Vec<u16> = h
            .iter()
            .map(|&y| (f64::from(y).clamp(0.0, MAX_HEIGHT_MM) / QUANTUM_MM).round() as u16)
            .collect();
        let belt_row: Vec<f64> = (0..nx).map(|i| belt.y(x0 + i as f64 * GRID_MM)).collect();
        let mut row_area = Vec::with_capacity(nz);
        let mut max_height = 0.0f64;
        for r in 0..nz {
            let row = &cells[r * nx..(r + 1) * nx];
            let mut area = 0.0;
            for (i, &q) in row.iter().enumerate() {
                let y = f64::from(q) * QUANTUM_MM;
                max_height = max_height.max(y);
                let above = y - belt_row[i];
                // Trapezoid along x: the end nodes count half.
                let w = if i == 0 || i + 1 == nx { 0.5 } else { 1.0 };
                area += w * above;
            }
            row_area.push(area * GRID_MM);
        }
        let mut cum_volume = Vec::with_capacity(nz);
        let mut acc = 0.0;
        for r in 0..nz {
            if r > 0 {
                acc += 0.5 * (row_area[r - 1] + row_area[r]) * GRID_MM;
            }
            cum_volume.push(acc);
        }
        let nbx = (nx - 1).div_ceil(BLOCK).max(1);
        let nbz = (nz - 1).div_ceil(BLOCK).max(1);
        // Material thickness (above the empty belt) per node, maxed per block.
        let belt_q: Vec<f64> = belt_row.iter().map(|b| b / QUANTUM_MM).collect();
        let mut block_max = vec![0.0f32; nbx * nbz];
        for bz in 0..nbz {
            let r1 = ((bz + 1) * BLOCK).min(nz - 1);
            for bx in 0..nbx {
                let c1 = ((bx + 1) * BLOCK).min(nx - 1);
                let mut m = 0.0f64;
                for r in bz * BLOCK..=r1 {
                    let row = &cells[r * nx..];
                    for c in bx * BLOCK..=c1 {
                        m = m.max(f64::from(row[c]) - belt_q[c]);
                    }
                }
                block_max[bz * nbx + bx] = (m * QUANTUM_MM) as f32 + 0.02;
            }
        }
        let row_max = block_max
            .chunks_exact(nbx)
            .map(|r| r.iter().copied().fold(0.0f32, f32::max))
            .collect();
        HeightField {
            belt,
            x0,
            z0,
            nx,
            nz,
            cells,
            block_max,
            row_max,
            nbx,
            nbz,
            cum_volume,
            max_height,
            particles,
            heaps,
        }
    }

    /// The surface height at `(x, z)`, bilinear; outside the grid the empty belt.
    #[inline]
    pub fn height_at(&self, x: f64, z: f64) -> f64 {
        let fx = (x - self.x0) / GRID_MM;
        let fz = (z - self.z0) / GRID_MM;
        if !(fx >= 0.0 && fz >= 0.0) {
            return self.belt.y(x);
        }
        let (ix, iz) = (fx as usize, fz as usize);
        if ix + 1 >= self.nx || iz + 1 >= self.nz {
            return self.belt.y(x);
        }
        let (tx, tz) = (fx - ix as f64, fz - iz as f64);
        let i = iz * self.nx + ix;
        let c = &self.cells;
        let q00 = f64::from(c[i]);
        let q01 = f64::from(c[i + 1]);
        let q10 = f64::from(c[i + self.nx]);
        let q11 = f64::from(c[i + self.nx + 1]);
        let top = q00 + (q01 - q00) * tx;
        let bottom = q10 + (q11 - q10) * tx;
        (top + (bottom - top) * tz) * QUANTUM_MM
    }

    /// Max material thickness (above the empty belt) over belt coordinates `[z_a, z_b]` (whole block
    /// rows), mm.
    pub fn max_between(&self, z_a: f64, z_b: f64) -> f64 {
        let (lo, hi) = if z_a <= z_b { (z_a, z_b) } else { (z_b, z_a) };
        let size = GRID_MM * BLOCK as f64;
        let b0 = ((lo - self.z0) / size).floor().max(0.0) as usize;
        let b1 = ((hi - self.z0) / size).floor().max(0.0) as usize;
        let b1 = b1.min(self.nbz - 1);
        if b0 > b1 {
            return 0.0;
        }
        self.row_max[b0..=b1].iter().copied().fold(0.0f32, f32::max) as f64
    }

    /// Max material thickness over the block holding `(x, z)`, or `None` outside the grid (empty belt
    /// there).
    #[inline]
    pub fn block_max_at(&self, x: f64, z: f64) -> Option<f64> {
        let fx = (x - self.x0) / (GRID_MM * BLOCK as f64);
        let fz = (z - self.z0) / (GRID_MM * BLOCK as f64);
        if !(fx >= 0.0 && fz >= 0.0) {
            return None;
        }
        let (bx, bz) = (fx as usize, fz as usize);
        if bx >= self.nbx || bz >= self.nbz {
            return None;
        }
        Some(f64::from(self.block_max[bz * self.nbx + bx]))
    }

    /// Volume above the empty belt between belt coordinates `z_a` and `z_b`, mm³ (exact for the
    /// bilinear surface along z, trapezoid across).
    pub fn volume_between(&self, z_a: f64, z_b: f64) -> f64 {
        let (lo, hi) = if z_a <= z_b { (z_a, z_b) } else { (z_b, z_a) };
        let v = self.cum_at(hi) - self.cum_at(lo);
        if z_a <= z_b { v } else { -v }
    }

    fn cum_at(&self, z: f64) -> f64 {
        let f = ((z - self.z0) / GRID_MM).clamp(0.0, (self.nz - 1) as f64);
        let r = (f as usize).min(self.nz.saturating_sub(2));
        let t = f - r as f64;
        if self.nz < 2 {
            return 0.0;
        }
        // Area is linear between rows: integrate the partial trapezoid.
        let a0 = self.row_area(r);
        let a1 = self.row_area(r + 1);
        self.cum_volume[r] + GRID_MM * (a0 * t + 0.5 * (a1 - a0) * t * t)
    }

    fn row_area(&self, r: usize) -> f64 {
        // Recovered from the cumulative sums would lose precision; recompute (rarely called).
        let row = &self.cells[r * self.nx..(r + 1) * self.nx];
        let mut area = 0.0;
        for (i, &q) in row.iter().enumerate() {
            let x = self.x0 + i as f64 * GRID_MM;
            let w = if i == 0 || i + 1 == self.nx { 0.5 } else { 1.0 };
            area += w * (f64::from(q) * QUANTUM_MM - self.belt.y(x));
        }
        area * GRID_MM
    }

    /// z range covered by the grid.
    pub fn z_range(&self) -> (f64, f64) {
        (self.z0, self.z0 + (self.nz - 1) as f64 * GRID_MM)
    }
}

/// The f32 working grid while placing material.
struct Raster {
    x0: f64,
    z0: f64,
    nx: usize,
    nz: usize,
    h: Vec<f32>,
    belt: BeltProfile,
}

impl Raster {
    fn col(&self, x: f64) -> f64 {
        (x - self.x0) / GRID_MM
    }
    fn row(&self, z: f64) -> f64 {
        (z - self.z0) / GRID_MM
    }

    /// Index ranges of the nodes within `[x - rx, x + rx] × [z - rz, z + rz]`, clipped to the belt.
    fn bbox(&self, x: f64, z: f64, rx: f64, rz: f64) -> Option<(usize, usize, usize, usize)> {
        let he = self.belt.half_extent;
        let c0 = self.col((x - rx).max(-he)).ceil().max(0.0);
        let c1 = self.col((x + rx).min(he)).floor().min((self.nx - 1) as f64);
        let r0 = self.row(z - rz).ceil().max(0.0);
        let r1 = self.row(z + rz).floor().min((self.nz - 1) as f64);
        (c0 <= c1 && r0 <= r1).then_some((c0 as usize, c1 as usize, r0 as usize, r1 as usize))
    }

    fn at(&self, x: f64, z: f64) -> f64 {
        let (c, r) = (self.col(x).round(), self.row(z).round());
        if c < 0.0 || r < 0.0 || c >= self.nx as f64 || r >= self.nz as f64 {
            return f64::NAN;
        }
        f64::from(self.h[r as usize * self.nx + c as usize])
    }

    fn heap(&mut self, hp: &PlacedHeap) {
        let Some((c0, c1, r0, r1)) = self.bbox(hp.x, hp.z, hp.a, hp.c) else {
            return;
        };
        for r in r0..=r1 {
            let dz = (self.z0 + r as f64 * GRID_MM - hp.z) / hp.c;
            for c in c0..=c1 {
                let dx = (self.x0 + c as f64 * GRID_MM - hp.x) / hp.a;
                let q = dx * dx + dz * dz;
                if q < 1.0 {
                    let y = (hp.height * (1.0 - q).powf(hp.exponent)) as f32;
                    let cell = &mut self.h[r * self.nx + c];
                    *cell = cell.max(y);
                }
            }
        }
    }

    fn bed(&mut self, bed: &BedConfig, cfg: &SceneConfig, rng: &mut Rng) {
        let mat: &MaterialConfig = &cfg.material;
        let half = 0.5 * bed.width_fraction * cfg.belt.width_mm;
        // Slow load variation: three sines with random wavelengths (0.7–3 m) and phases.
        let waves: Vec<(f64, f64)> = (0..3)
            .map(|_| {
                (
                    std::f64::consts::TAU / rng.range(700.0, 3000.0),
                    rng.f64() * std::f64::consts::TAU,
                )
            })
            .collect();
        // Area above the belt of the parabola of peak height h: tabulated, then inverted.
        let xs: Vec<f64> = (0..self.nx).map(|i| self.x0 + i as f64 * GRID_MM).collect();
        let top = |h: f64, x: f64| -> f64 {
            let u = (x - bed.x_offset_mm) / half;
            h * (1.0 - u * u)
        };
        let area_of = |h: f64| -> f64 {
            xs.iter()
                .filter(|x| x.abs() <= self.belt.half_extent)
                .map(|&x| (top(h, x) - self.belt.y(x)).max(0.0))
                .sum::<f64>()
                * GRID_MM
        };
        let table: Vec<(f64, f64)> = (0..=1200)
            .map(|i| {
                let h = i as f64 * 0.5;
                (area_of(h), h)
            })
            .collect();
        let height_for = |area: f64| -> f64 {
            if area <= 0.0 {
                return 0.0;
            }
            let i = table.partition_point(|&(a, _)| a < area);
            if i == 0 {
                return table[0].1;
            }
            if i >= table.len() {
                return table[table.len() - 1].1;
            }
            let (a0, h0) = table[i - 1];
            let (a1, h1) = table[i];
            h0 + (h1 - h0) * (area - a0) / (a1 - a0).max(1e-12)
        };
        let Some((c0, c1, r0, r1)) = self.bbox(
            bed.x_offset_mm,
            bed.start_mm + 0.5 * bed.length_mm,
            half,
            0.5 * bed.length_mm,
        ) else {
            return;
        };
        for r in r0..=r1 {
            let z = self.z0 + r as f64 * GRID_MM;
            let load = bed_load(bed, z, &waves);
            let h = height_for(load / mat.bulk_density_kg_m3 * 1e6);
            if h <= 0.0 {
                continue;
            }
            let row = &mut self.h[r * self.nx..(r + 1) * self.nx];
            for (cell, &x) in row[c0..=c1].iter_mut().zip(&xs[c0..=c1]) {
                *cell = cell.max(top(h, x) as f32);
            }
        }
    }

    fn particle(&mut self, p: &Particle) {
        let rmax = p.a.max(p.b);
        let Some((c0, c1, r0, r1)) = self.bbox(p.x, p.z, rmax, rmax) else {
            return;
        };
        let (s, co) = p.angle.sin_cos();
        for r in r0..=r1 {
            let dz = self.z0 + r as f64 * GRID_MM - p.z;
            for c in c0..=c1 {
                let dx = self.x0 + c as f64 * GRID_MM - p.x;
                let lx = (co * dx + s * dz) / p.a;
                let lz = (-s * dx + co * dz) / p.b;
                let q = lx * lx + lz * lz;
                if q < 1.0 {
                    let y = (p.y + p.tilt_x * dx + p.tilt_z * dz + p.c * (1.0 - q).sqrt()) as f32;
                    let cell = &mut self.h[r * self.nx + c];
                    *cell = cell.max(y);
                }
            }
        }
    }
}

/// The load of a bed at belt coordinate `z`, kg/m: tapered ends, slow variation.
pub fn bed_load(bed: &BedConfig, z: f64, waves: &[(f64, f64)]) -> f64 {
    let t = z - bed.start_mm;
    if t < 0.0 || t > bed.length_mm {
        return 0.0;
    }
    let ramp = |d: f64| -> f64 {
        if bed.taper_mm <= 0.0 {
            return 1.0;
        }
        let u = (d / bed.taper_mm).clamp(0.0, 1.0);
        u * u * (3.0 - 2.0 * u)
    };
    let taper = ramp(t).min(ramp(bed.length_mm - t));
    let wave = if waves.is_empty() {
        0.0
    } else {
        waves.iter().map(|(k, ph)| (k * z + ph).sin()).sum::<f64>() / waves.len() as f64
    };
    bed.load_kg_m * taper * (1.0 + bed.load_variation * wave)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn troughed_belt_is_lowest_at_the_centre_and_keeps_its_width() {
        let b = BeltProfile::new(800.0, 30.0, 315.0);
        assert_eq!(b.y(0.0), 0.0);
        assert_eq!(b.y(150.0), 0.0);
        assert!(b.y(300.0) > 0.0);
        let wing = (b.half_extent - b.half_flat) / 30f64.to_radians().cos();
        assert!((2.0 * b.half_flat + 2.0 * wing - 800.0).abs() < 1e-9);
        let flat = BeltProfile::new(800.0, 0.0, 315.0);
        assert_eq!(flat.y(399.0), 0.0);
        assert_eq!(flat.half_extent, 400.0);
    }

    #[test]
    fn bed_load_tapers_to_zero_at_both_ends() {
        let bed = BedConfig {
            start_mm: 0.0,
            length_mm: 1000.0,
            load_kg_m: 50.0,
            load_variation: 0.0,
            taper_mm: 200.0,
            ..Default::default()
        };
        assert_eq!(bed_load(&bed, 0.0, &[]), 0.0);
        assert_eq!(bed_load(&bed, 500.0, &[]), 50.0);
        assert!(bed_load(&bed, 999.9, &[]) < 0.1);
        assert_eq!(bed_load(&bed, 1200.0, &[]), 0.0);
    }
}
