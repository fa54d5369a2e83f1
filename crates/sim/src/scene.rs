//! The belt and the material on it: the surface height field `y(x, z)` in belt coordinates.
//!
//! `z` here is the belt coordinate: the material at `z` crosses the laser plane when the belt has
//! travelled `z` since frame 0, so frame `k` sees the cross-section `y(x, z_k)`. The surface lives on a
//! 1 mm grid (heights stored in 1/100 mm) and is read bilinearly; that grid *is* the ground truth, so
//! the truth volume, the truth profiles and the rendered line all come from the same surface.
//!
//! This module places the material: [`Material`] turns the scene's beds, heaps and scatter into
//! objects (a [`Layout`] of beds and heaps, a [`Period`] of particles) and rasterises any band of grid
//! rows from them ([`Material::raster_rows`]). Nothing here depends on which rows were rasterised
//! before, so [`super::field::HeightField`] can build the grid in tiles along `z`, on demand, and drop
//! them again: memory is bounded however long the scene is.
//!
//! With `material.repeat_mm = P > 0` the pattern repeats: repetition `p` (`p = 0, 1, …`) is the
//! configured material shifted by `p·P` along the belt, with its own particles, heap jitter and load
//! waves drawn from `(seed, p)`. Repetition 0 is exactly the scene without repetition.

use super::config::{BedConfig, MaterialConfig, SceneConfig};
use super::rng::{Rng, mix64};

/// Grid spacing of the height field, mm.
pub const GRID_MM: f64 = 1.0;
/// Height quantum of the stored grid, mm.
pub const QUANTUM_MM: f64 = 0.01;
/// Largest surface height the grid can hold, mm.
pub const MAX_HEIGHT_MM: f64 = 650.0;
/// Side of the blocks of the max-pooled grid used to skip empty space when ray marching, in cells.
pub const BLOCK: usize = 16;
/// Free belt beyond each belt edge covered by the grid, mm.
pub const EDGE_MARGIN_MM: f64 = 40.0;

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

/// Distance (mm) from a surface site to the farthest node its particle can touch, at most: the
/// semi-axes of a particle are at most `0.6 × particle_max_mm`.
fn particle_reach(mat: &MaterialConfig) -> f64 {
    0.6 * mat.particle_max_mm + 2.0 * GRID_MM
}

/// Node index ranges of a box: columns `c0..=c1`, absolute rows `r0..=r1` (row `r` lies at
/// `z = r · GRID_MM`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct NodeBox {
    c0: usize,
    c1: usize,
    r0: i64,
    r1: i64,
}

/// A bed as placed in one repetition: its config (start shifted), load waves and node box.
#[derive(Debug, Clone)]
pub struct PlacedBed {
    /// Index into `material.beds` (its cross-section table).
    index: usize,
    pub bed: BedConfig,
    /// Slow load variation: `(wavenumber 1/mm, phase)` of three sines.
    pub waves: Vec<(f64, f64)>,
    nodes: Option<NodeBox>,
}

/// The beds and heaps of one repetition, and the sites of its surface particles.
#[derive(Debug, Clone, Default)]
pub struct Layout {
    pub beds: Vec<PlacedBed>,
    pub heaps: Vec<PlacedHeap>,
    heap_nodes: Vec<Option<NodeBox>>,
    sites: Vec<(f64, f64)>,
}

/// One repetition's objects: its layout and its particles (surface particles, then scatter).
#[derive(Debug, Clone, Default)]
pub struct Period {
    pub layout: Layout,
    pub particles: Vec<Particle>,
    particle_nodes: Vec<Option<NodeBox>>,
}

/// A bed's cross-section: peak height for a cross-section area, tabulated once per bed config.
#[derive(Debug, Clone)]
struct BedShape {
    /// Half the footprint width, mm.
    half: f64,
    /// `1 - u²`, `u = (x - x_offset) / half`, per grid column: the parabola of unit peak height.
    unit: Vec<f64>,
    /// (area above the belt mm², peak height mm), increasing.
    table: Vec<(f64, f64)>,
}

