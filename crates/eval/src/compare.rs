//! The comparisons of a reconstruction with the simulator's truth, each a plain function of measured
//! and true data: rows ([`row_error`], in pixels [`row_error_px`], [`point_error`]), the mesh between rows against the floor the row
//! spacing sets ([`between_rows`]), the volume over a pass ([`VolumeError`]) and the mesh quality
//! ([`QualityShares`]). [`super::accuracy`] gathers them over a run.

use serde::Serialize;

use super::accuracy::EvalOptions;
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::cloud::{PlanePoint, Row, polyline_y_at};
use flowtwin_core::geometry::mesh::Surface;
use flowtwin_core::geometry::quality::MeshQuality;
use flowtwin_sim::{Simulator, TrueProfile};

/// A sum of squared errors and its count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SquaredError {
    pub sum_sq: f64,
    pub n: usize,
}

impl SquaredError {
    pub fn add(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.n += 1;
    }

    pub fn merge(&mut self, other: SquaredError) {
        self.sum_sq += other.sum_sq;
        self.n += other.n;
    }

    /// The root mean square; `None` without samples.
    pub fn rmse(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt())
    }
}

/// The squared error of a measured profile (points on the plane, any order; the polyline through them)
/// against the true profile: over the visible true samples inside the polyline's x-span whose height above
/// the empty belt exceeds `loaded_mm`. Empty for fewer than 2 points.
pub fn row_error(profile: &[PlanePoint], truth: &TrueProfile, loaded_mm: f64) -> SquaredError {
    row_error_by(profile, truth, loaded_mm, |_, y, t| Some(y - t))
}

/// [`row_error`] in the image: at each true sample, the distance (px) between the pixels where the
/// camera sees the measured and the true height, i.e. the centre line's error as the image stage made it.
pub fn row_error_px(
    profile: &[PlanePoint],
    truth: &TrueProfile,
    loaded_mm: f64,
    cal: &Calibration,
) -> SquaredError {
    row_error_by(profile, truth, loaded_mm, |x, y, t| {
        let (a, b) = (cal.plane_to_pixel(x, y)?, cal.plane_to_pixel(x, t)?);
        Some((a.0 - b.0).hypot(a.1 - b.1))
    })
}

/// The squared `error(x, measured y, true y)` over the samples [`row_error`] counts.
fn row_error_by(
    profile: &[PlanePoint],
    truth: &TrueProfile,
    loaded_mm: f64,
    error: impl Fn(f64, f64, f64) -> Option<f64>,
) -> SquaredError {
    let row = Row::new(truth.z_mm, profile.to_vec());
    let mut e = SquaredError::default();
    let (Some(first), Some(last)) = (row.points.first(), row.points.last()) else {
        return e;
    };
    if row.len() < 2 {
        return e;
    }
    for i in 0..truth.len() {
        let x = truth.x_mm(i);
        if x < first.x
            || x > last.x
            || !truth.visible.get(i).copied().unwrap_or(false)
            || truth.y_mm[i] - truth.belt_y_mm.get(i).copied().unwrap_or(0.0) <= loaded_mm
        {
            continue;
        }
        if let Some(d) = polyline_y_at(&row.points, x).and_then(|y| error(x, y, truth.y_mm[i])) {
            e.add(d);
        }
    }
    e
}

/// A method's profile and the reference's ([`super::reference`]) against the same truth at the same
/// samples: the visible true samples on the loaded belt inside both polylines' x-spans where both
/// read the laser line at all (within [`LOST_MM`] of the truth). Where one does not, it is reading
/// something else (a dust mote, a glint, a reflection; a stretch of the line it left out and
/// bridged), and the sample says nothing of either's precision: it is counted as lost for that
/// side and left out of both sums. The ratio is then the precision of the two where both read the
/// line, and the lost shares say how often each did not.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Paired {
    pub method: SquaredError,
    pub reference: SquaredError,
    /// Samples where the method was further than [`LOST_MM`] from the truth.
    pub method_lost: usize,
    /// Samples where the reference was further than [`LOST_MM`] from the truth.
    pub reference_lost: usize,
    /// Samples looked at (inside both spans, visible and loaded), compared or not.
    pub samples: usize,
}