impl BedShape {
    fn new(bed: &BedConfig, belt_width: f64, belt: &BeltProfile, xs: &[f64]) -> BedShape {
        let half = 0.5 * bed.width_fraction * belt_width;
        let top = |h: f64, x: f64| -> f64 {
            let u = (x - bed.x_offset_mm) / half;
            h * (1.0 - u * u)
        };
        let area_of = |h: f64| -> f64 {
            xs.iter()
                .filter(|x| x.abs() <= belt.half_extent)
                .map(|&x| (top(h, x) - belt.y(x)).max(0.0))
                .sum::<f64>()
                * GRID_MM
        };
        let table = (0..=1200)
            .map(|i| {
                let h = i as f64 * 0.5;
                (area_of(h), h)
            })
            .collect();
        let unit = xs
            .iter()
            .map(|&x| {
                let u = (x - bed.x_offset_mm) / half;
                1.0 - u * u
            })
            .collect();
        BedShape { half, unit, table }
    }

    /// Area above the belt of the parabola of peak height h, inverted.
    fn height_for(&self, area: f64) -> f64 {
        let table = &self.table;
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
    }
}

/// The scene's material, prepared once: what every tile of the height field is rasterised from.
#[derive(Debug, Clone)]
pub struct Material {
    cfg: MaterialConfig,
    belt_width: f64,
    pub belt: BeltProfile,
    seed: u64,
    /// x of grid column 0 and the column count.
    pub x0: f64,
    pub nx: usize,
    xs: Vec<f64>,
    /// The empty belt per column, as the working raster holds it.
    pub belt_row: Vec<f32>,
    beds: Vec<BedShape>,
    /// Repetition period, mm (`None`: the material is placed once).
    repeat: Option<f64>,
    /// z-extent of one repetition's beds and heaps (what particles rest on), mm.
    macro_extent: Option<(f64, f64)>,
    /// z-extent of everything one repetition rasterises (particles included), mm.
    extent: Option<(f64, f64)>,
    /// The grid rows that exist (absolute row indices, inclusive).
    pub rows: (i64, i64),
}

/// The stream seed of repetition `p` (repetition 0 uses the scene's seed itself).
fn period_seed(seed: u64, p: u64) -> u64 {
    if p == 0 {
        seed
    } else {
        mix64(seed ^ mix64(0x9E9E_A7ED ^ p))
    }
}

fn union(a: Option<(f64, f64)>, lo: f64, hi: f64) -> Option<(f64, f64)> {
    Some(match a {
        None => (lo, hi),
        Some((a0, a1)) => (a0.min(lo), a1.max(hi)),
    })
}

impl Material {
    /// Prepares the material of `cfg` over the grid rows `rows` (absolute, inclusive).
    pub fn new(cfg: &SceneConfig, seed: u64, rows: (i64, i64)) -> Material {
        let belt = BeltProfile::new(
            cfg.belt.width_mm,
            cfg.belt.trough_angle_deg,
            cfg.belt.centre_roll_mm,
        );
        let x0 = -(belt.half_extent + EDGE_MARGIN_MM).ceil();
        let nx = (2.0 * -x0 / GRID_MM).round() as usize + 1;
        let xs: Vec<f64> = (0..nx).map(|i| x0 + i as f64 * GRID_MM).collect();
        let belt_row = xs.iter().map(|&x| belt.y(x) as f32).collect();
        let mat = &cfg.material;
        let beds = mat
            .beds
            .iter()
            .map(|b| BedShape::new(b, cfg.belt.width_mm, &belt, &xs))
            .collect();
        let mut macro_extent = None;
        for b in &mat.beds {
            macro_extent = union(macro_extent, b.start_mm, b.start_mm + b.length_mm);
        }
        for h in &mat.heaps {
            let c = heap_length(h, mat);
            let last = h.z_mm + (h.count.max(1) - 1) as f64 * h.spacing_mm;
            macro_extent = union(macro_extent, h.z_mm - c, last + c);
        }
        let reach = particle_reach(mat);
        let mut extent = macro_extent.map(|(a, b)| (a - reach, b + reach));
        for s in &mat.scatter {
            let ncz = (s.length_mm / s.spacing_mm).floor().max(1.0);
            extent = union(
                extent,
                s.start_mm - reach,
                s.start_mm + ncz * s.spacing_mm + reach,
            );
        }
        Material {
            cfg: mat.clone(),
            belt_width: cfg.belt.width_mm,
            belt,
            seed,
            x0,
            nx,
            xs,
            belt_row,
            beds,
            repeat: (mat.repeat_mm > 0.0).then_some(mat.repeat_mm),
            macro_extent,
            extent,
            rows,
        }
    }

    /// Whether the material repeats along the belt.
    pub fn repeats(&self) -> bool {
        self.repeat.is_some()
    }

    /// z-extent of repetition 0's material (particles included), mm; `None` without material.
    pub fn extent(&self) -> Option<(f64, f64)> {
        self.extent
    }

    fn offset(&self, p: u64) -> f64 {
        self.repeat.map_or(0.0, |r| p as f64 * r)
    }

    /// The repetitions whose `extent` (shifted) meets belt coordinates `[z_a, z_b]`.
    fn periods_meeting(
        &self,
        extent: Option<(f64, f64)>,
        z_a: f64,
        z_b: f64,
    ) -> Option<(u64, u64)> {
        let (lo, hi) = extent?;
        match self.repeat {
            None => (lo <= z_b && hi >= z_a).then_some((0, 0)),
            Some(period) => {
                let first = ((z_a - hi) / period).ceil().max(0.0);
                let last = ((z_b - lo) / period).floor();
                (last >= first).then_some((first as u64, last as u64))
            }
        }
    }

    /// The repetitions that rasterise anything into absolute grid rows `r0..=r1`.
    pub fn periods_in_rows(&self, r0: i64, r1: i64) -> Option<(u64, u64)> {
        self.periods_meeting(
            self.extent,
            r0 as f64 * GRID_MM - GRID_MM,
            r1 as f64 * GRID_MM + GRID_MM,
        )
    }

    /// Node box of `[x - rx, x + rx] × [z - rz, z + rz]`, clipped to the belt and the grid.
    fn bbox(&self, x: f64, z: f64, rx: f64, rz: f64) -> Option<NodeBox> {
        let he = self.belt.half_extent;
        let col = |x: f64| (x - self.x0) / GRID_MM;
        let c0 = col((x - rx).max(-he)).ceil().max(0.0);
        let c1 = col((x + rx).min(he)).floor().min((self.nx - 1) as f64);
        let r0 = ((z - rz) / GRID_MM).ceil().max(self.rows.0 as f64);
        let r1 = ((z + rz) / GRID_MM).floor().min(self.rows.1 as f64);
        (c0 <= c1 && r0 <= r1).then_some(NodeBox {
            c0: c0 as usize,
            c1: c1 as usize,
            r0: r0 as i64,
            r1: r1 as i64,
        })
    }