/// How far (mm, about eight pixel rows) a line may be from the truth and still be reading the
/// laser line.
pub const LOST_MM: f64 = 10.0;

impl Paired {
    pub fn merge(&mut self, other: Paired) {
        self.method.merge(other.method);
        self.reference.merge(other.reference);
        self.method_lost += other.method_lost;
        self.reference_lost += other.reference_lost;
        self.samples += other.samples;
    }

    /// The share of the samples looked at where the method lost the line.
    pub fn method_lost_share(&self) -> f64 {
        share(self.method_lost, self.samples)
    }

    /// The share of the samples looked at where the reference lost the line.
    pub fn reference_lost_share(&self) -> f64 {
        share(self.reference_lost, self.samples)
    }

    /// The method's RMSE over the reference's: below 1 the method reads rows better.
    pub fn ratio(&self) -> Option<f64> {
        let (m, r) = (self.method.rmse()?, self.reference.rmse()?);
        (r > 0.0).then(|| m / r)
    }
}

fn share(part: usize, all: usize) -> f64 {
    if all == 0 {
        0.0
    } else {
        part as f64 / all as f64
    }
}

/// [`row_error`] of `method` and of `reference` at the samples both cover ([`Paired`]).
pub fn paired_row_error(
    method: &[PlanePoint],
    reference: &[PlanePoint],
    truth: &TrueProfile,
    loaded_mm: f64,
) -> Paired {
    let (a, b) = (
        Row::new(truth.z_mm, method.to_vec()),
        Row::new(truth.z_mm, reference.to_vec()),
    );
    let mut out = Paired::default();
    let span = |r: &Row| Some((r.points.first()?.x, r.points.last()?.x));
    let (Some((a0, a1)), Some((b0, b1))) = (span(&a), span(&b)) else {
        return out;
    };
    if a.len() < 2 || b.len() < 2 {
        return out;
    }
    let (lo, hi) = (a0.max(b0), a1.min(b1));
    for i in 0..truth.len() {
        let x = truth.x_mm(i);
        if x < lo
            || x > hi
            || !truth.visible.get(i).copied().unwrap_or(false)
            || truth.y_mm[i] - truth.belt_y_mm.get(i).copied().unwrap_or(0.0) <= loaded_mm
        {
            continue;
        }
        if let (Some(ya), Some(yb)) = (polyline_y_at(&a.points, x), polyline_y_at(&b.points, x)) {
            let (ea, eb) = (ya - truth.y_mm[i], yb - truth.y_mm[i]);
            out.samples += 1;
            out.method_lost += usize::from(ea.abs() > LOST_MM);
            out.reference_lost += usize::from(eb.abs() > LOST_MM);
            if ea.abs() <= LOST_MM && eb.abs() <= LOST_MM {
                out.method.add(ea);
                out.reference.add(eb);
            }
        }
    }
    out
}

/// The squared error of the measured points themselves (not the polyline between them) against the true
/// profile at their x (linear between the 1 mm samples), where both neighbouring samples are visible and
/// loaded by more than `loaded_mm`.
pub fn point_error(profile: &[PlanePoint], truth: &TrueProfile, loaded_mm: f64) -> SquaredError {
    let mut e = SquaredError::default();
    let n = truth.len();
    for p in profile {
        let f = (p.x - truth.x0_mm) / truth.dx_mm;
        if !f.is_finite() || f < 0.0 || n < 2 {
            continue;
        }
        let i = (f.floor() as usize).min(n - 2);
        let ok = |j: usize| {
            truth.visible.get(j).copied().unwrap_or(false)
                && truth.y_mm[j] - truth.belt_y_mm.get(j).copied().unwrap_or(0.0) > loaded_mm
        };
        if f > (n - 1) as f64 || !ok(i) || !ok(i + 1) {
            continue;
        }
        let t = f - i as f64;
        e.add(p.y - ((1.0 - t) * truth.y_mm[i] + t * truth.y_mm[i + 1]));
    }
    e
}

/// Height queries on a triangulated height field `y(x, z)`: triangles binned on a plan-view grid.
#[derive(Debug, Clone)]
pub struct MeshHeight {
    positions: Vec<[f64; 3]>,
    triangles: Vec<[usize; 3]>,
    x0: f64,
    z0: f64,
    cell_mm: f64,
    nx: usize,
    nz: usize,
    /// Compressed rows: the triangles of cell `c` are `items[start[c]..start[c + 1]]`.
    start: Vec<usize>,
    items: Vec<u32>,
}

impl MeshHeight {
    pub fn new(surface: &Surface) -> Self {
        Self::from_mesh(surface.positions().collect(), surface.triangles().collect())
    }

    /// Triangles with an index out of range or a non-finite vertex are left out.
    pub fn from_mesh(positions: Vec<[f64; 3]>, triangles: Vec<[usize; 3]>) -> Self {
        let triangles: Vec<[usize; 3]> = triangles
            .into_iter()
            .filter(|t| {
                t.iter()
                    .all(|&i| i < positions.len() && positions[i].iter().all(|c| c.is_finite()))
            })
            .collect();
        let (mut x0, mut x1, mut z0, mut z1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for t in &triangles {
            for &i in t {
                let p = positions[i];
                x0 = x0.min(p[0]);
                x1 = x1.max(p[0]);
                z0 = z0.min(p[2]);
                z1 = z1.max(p[2]);
            }
        }
        let mut cell_mm = 20.0;
        let (mut nx, mut nz) = (0, 0);
        if !triangles.is_empty() {
            loop {
                nx = ((x1 - x0) / cell_mm).floor() as usize + 1;
                nz = ((z1 - z0) / cell_mm).floor() as usize + 1;
                if nx.saturating_mul(nz) <= 4_000_000 {
                    break;
                }
                cell_mm *= 2.0;
            }
        }
        let mut me = MeshHeight {
            positions,
            triangles,
            x0,
            z0,
            cell_mm,
            nx,
            nz,
            start: vec![0; nx * nz + 1],
            items: Vec::new(),
        };
        let ranges: Vec<(usize, usize, usize, usize)> =
            me.triangles.iter().map(|t| me.cell_range(t)).collect();
        for &(ia, ib, ja, jb) in &ranges {
            for j in ja..=jb {
                for i in ia..=ib {
                    me.start[j * nx + i + 1] += 1;
                }
            }
        }
        for c in 0..nx * nz {
            me.start[c + 1] += me.start[c];
        }
        let mut fill = me.start.clone();
        me.items = vec![0; me.start[nx * nz]];
        for (k, &(ia, ib, ja, jb)) in ranges.iter().enumerate() {
            for j in ja..=jb {
                for i in ia..=ib {
                    let c = j * nx + i;
                    me.items[fill[c]] = k as u32;
                    fill[c] += 1;
                }
            }
        }
        me
    }

    fn cell_of(&self, x: f64, z: f64) -> (usize, usize) {
        let i = (((x - self.x0) / self.cell_mm).floor().max(0.0) as usize).min(self.nx - 1);
        let j = (((z - self.z0) / self.cell_mm).floor().max(0.0) as usize).min(self.nz - 1);
        (i, j)
    }

    fn cell_range(&self, t: &[usize; 3]) -> (usize, usize, usize, usize) {
        let p = t.map(|i| self.positions[i]);
        let (xa, xb) = (
            p[0][0].min(p[1][0]).min(p[2][0]),
            p[0][0].max(p[1][0]).max(p[2][0]),
        );
        let (za, zb) = (
            p[0][2].min(p[1][2]).min(p[2][2]),
            p[0][2].max(p[1][2]).max(p[2][2]),
        );
        let (ia, ja) = self.cell_of(xa, za);
        let (ib, jb) = self.cell_of(xb, zb);
        (ia, ib, ja, jb)
    }

    /// The mesh height at `(x, z)` (linear on the triangle containing it in the plan view); `None` outside.
    pub fn height_at(&self, x: f64, z: f64) -> Option<f64> {
        if self.nx == 0 || !x.is_finite() || !z.is_finite() {
            return None;
        }
        let eps = 1e-9;
        if x < self.x0 - eps
            || z < self.z0 - eps
            || x > self.x0 + self.nx as f64 * self.cell_mm
            || z > self.z0 + self.nz as f64 * self.cell_mm
        {
            return None;
        }
        let (i, j) = self.cell_of(x, z);
        let c = j * self.nx + i;
        for &k in &self.items[self.start[c]..self.start[c + 1]] {
            let [a, b, cc] = self.triangles[k as usize].map(|v| self.positions[v]);
            let d = (b[0] - a[0]) * (cc[2] - a[2]) - (cc[0] - a[0]) * (b[2] - a[2]);
            if d.abs() < 1e-12 {
                continue;
            }
            let la = ((b[0] - x) * (cc[2] - z) - (cc[0] - x) * (b[2] - z)) / d;
            let lb = ((cc[0] - x) * (a[2] - z) - (a[0] - x) * (cc[2] - z)) / d;
            let lc = 1.0 - la - lb;
            if la >= -eps && lb >= -eps && lc >= -eps {
                return Some(la * a[1] + lb * b[1] + lc * cc[1]);
            }
        }
        None
    }
}

/// One measured row: the frame, its belt position, the polyline through its feature points (sorted by x)
/// and the frame's true profile.
#[derive(Debug, Clone)]
pub struct MeasuredRow {
    pub index: usize,
    pub z_mm: f64,
    pub points: Vec<PlanePoint>,
    pub truth: TrueProfile,
}

/// The mesh between rows against the truth, and the floor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct BetweenRows {
    /// Mesh height − true height.
    pub mesh: SquaredError,
    /// (True rows joined linearly in z) − true height, at the same samples.
    pub floor: SquaredError,
    /// Samples where the mesh has no triangle (holes; left out of both figures).
    pub missed: usize,
    /// Pairs of consecutive measured rows sampled.
    pub pairs: usize,
}