    /// The beds and heaps of repetition `p`, and its surface sites when `sites` (the random draws are
    /// the same either way, so the heaps are too). `reuse`: spare vectors to fill.
    pub fn layout(&self, p: u64, sites: bool, reuse: Option<Vec<(f64, f64)>>) -> Layout {
        let mat = &self.cfg;
        let seed = period_seed(self.seed, p);
        let offset = self.offset(p);
        let shift = |z: f64| if p == 0 { z } else { z + offset };
        let mean_d = 0.5 * (mat.particle_min_mm + mat.particle_max_mm);
        let mut layout = Layout::default();
        if let Some(mut v) = reuse {
            v.clear();
            layout.sites = v;
        }
        for (bi, bed) in mat.beds.iter().enumerate() {
            let mut brng = Rng::stream(seed, 0xBED, bi as u64);
            // Slow load variation: three sines with random wavelengths (0.7–3 m) and phases.
            let waves: Vec<(f64, f64)> = (0..3)
                .map(|_| {
                    (
                        std::f64::consts::TAU / brng.range(700.0, 3000.0),
                        brng.f64() * std::f64::consts::TAU,
                    )
                })
                .collect();
            let placed = BedConfig {
                start_mm: shift(bed.start_mm),
                ..bed.clone()
            };
            let width = bed.width_fraction * self.belt_width;
            let n = (mat.surface_particles * bed.length_mm * width / (mean_d * mean_d)) as usize;
            for _ in 0..n {
                let z = placed.start_mm + brng.f64() * bed.length_mm;
                let x = bed.x_offset_mm + (brng.f64() - 0.5) * width;
                if sites {
                    layout.sites.push((x, z));
                }
            }
            let nodes = self.bbox(
                placed.x_offset_mm,
                placed.start_mm + 0.5 * placed.length_mm,
                self.beds[bi].half,
                0.5 * placed.length_mm,
            );
            layout.beds.push(PlacedBed {
                index: bi,
                bed: placed,
                waves,
                nodes,
            });
        }
        for (hi, hc) in mat.heaps.iter().enumerate() {
            let mut hrng = Rng::stream(seed, 0x4EA9, hi as u64);
            for j in 0..hc.count {
                let a = hc.width_mm / 2.0;
                let c = heap_length(hc, mat);
                let jitter = if hc.x_jitter_mm > 0.0 {
                    hrng.range(-hc.x_jitter_mm, hc.x_jitter_mm)
                } else {
                    0.0
                };
                let heap = PlacedHeap {
                    x: hc.x_mm + jitter,
                    z: shift(hc.z_mm + j as f64 * hc.spacing_mm),
                    a,
                    c,
                    height: hc.height_mm,
                    exponent: hc.shape_exponent,
                };
                let n = (mat.surface_particles * std::f64::consts::PI * a * c / (mean_d * mean_d))
                    as usize;
                for _ in 0..n {
                    // Uniform in the ellipse.
                    let r = hrng.f64().sqrt();
                    let t = hrng.f64() * std::f64::consts::TAU;
                    if sites {
                        layout
                            .sites
                            .push((heap.x + a * r * t.cos(), heap.z + c * r * t.sin()));
                    }
                }
                layout
                    .heap_nodes
                    .push(self.bbox(heap.x, heap.z, heap.a, heap.c));
                layout.heaps.push(heap);
            }
        }
        layout
    }

    /// Repetition `p`'s particles: surface particles resting on the beds and heaps (of every
    /// repetition that reaches them), partly embedded, then the scatter on the bare belt.
    /// `reuse`: a period no longer needed, whose vectors are filled again (no allocation).
    pub fn period(&self, p: u64, reuse: Option<Period>) -> Period {
        let (sites, mut particles, mut particle_nodes) = match reuse {
            Some(old) => (Some(old.layout.sites), old.particles, old.particle_nodes),
            None => (None, Vec::new(), Vec::new()),
        };
        particles.clear();
        particle_nodes.clear();
        let layout = self.layout(p, true, sites);
        // Layouts of the repetitions the surface sites can rest on (the slope probes reach 3 mm).
        let mut near: Vec<Layout> = Vec::new();
        if let (Some(period), Some((lo, hi))) = (self.repeat, self.macro_extent) {
            let span = ((hi - lo + 4.0) / period).ceil() as u64;
            for q in p.saturating_sub(span)..=p + span {
                if q != p {
                    near.push(self.layout(q, false, None));
                }
            }
        }
        let surfaces: Vec<&Layout> = std::iter::once(&layout).chain(near.iter()).collect();
        let seed = period_seed(self.seed, p);
        particles.reserve(layout.sites.len());
        self.surface_particles(&surfaces, &layout.sites, seed, &mut particles);
        self.scatter_particles(p, seed, &mut particles);
        particle_nodes.extend(particles.iter().map(|p| {
            let r = p.a.max(p.b);
            self.bbox(p.x, p.z, r, r)
        }));
        Period {
            layout,
            particles,
            particle_nodes,
        }
    }