impl BetweenRows {
    /// Mesh RMSE over the floor's.
    pub fn ratio(&self) -> Option<f64> {
        Some(self.mesh.rmse()? / self.floor.rmse().filter(|f| *f > 0.0)?)
    }
}

/// The mesh between consecutive measured `rows` (increasing z) against the simulator's surface, and the floor
/// the row spacing sets (see the module documentation for the samples).
pub fn between_rows(
    mesh: &MeshHeight,
    sim: &Simulator,
    rows: &[MeasuredRow],
    options: &EvalOptions,
) -> BetweenRows {
    let mut out = BetweenRows::default();
    let x_step = options.x_step.max(1);
    let z_step = if options.z_step_mm > 0.0 {
        options.z_step_mm
    } else {
        5.0
    };
    for w in rows.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let dz = b.z_mm - a.z_mm;
        let (Some(a0), Some(a1), Some(b0), Some(b1)) = (
            a.points.first(),
            a.points.last(),
            b.points.first(),
            b.points.last(),
        ) else {
            continue;
        };
        if a.points.len() < 2 || b.points.len() < 2 || dz.is_nan() || dz <= 0.0 {
            continue;
        }
        let (lo, hi) = (a0.x.max(b0.x), a1.x.min(b1.x));
        out.pairs += 1;
        let n = ((dz / z_step).ceil() as usize).max(2);
        let samples = a.truth.len().min(b.truth.len());
        for j in 1..n {
            let t = j as f64 / n as f64;
            let z = a.z_mm + t * dz;
            for i in (0..samples).step_by(x_step) {
                let x = a.truth.x_mm(i);
                if x < lo || x > hi || !a.truth.visible[i] || !b.truth.visible[i] {
                    continue;
                }
                let h = sim.height_at(x, z);
                if h - sim.belt_y(x) <= options.loaded_mm {
                    continue;
                }
                let Some(m) = mesh.height_at(x, z) else {
                    out.missed += 1;
                    continue;
                };
                out.mesh.add(m - h);
                out.floor
                    .add((1.0 - t) * a.truth.y_mm[i] + t * b.truth.y_mm[i] - h);
            }
        }
    }
    out
}

/// Volume over a pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VolumeError {
    pub z_first_mm: f64,
    pub z_last_mm: f64,
    /// `sim.true_volume_between(z_first, z_last)`, mm³.
    pub true_mm3: f64,
    /// The flow meter's cumulative volume above the tared belt (full-resolution cross-sections), mm³.
    pub measured_mm3: f64,
    /// The reconstructed surface's volume above the same belt, mm³.
    pub mesh_mm3: f64,
}

impl VolumeError {
    /// Signed error of the measured volume, % of the truth.
    pub fn error_pct(&self) -> f64 {
        100.0 * (self.measured_mm3 - self.true_mm3) / self.true_mm3
    }

    /// Signed error of the mesh volume, % of the truth.
    pub fn mesh_error_pct(&self) -> f64 {
        100.0 * (self.mesh_mm3 - self.true_mm3) / self.true_mm3
    }
}

/// The paper's mesh-quality figures.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct QualityShares {
    pub triangles: usize,
    /// Share (0–1) of triangles with aspect ratio below 2.
    pub below_2: f64,
    /// Share (0–1) above 5.
    pub above_5: f64,
    pub median: f64,
}

impl From<&MeshQuality> for QualityShares {
    fn from(q: &MeshQuality) -> Self {
        QualityShares {
            triangles: q.triangles,
            below_2: q.share_below_2,
            above_5: q.share_above_5,
            median: q.median,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(y: impl Fn(f64) -> f64) -> TrueProfile {
        let n = 201;
        let x0 = -100.0;
        let ys: Vec<f64> = (0..n).map(|i| y(x0 + i as f64)).collect();
        TrueProfile {
            index: 0,
            z_mm: 0.0,
            x0_mm: x0,
            dx_mm: 1.0,
            y_mm: ys,
            belt_y_mm: vec![0.0; n],
            lit: vec![true; n],
            seen: vec![true; n],
            visible: vec![true; n],
        }
    }

    #[test]
    fn row_error_counts_loaded_visible_samples_in_the_span() {
        // A tent 0 → 50 → 0 over [−50, 50]; the measured polyline is 1 mm too high everywhere.
        let truth = profile(|x| (50.0 - x.abs()).max(0.0));
        let measured: Vec<PlanePoint> = [(-100.0, 1.0), (-50.0, 1.0), (0.0, 51.0), (50.0, 1.0)]
            .iter()
            .map(|&(x, y)| PlanePoint::new(x, y))
            .collect();
        let e = row_error(&measured, &truth, 2.0);
        // Loaded: |x| < 48 → x ∈ [−47, 47], 95 samples, each 1 mm off.
        assert_eq!(e.n, 95);
        assert!((e.rmse().expect("samples") - 1.0).abs() < 1e-12);
        // Whole belt: the span [−100, 50] holds 151 samples.
        let e = row_error(&measured, &truth, f64::NEG_INFINITY);
        assert_eq!(e.n, 151);
        // Invisible samples are left out; fewer than 2 points give nothing.
        let mut hidden = truth.clone();
        hidden.visible[100] = false;
        assert_eq!(row_error(&measured, &hidden, 2.0).n, 94);
        assert_eq!(row_error(&measured[..1], &truth, 2.0).n, 0);
    }

    #[test]
    fn paired_errors_share_the_samples_and_leave_out_where_either_is_lost() {
        // A flat load of 20 mm over the whole profile. The method reads 1 mm high over [−100, 100]
        // except a stretch it bridged 30 mm low around x = 50; the reference 2 mm low over
        // [−60, 80], except a spike to 60 mm at x = 0 (a dust mote's column): 40 mm off there, so
        // that sample is lost; its neighbours at ±1 mm are the reference's own points (18 mm).
        let truth = profile(|_| 20.0);
        let method = vec![
            PlanePoint::new(-100.0, 21.0),
            PlanePoint::new(48.0, 21.0),
            PlanePoint::new(49.0, -10.0),
            PlanePoint::new(51.0, -10.0),
            PlanePoint::new(52.0, 21.0),
            PlanePoint::new(100.0, 21.0),
        ];
        let reference: Vec<PlanePoint> = (-60..=80)
            .map(|x| PlanePoint::new(f64::from(x), if x == 0 { 60.0 } else { 18.0 }))
            .collect();
        let p = paired_row_error(&method, &reference, &truth, 2.0);
        // [−60, 80] holds 141 samples; x = 0 is the reference's loss, x = 49, 50, 51 the method's
        // (30 mm low); x = 48 and 52 sit on the method's own 21 mm points.
        assert_eq!(p.samples, 141);
        assert_eq!((p.method_lost, p.reference_lost), (3, 1));
        assert_eq!(p.method.n, 137);
        assert_eq!(p.reference.n, 137);
        assert!((p.method.rmse().expect("n") - 1.0).abs() < 1e-12);
        assert!((p.reference.rmse().expect("n") - 2.0).abs() < 1e-12);
        assert!((p.ratio().expect("both") - 0.5).abs() < 1e-12);
        assert!((p.reference_lost_share() - 1.0 / 141.0).abs() < 1e-12);
        assert!((p.method_lost_share() - 3.0 / 141.0).abs() < 1e-12);
        // Either side with fewer than two points: nothing compared.
        assert_eq!(
            paired_row_error(&method[..1], &reference, &truth, 2.0),
            Paired::default()
        );
        assert_eq!(
            paired_row_error(&method, &[], &truth, 2.0),
            Paired::default()
        );
    }

    #[test]
    fn mesh_height_interpolates_inside_and_misses_outside() {
        // Two triangles over [0, 10] × [0, 10] of the plane y = x + 2z.
        let pos = vec![
            [0.0, 0.0, 0.0],
            [10.0, 10.0, 0.0],
            [10.0, 30.0, 10.0],
            [0.0, 20.0, 10.0],
        ];
        let m = MeshHeight::from_mesh(pos, vec![[0, 1, 2], [0, 2, 3], [0, 1, 9]]);
        for &(x, z) in &[(1.0, 1.0), (9.0, 2.0), (2.0, 9.0), (0.0, 0.0), (10.0, 10.0)] {
            let y = m.height_at(x, z).expect("inside");
            assert!((y - (x + 2.0 * z)).abs() < 1e-9, "({x}, {z}): {y}");
        }
        assert_eq!(m.height_at(-0.5, 5.0), None);
        assert_eq!(m.height_at(5.0, 10.5), None);
        assert_eq!(m.height_at(f64::NAN, 5.0), None);
        assert_eq!(
            MeshHeight::from_mesh(Vec::new(), Vec::new()).height_at(0.0, 0.0),
            None
        );
    }

    #[test]
    fn squared_errors_merge() {
        let mut a = SquaredError::default();
        assert_eq!(a.rmse(), None);
        a.add(3.0);
        let mut b = SquaredError::default();
        b.add(-4.0);
        a.merge(b);
        assert_eq!(a.n, 2);
        assert!((a.rmse().expect("2") - 12.5f64.sqrt()).abs() < 1e-12);
    }
}