    /// A particle on each surface site, partly embedded in the beds-and-heaps surface under it and
    /// tilted with its slope; none where the layer is too thin to hold one.
    fn surface_particles(
        &self,
        surfaces: &[&Layout],
        sites: &[(f64, f64)],
        seed: u64,
        particles: &mut Vec<Particle>,
    ) {
        let mat = &self.cfg;
        let (dmin, dmax) = (mat.particle_min_mm, mat.particle_max_mm);
        let mut rng = Rng::stream(seed, 0x5CE4E, 0);
        let at = |x: f64, z: f64| self.macro_at(surfaces, x, z);
        for &(x, z) in sites {
            let d = rng.range(dmin, dmax.max(dmin + 1e-9));
            let a = 0.5 * d * rng.range(0.8, 1.2);
            let b = 0.5 * d * rng.range(0.8, 1.2);
            let c = 0.5 * d * mat.particle_flatness * rng.range(0.85, 1.15);
            let angle = rng.f64() * std::f64::consts::PI;
            let embed = rng.range(0.25, 0.65);
            let base = at(x, z);
            if base.is_nan() || base - self.belt.y(x) < 0.5 * c {
                continue; // off the grid, or too thin a layer to hold a particle
            }
            let slope = |d1: f64, d2: f64, dx: f64, dz: f64| -> f64 {
                let (h1, h2) = (at(x + d1 * dx, z + d1 * dz), at(x + d2 * dx, z + d2 * dz));
                if h1.is_nan() || h2.is_nan() {
                    0.0
                } else {
                    ((h2 - h1) / (d2 - d1)).clamp(-1.5, 1.5)
                }
            };
            particles.push(Particle {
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
    }

    /// Repetition `p`'s scatter: particles on the bare belt in a jittered grid, `fill` of the cells
    /// taken.
    fn scatter_particles(&self, p: u64, seed: u64, particles: &mut Vec<Particle>) {
        let mat = &self.cfg;
        let (dmin, dmax) = (mat.particle_min_mm, mat.particle_max_mm);
        let offset = self.offset(p);
        for (si, sc) in mat.scatter.iter().enumerate() {
            let mut srng = Rng::stream(seed, 0x5CA7, si as u64);
            let start = if p == 0 {
                sc.start_mm
            } else {
                sc.start_mm + offset
            };
            let ncx = (sc.width_mm / sc.spacing_mm).floor().max(1.0) as usize;
            let ncz = (sc.length_mm / sc.spacing_mm).floor().max(1.0) as usize;
            for iz in 0..ncz {
                for ix in 0..ncx {
                    // Every cell draws the same numbers, taken or not, so the pattern is the seed's.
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
                    let z = start + (iz as f64 + 0.5) * sc.spacing_mm + jz;
                    particles.push(Particle {
                        x,
                        y: self.belt.y(x),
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
    }

    /// The beds-and-heaps surface at the grid node nearest `(x, z)` (what a surface particle rests
    /// on), NaN off the grid.
    fn macro_at(&self, layouts: &[&Layout], x: f64, z: f64) -> f64 {
        let c = ((x - self.x0) / GRID_MM).round();
        let r = (z / GRID_MM).round();
        if !(c >= 0.0 && r >= self.rows.0 as f64 && c < self.nx as f64 && r <= self.rows.1 as f64) {
            return f64::NAN;
        }
        let (c, r) = (c as usize, r as i64);
        let inside = |b: &NodeBox| (b.c0..=b.c1).contains(&c) && (b.r0..=b.r1).contains(&r);
        let mut y = self.belt_row[c];
        for layout in layouts {
            for bed in &layout.beds {
                if bed.nodes.as_ref().is_some_and(inside) {
                    let h = self.bed_height(bed, r);
                    if h > 0.0 {
                        y = y.max((h * self.beds[bed.index].unit[c]) as f32);
                    }
                }
            }
            for (heap, nodes) in layout.heaps.iter().zip(&layout.heap_nodes) {
                if nodes.as_ref().is_some_and(inside)
                    && let Some(v) = heap_value(heap, self.xs[c], r as f64 * GRID_MM)
                {
                    y = y.max(v);
                }
            }
        }
        f64::from(y)
    }

    /// A bed's peak height on grid row `r`, mm.
    fn bed_height(&self, bed: &PlacedBed, r: i64) -> f64 {
        let load = bed_load(&bed.bed, r as f64 * GRID_MM, &bed.waves);
        self.beds[bed.index].height_for(load / self.cfg.bulk_density_kg_m3 * 1e6)
    }

    /// Rasterises the given repetitions into the stored heights `h` of absolute rows `r0..`
    /// (`h.len() / nx` rows, row-major, starting as the quantised empty belt). Every value is
    /// quantised as it is written: quantising is monotonic, so the maximum of the quantised values is
    /// the quantised maximum, and no full-precision raster is needed.
    pub fn raster_rows(&self, periods: &[&Period], r0: i64, h: &mut [u16]) {
        let nx = self.nx;
        let r1 = r0 + (h.len() / nx) as i64 - 1;
        let clip = |b: &Option<NodeBox>| -> Option<(NodeBox, i64, i64)> {
            let b = (*b)?;
            let (a, z) = (b.r0.max(r0), b.r1.min(r1));
            (a <= z).then_some((b, a, z))
        };
        for period in periods {
            for bed in &period.layout.beds {
                let Some((b, ra, rb)) = clip(&bed.nodes) else {
                    continue;
                };
                for r in ra..=rb {
                    let hh = self.bed_height(bed, r);
                    if hh <= 0.0 {
                        continue;
                    }
                    let row = &mut h[(r - r0) as usize * nx..][..nx];
                    let unit = &self.beds[bed.index].unit[b.c0..=b.c1];
                    for (cell, &w) in row[b.c0..=b.c1].iter_mut().zip(unit) {
                        *cell = (*cell).max(quantise((hh * w) as f32));
                    }
                }
            }
            for (heap, nodes) in period.layout.heaps.iter().zip(&period.layout.heap_nodes) {
                let Some((b, ra, rb)) = clip(nodes) else {
                    continue;
                };
                for r in ra..=rb {
                    let z = r as f64 * GRID_MM;
                    let row = &mut h[(r - r0) as usize * nx..][..nx];
                    for (cell, &x) in row[b.c0..=b.c1].iter_mut().zip(&self.xs[b.c0..=b.c1]) {
                        if let Some(y) = heap_value(heap, x, z) {
                            *cell = (*cell).max(quantise(y));
                        }
                    }
                }
            }
            for (p, nodes) in period.particles.iter().zip(&period.particle_nodes) {
                let Some((b, ra, rb)) = clip(nodes) else {
                    continue;
                };
                let (s, co) = p.angle.sin_cos();
                for r in ra..=rb {
                    let dz = r as f64 * GRID_MM - p.z;
                    let row = &mut h[(r - r0) as usize * nx..][..nx];
                    for (cell, &xc) in row[b.c0..=b.c1].iter_mut().zip(&self.xs[b.c0..=b.c1]) {
                        let dx = xc - p.x;
                        let lx = (co * dx + s * dz) / p.a;
                        let lz = (-s * dx + co * dz) / p.b;
                        let q = lx * lx + lz * lz;
                        if q < 1.0 {
                            let y = (p.y + p.tilt_x * dx + p.tilt_z * dz + p.c * (1.0 - q).sqrt())
                                as f32;
                            *cell = (*cell).max(quantise(y));
                        }
                    }
                }
            }
        }
    }
}

/// A surface height as the grid stores it: `(y.clamp(0, MAX_HEIGHT_MM) / QUANTUM_MM).round()` in
/// 1/100 mm, without the libm call: for `0 ≤ v < 2⁵²` the fraction `v - trunc(v)` is exact, so this
/// rounds half away from zero as `f64::round` does, to the bit. Monotonic in `y`.
#[inline]
pub fn quantise(y: f32) -> u16 {
    let v = f64::from(y).clamp(0.0, MAX_HEIGHT_MM) / QUANTUM_MM;
    let i = v as u32; // truncates; NaN → 0
    let up = u32::from(v - f64::from(i) >= 0.5);
    (i + up) as u16
}

/// A heap's length along the belt (semi-axis `c`) from its mass, mm.
fn heap_length(hc: &super::config::HeapConfig, mat: &MaterialConfig) -> f64 {
    let a = hc.width_mm / 2.0;
    let volume = hc.mass_kg / mat.bulk_density_kg_m3 * 1e9;
    volume * (hc.shape_exponent + 1.0) / (std::f64::consts::PI * a * hc.height_mm)
}

/// A heap's height at the node `(x, z)`, if the node lies on its footprint.
#[inline]
fn heap_value(hp: &PlacedHeap, x: f64, z: f64) -> Option<f32> {
    let dz = (z - hp.z) / hp.c;
    let dx = (x - hp.x) / hp.a;
    let q = dx * dx + dz * dz;
    (q < 1.0).then(|| (hp.height * (1.0 - q).powf(hp.exponent)) as f32)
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
