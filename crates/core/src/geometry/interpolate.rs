//! Rows between frames (§IV-B). At the paper's highest belt speed consecutive rows lie several times
//! further apart than the feature points of a row, so the paper fills the gap with interpolated rows
//! before meshing (docs/method.md, "Interpolation").
//!
//! Two methods, selected by [`InterpolationParams::method`]:
//! - [`InterpolationMethod::Paper`]: the iterative-filtering interpolation, eqs. (3)–(8) with both filters;
//!   the measured rows are meshed as detected.
//! - [`InterpolationMethod::Resampled`]: ours. Every meshed row (measured or interpolated) is resampled at
//!   stations a uniform arc length apart, staggered by half a station from one row to the next, with the
//!   station spacing `2/√3` of the row spacing: Delaunay over such rows gives near-equilateral triangles
//!   (aspect ≈ 1.15) wherever the profile changes slowly along the belt. Interpolated rows blend the two
//!   measured profiles linearly in z. Feature points where the profile turns sharply are kept as stations.
//!   By default ([`InterpolationParams::keep_measured`]) the measured rows themselves are meshed as detected,
//!   so the surface passes through every feature point; only the interpolated rows are resampled.

use crate::geometry::cloud::{PlanePoint, Row, polyline_y_at};

/// Which interpolation [`Interpolator`] runs (`--interpolation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InterpolationMethod {
    /// The paper's iterative-filtering interpolation, eqs. (3)–(8).
    Paper,
    /// Uniform, staggered arc-length stations on every row (better triangles).
    #[default]
    Resampled,
}

crate::choice!(InterpolationMethod {
    Paper => "paper", "the paper's iterative-filtering interpolation, eqs. (3)-(8)";
    Resampled => "resampled", "uniform, staggered stations along every row";
});

/// Coefficients of the interpolation (paper §IV-B and §V: `z_d = 20`, `c_f = 10`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InterpolationParams {
    /// `z_d` (mm), eq. (3): `n_z = ⌊(z_c − z_p) / z_d⌋` planes are inserted between rows `z_d` or more apart,
    /// at `z_i = z_p + i (z_c − z_p) / (n_z + 1)`, eq. (4).
    pub z_d: f64,
    /// `c_f` (mm), the distance filter: adjacent interpolated points closer than `c_f` (Euclidean, in the
    /// plane of the row) are replaced by their midpoint. In [`InterpolationMethod::Resampled`], half of it is
    /// the smallest station spacing.
    pub c_f: f64,
    pub method: InterpolationMethod,
    /// Resampled only: a point where the profile turns by more than this many degrees becomes a station.
    pub corner_deg: f64,
    /// Resampled only: mesh the measured rows as detected (every feature point kept) and resample only the
    /// interpolated rows. Keeps the detail of the measurement at the price of worse triangles next to it.
    pub keep_measured: bool,
    /// Resampled with `keep_measured`: a measured point closer than this (mm) to the last one kept is left out
    /// of the mesh (clusters of feature points at a corner would give slivers); the row's ends always stay.
    pub measured_min_gap_mm: f64,
}

impl Default for InterpolationParams {
    fn default() -> Self {
        InterpolationParams {
            z_d: 20.0,
            c_f: 10.0,
            method: InterpolationMethod::default(),
            corner_deg: 20.0,
            keep_measured: true,
            measured_min_gap_mm: 5.0,
        }
    }
}

impl InterpolationParams {
    /// The paper's method with its coefficients.
    pub fn paper() -> Self {
        InterpolationParams {
            method: InterpolationMethod::Paper,
            ..Self::default()
        }
    }
}

/// More planes than this between two frames (a timestamp jump) are not interpolated.
const MAX_PLANES: usize = 10_000;

/// Weight sums within this of 1 count as 1: `w_{c,i} + (1 − w_{c,i})` may round below 1.
const WEIGHT_EPS: f64 = 1e-9;

/// Eq. (3): the number of interpolation planes `n_z = ⌊(z_c − z_p) / z_d⌋` (0 for a non-positive gap or
/// `z_d`; at most [`MAX_PLANES`]). A gap of exactly `k · z_d` gives `k` despite rounding (100 / 20 → 5).
pub fn plane_count(z_p: f64, z_c: f64, z_d: f64) -> usize {
    let dz = z_c - z_p;
    if dz.is_nan() || dz <= 0.0 || z_d.is_nan() || z_d <= 0.0 {
        return 0;
    }
    let n = (dz / z_d + 1e-9).floor();
    if n >= MAX_PLANES as f64 {
        0
    } else {
        n as usize
    }
}

/// Eq. (4): `z_i = z_p + i (z_c − z_p) / (n_z + 1)`.
fn plane_z(z_p: f64, z_c: f64, n_z: usize, i: usize) -> f64 {
    z_p + i as f64 * (z_c - z_p) / (n_z as f64 + 1.0)
}

/// Eq. (5): the weight of the current row for plane `i`, `w_{c,i} = 1 / (n_z − i + 2)`; the previous
/// plane's weight is `w_{i−1,i} = 1 − w_{c,i}` (eq. (6), whose `w_{1,i}` is a typo for `w_{c,i}`).
/// The weights put plane `i` at its z between plane `i − 1` and the current row.
fn weight_current(n_z: usize, i: usize) -> f64 {
    1.0 / (n_z as f64 - i as f64 + 2.0)
}

/// One iteration of eqs. (7)–(8) with the weight filter: `last` (plane `i − 1`, weight `1 − w_c`) and `cur`
/// (weight `w_c`), both sorted by x, are merged by x (on ties `last` first) into `P_{i−1,c}`; every adjacent
/// pair `j, j + 1` gives the point `(w_j p_j + w_{j+1} p_{j+1}) / (w_j + w_{j+1})`, unless
/// `w_j + w_{j+1} < 1` (two points of `cur` while `w_c < ½`: poorly supported), which is dropped.
/// Appends to `out`, sorted by x.
fn interpolation_step(
    last: &[PlanePoint],
    cur: &[PlanePoint],
    w_c: f64,
    out: &mut Vec<PlanePoint>,
) {
    let w_l = 1.0 - w_c;
    let (mut i, mut j) = (0, 0);
    let mut prev: Option<(PlanePoint, f64)> = None;
    while i < last.len() || j < cur.len() {
        let next = if j >= cur.len() || (i < last.len() && last[i].x <= cur[j].x) {
            i += 1;
            (last[i - 1], w_l)
        } else {
            j += 1;
            (cur[j - 1], w_c)
        };
        if let Some((a, wa)) = prev {
            let (b, wb) = next;
            let sum = wa + wb;
            if sum >= 1.0 - WEIGHT_EPS {
                out.push(PlanePoint::new(
                    (a.x * wa + b.x * wb) / sum,
                    (a.y * wa + b.y * wb) / sum,
                ));
            }
        }
        prev = Some(next);
    }
}

/// The distance filter: in one pass along the row, a point closer than `c_f` to the last kept point
/// replaces it by their midpoint (so a cluster collapses step by step into one point).
fn merge_close(points: &mut Vec<PlanePoint>, c_f: f64) {
    let mut kept = 0;
    for r in 0..points.len() {
        let p = points[r];
        if kept > 0 && points[kept - 1].distance(p) < c_f {
            points[kept - 1] = points[kept - 1].midpoint(p);
        } else {
            points[kept] = p;
            kept += 1;
        }
    }
    points.truncate(kept);
}

/// The paper's interpolation between the previous row `prev` (`P_p = P_0`) and the current row `cur`
/// (`P_c`): `n_z` planes (eq. 3) at `z_i` (eq. 4), each from the one before and `P_c` by eqs. (5)–(8) with
/// the weight filter, then the distance filter with `c_f`. Returns the planes in increasing z.
fn interpolate_paper(prev: &Row, cur: &Row, params: &InterpolationParams) -> Vec<Row> {
    let n_z = plane_count(prev.z_mm, cur.z_mm, params.z_d);
    let mut rows: Vec<Row> = Vec::with_capacity(n_z);
    for i in 1..=n_z {
        let last = rows.last().map_or(&prev.points[..], |r| &r.points[..]);
        let mut pts = Vec::with_capacity(last.len() + cur.len());
        interpolation_step(last, &cur.points, weight_current(n_z, i), &mut pts);
        merge_close(&mut pts, params.c_f);
        rows.push(Row::new(plane_z(prev.z_mm, cur.z_mm, n_z, i), pts));
    }
    rows
}

/// The profile `(1 − t) · prev(x) + t · cur(x)` as a polyline over the breakpoints of both (each held
/// constant beyond its ends), from the blended left end to the blended right end. Appends to `out`.
pub fn blend(prev: &[PlanePoint], cur: &[PlanePoint], t: f64, out: &mut Vec<PlanePoint>) {
    let (Some(p0), Some(p1), Some(c0), Some(c1)) =
        (prev.first(), prev.last(), cur.first(), cur.last())
    else {
        out.extend_from_slice(if prev.is_empty() { cur } else { prev });
        return;
    };
    let lo = p0.x + t * (c0.x - p0.x);
    let hi = p1.x + t * (c1.x - p1.x);
    let at = |x: f64| {
        let yp = polyline_y_at(prev, x).unwrap_or(0.0);
        let yc = polyline_y_at(cur, x).unwrap_or(0.0);
        PlanePoint::new(x, yp + t * (yc - yp))
    };
    out.push(at(lo));
    let (mut i, mut j) = (0, 0);
    while i < prev.len() || j < cur.len() {
        let x = if j >= cur.len() || (i < prev.len() && prev[i].x <= cur[j].x) {
            i += 1;
            prev[i - 1].x
        } else {
            j += 1;
            cur[j - 1].x
        };
        if x > lo && x < hi {
            out.push(at(x));
        }
    }
    if hi > lo {
        out.push(at(hi));
    }
}

/// Resamples a polyline (sorted by x) at stations `spacing` apart in arc length, anchored at `x = 0` and
/// shifted by `phase · spacing` (0 or ½ to stagger consecutive rows). Both ends are kept; stations within
/// 0.4 spacing of an end are dropped; each vertex turning by more than `corner_deg` moves its nearest
/// station onto itself. Appends to `out`.
fn resample(
    points: &[PlanePoint],
    spacing: f64,
    phase: f64,
    corner_deg: f64,
    out: &mut Vec<PlanePoint>,
) {
    if points.len() < 2 || spacing.is_nan() || spacing <= 0.0 {
        out.extend_from_slice(points);
        return;
    }
    let arc = ArcLength::of(points);
    let grid = StationGrid {
        anchor: arc.at_x_zero(points),
        spacing,
        phase,
    };
    let (mut stations, k_first) = grid.stations(arc.total);
    if corner_deg < 180.0 && stations.len() > 2 {
        grid.snap_corners(points, &arc.at, k_first, corner_deg, &mut stations);
    }
    let kept = spaced_out(&stations, 0.25 * spacing);
    let mut seg = 0;
    let n_kept = kept.len();
    for (idx, &(a, _)) in kept.iter().enumerate() {
        // The ends exactly: the next strip shares this row's first and last points.
        if idx == 0 || idx == n_kept - 1 {
            out.push(points[if idx == 0 { 0 } else { points.len() - 1 }]);
            continue;
        }
        while seg + 2 < arc.at.len() && arc.at[seg + 1] < a {
            seg += 1;
        }
        let (p, q) = (points[seg], points[seg + 1]);
        let len = arc.at[seg + 1] - arc.at[seg];
        let t = if len > 0.0 {
            ((a - arc.at[seg]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(PlanePoint::new(
            p.x + t * (q.x - p.x),
            p.y + t * (q.y - p.y),
        ));
    }
}

/// The arc length of a polyline at each of its vertices, and in all.
struct ArcLength {
    at: Vec<f64>,
    total: f64,
}

impl ArcLength {
    fn of(points: &[PlanePoint]) -> ArcLength {
        let mut at = Vec::with_capacity(points.len());
        let mut total = 0.0;
        at.push(0.0);
        for w in points.windows(2) {
            total += w[0].distance(w[1]);
            at.push(total);
        }
        ArcLength { at, total }
    }

    /// The arc length at x = 0 (clamped into the row), so the stations of neighbouring rows line up
    /// there.
    fn at_x_zero(&self, points: &[PlanePoint]) -> f64 {
        let k0 = points.partition_point(|p| p.x <= 0.0);
        if k0 == 0 {
            0.0
        } else if k0 == points.len() {
            self.total
        } else {
            let (a, b) = (points[k0 - 1], points[k0]);
            self.at[k0 - 1] + (self.at[k0] - self.at[k0 - 1]) * (0.0 - a.x) / (b.x - a.x)
        }
    }
}

/// Stations `spacing` apart in arc length from `anchor`, shifted by `phase · spacing`.
struct StationGrid {
    anchor: f64,
    spacing: f64,
    phase: f64,
}

impl StationGrid {
    /// Both ends and the grid's stations between them, each as `(arc length, fixed)`, stations within
    /// 0.4 spacing of an end dropped; and the grid index of the first interior station.
    fn stations(&self, total: f64) -> (Vec<(f64, bool)>, i64) {
        let margin = 0.4 * self.spacing;
        let k_first = ((margin - self.anchor) / self.spacing - self.phase).ceil() as i64;
        let mut stations: Vec<(f64, bool)> =
            Vec::with_capacity((total / self.spacing) as usize + 3);
        stations.push((0.0, true));
        let mut k = k_first;
        loop {
            let a = self.anchor + (k as f64 + self.phase) * self.spacing;
            if a > total - margin {
                break;
            }
            stations.push((a, false));
            k += 1;
        }
        stations.push((total, true));
        (stations, k_first)
    }

    /// Moves onto each vertex turning by more than `corner_deg` its nearest interior station, when
    /// that lies within half a spacing and is not moved yet.
    fn snap_corners(
        &self,
        points: &[PlanePoint],
        arc: &[f64],
        k_first: i64,
        corner_deg: f64,
        stations: &mut [(f64, bool)],
    ) {
        let interior = stations.len() - 2;
        let cos_max = corner_deg.to_radians().cos();
        for v in 1..points.len() - 1 {
            let (a, b, c) = (points[v - 1], points[v], points[v + 1]);
            let (ux, uy, wx, wy) = (b.x - a.x, b.y - a.y, c.x - b.x, c.y - b.y);
            let norm = ((ux * ux + uy * uy) * (wx * wx + wy * wy)).sqrt();
            if norm <= 0.0 || (ux * wx + uy * wy) / norm > cos_max {
                continue;
            }
            let nearest =
                ((arc[v] - self.anchor) / self.spacing - self.phase).round() as i64 - k_first;
            if nearest < 0 || nearest >= interior as i64 {
                continue;
            }
            let s = &mut stations[nearest as usize + 1];
            if !s.1 && (s.0 - arc[v]).abs() <= 0.5 * self.spacing {
                *s = (arc[v], true);
            }
        }
    }
}

/// The stations at least `min_gap` apart (snapping may bring two close): of two too close, a snapped
/// one replaces a grid one, and the last end replaces whatever precedes it.
fn spaced_out(stations: &[(f64, bool)], min_gap: f64) -> Vec<(f64, bool)> {
    let mut kept: Vec<(f64, bool)> = Vec::with_capacity(stations.len());
    for (idx, &(a, snapped)) in stations.iter().enumerate() {
        let is_end = idx == stations.len() - 1;
        let not_first = kept.len() > 1;
        match kept.last_mut() {
            Some(last) if a - last.0 < min_gap => {
                if (snapped && !last.1 && not_first) || is_end {
                    *last = (a, true);
                }
            }
            _ => kept.push((a, snapped)),
        }
    }
    kept
}

/// The row without points closer than `min_gap` (Euclidean) to the last kept one; both ends are kept
/// (the last point replaces a kept point too close to it). A subset of the measured points, none moved.
fn thin_close(row: &Row, min_gap: f64) -> Row {
    let mut points: Vec<PlanePoint> = Vec::with_capacity(row.len());
    let n = row.points.len();
    for (i, &p) in row.points.iter().enumerate() {
        let kept = points.len();
        match points.last() {
            Some(last) if last.distance(p) < min_gap => {
                if i == n - 1 && kept > 1 {
                    points[kept - 1] = p;
                } else if i == n - 1 {
                    points.push(p);
                }
            }
            _ => points.push(p),
        }
    }
    Row {
        z_mm: row.z_mm,
        points,
    }
}

/// The row with extra points on every segment longer than `max_len`, evenly spaced along it. The
/// new points lie on the measured polyline, so the row's shape is unchanged; they only give the
/// triangles next to a long straight stretch (a flat belt edge) the row spacing's proportions.
fn subdivide(row: &Row, max_len: f64) -> Row {
    if max_len.is_nan() || max_len <= 0.0 || row.points.len() < 2 {
        return row.clone();
    }
    let mut points = Vec::with_capacity(row.points.len() * 2);
    for w in row.points.windows(2) {
        let (a, b) = (w[0], w[1]);
        points.push(a);
        let pieces = (a.distance(b) / max_len).ceil() as usize;
        for i in 1..pieces {
            let t = i as f64 / pieces as f64;
            points.push(PlanePoint::new(
                a.x + t * (b.x - a.x),
                a.y + t * (b.y - a.y),
            ));
        }
    }
    points.extend(row.points.last().copied());
    Row {
        z_mm: row.z_mm,
        points,
    }
}

/// The rows one frame adds to the surface: the interpolated rows, then the current row as meshed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StripRows {
    pub interpolated: Vec<Row>,
    pub current: Row,
}

impl StripRows {
    pub(crate) fn interpolated_points(&self) -> usize {
        self.interpolated.iter().map(Row::len).sum()
    }

    /// All rows in increasing z.
    pub fn rows(&self) -> impl Iterator<Item = &Row> {
        self.interpolated
            .iter()
            .chain(std::iter::once(&self.current))
    }
}

/// Runs the selected method frame by frame; it remembers the stagger of the last meshed row.
#[derive(Debug, Clone)]
pub struct Interpolator {
    params: InterpolationParams,
    odd: bool,
}

impl Interpolator {
    pub fn new(params: InterpolationParams) -> Self {
        Interpolator { params, odd: false }
    }

    pub fn params(&self) -> &InterpolationParams {
        &self.params
    }

    /// The first row of a surface, as it is meshed.
    pub fn first_row(&mut self, cur: &Row) -> Row {
        self.odd = false;
        match self.params.method {
            InterpolationMethod::Paper => cur.clone(),
            InterpolationMethod::Resampled if self.params.keep_measured => {
                let spacing = self.spacing(self.params.z_d);
                subdivide(&thin_close(cur, self.params.measured_min_gap_mm), spacing)
            }
            InterpolationMethod::Resampled => {
                self.resampled(&cur.points, cur.z_mm, self.params.z_d * 5.0 / 6.0)
            }
        }
    }

    /// The rows between the measured rows `prev` and `cur` (z increasing), and `cur` as meshed.
    pub fn strip(&mut self, prev: &Row, cur: &Row) -> StripRows {
        match self.params.method {
            InterpolationMethod::Paper => StripRows {
                interpolated: interpolate_paper(prev, cur, &self.params),
                current: cur.clone(),
            },
            InterpolationMethod::Resampled => {
                let n_z = plane_count(prev.z_mm, cur.z_mm, self.params.z_d);
                let h = (cur.z_mm - prev.z_mm) / (n_z as f64 + 1.0);
                let mut blended = Vec::with_capacity(prev.len() + cur.len() + 2);
                let interpolated = (1..=n_z)
                    .map(|i| {
                        blended.clear();
                        blend(
                            &prev.points,
                            &cur.points,
                            i as f64 / (n_z as f64 + 1.0),
                            &mut blended,
                        );
                        self.resampled(&blended, plane_z(prev.z_mm, cur.z_mm, n_z, i), h)
                    })
                    .collect();
                let current = if self.params.keep_measured {
                    self.odd = !self.odd;
                    subdivide(
                        &thin_close(cur, self.params.measured_min_gap_mm),
                        self.spacing(h),
                    )
                } else {
                    self.resampled(&cur.points, cur.z_mm, h)
                };
                StripRows {
                    interpolated,
                    current,
                }
            }
        }
    }

    /// The station spacing for a row spacing `h`: `2h/√3` (equilateral triangles), at least `c_f / 2`.
    fn spacing(&self, h: f64) -> f64 {
        (h * 2.0 / 3f64.sqrt()).max(0.5 * self.params.c_f)
    }

    /// Resamples for a row spacing `h`: stations `2h/√3` apart (equilateral), at least `c_f / 2`.
    fn resampled(&mut self, points: &[PlanePoint], z_mm: f64, h: f64) -> Row {
        self.odd = !self.odd;
        let spacing = self.spacing(h);
        let mut out = Vec::with_capacity(points.len() + (800.0 / spacing) as usize);
        let phase = if self.odd { 0.5 } else { 0.0 };
        resample(points, spacing, phase, self.params.corner_deg, &mut out);
        Row::new(z_mm, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn p(x: f64, y: f64) -> PlanePoint {
        PlanePoint::new(x, y)
    }

    fn close(a: &[PlanePoint], b: &[PlanePoint]) -> bool {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(a, b)| (a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9)
    }

    #[test]
    fn plane_count_and_positions_follow_eqs_3_and_4() {
        assert_eq!(plane_count(0.0, 100.0, 20.0), 5);
        assert_eq!(plane_count(0.0, 0.1 * 3.0 * 1000.0 / 3.0, 20.0), 5);
        assert_eq!(plane_count(0.0, 20.0, 20.0), 1);
        assert_eq!(plane_count(0.0, 19.9, 20.0), 0);
        assert_eq!(plane_count(5.0, 5.0, 20.0), 0);
        assert!((plane_z(0.0, 100.0, 5, 1) - 100.0 / 6.0).abs() < 1e-12);
        assert!((weight_current(5, 1) - 1.0 / 6.0).abs() < 1e-15);
        assert!((weight_current(5, 5) - 0.5).abs() < 1e-15);
    }

    /// Worked by hand. P_p at z = 0: (0, 0), (20, 10); P_c at z = 40: (0, 30), (20, 40); z_d = 20, c_f = 10.
    /// n_z = 2, z = 40/3 and 80/3.
    /// i = 1: w_c = 1/3, w = 2/3. P_{0,c} = p(0,0) c(0,30) p(20,10) c(20,40); pairs:
    ///   (0, 10), (40/3, 50/3), (20, 20); the last two are 7.45 < 10 apart → midpoint (50/3, 55/3).
    /// i = 2: w_c = w = 1/2. P_{1,c} = (0,10) c(0,30) (50/3,55/3) c(20,40); pairs:
    ///   (0, 20), (25/3, 145/6), (55/3, 175/6); the first two are 9.32 apart → (25/6, 265/12).
    #[test]
    fn two_short_rows_interpolate_as_worked_by_hand() {
        let prev = Row::new(0.0, vec![p(0.0, 0.0), p(20.0, 10.0)]);
        let cur = Row::new(40.0, vec![p(0.0, 30.0), p(20.0, 40.0)]);
        let rows = interpolate_paper(&prev, &cur, &InterpolationParams::paper());
        assert_eq!(rows.len(), 2);
        assert!((rows[0].z_mm - 40.0 / 3.0).abs() < 1e-12);
        assert!((rows[1].z_mm - 80.0 / 3.0).abs() < 1e-12);
        assert!(
            close(&rows[0].points, &[p(0.0, 10.0), p(50.0 / 3.0, 55.0 / 3.0)]),
            "{:?}",
            rows[0]
        );
        assert!(
            close(
                &rows[1].points,
                &[p(25.0 / 6.0, 265.0 / 12.0), p(55.0 / 3.0, 175.0 / 6.0)]
            ),
            "{:?}",
            rows[1]
        );
    }

    #[test]
    fn weight_filter_drops_pairs_of_current_points_while_w_c_is_below_half() {
        // last: 0, 30; cur: 10, 20 (two current points adjacent in the merge) at w_c = 1/3.
        let last = [p(0.0, 0.0), p(30.0, 0.0)];
        let cur = [p(10.0, 3.0), p(20.0, 3.0)];
        let mut out = Vec::new();
        interpolation_step(&last, &cur, 1.0 / 3.0, &mut out);
        // Pairs (l0, c0) and (c1, l1) have sum 1; (c0, c1) has 2/3 < 1 and is dropped.
        assert!(
            close(&out, &[p(10.0 / 3.0, 1.0), p(80.0 / 3.0, 1.0)]),
            "{out:?}"
        );
        // Two `last` points in a row (sum 4/3) are kept, at their midpoint (equal weights).
        out.clear();
        interpolation_step(
            &[p(0.0, 0.0), p(10.0, 6.0)],
            &[p(20.0, 0.0)],
            1.0 / 3.0,
            &mut out,
        );
        assert!(close(&out, &[p(5.0, 3.0), p(40.0 / 3.0, 4.0)]), "{out:?}");
        // At the last plane w_c = ½: every pair sums to 1 and is kept.
        out.clear();
        interpolation_step(&last, &cur, 0.5, &mut out);
        assert_eq!(out.len(), 3);
    }

    #[test]
    fn distance_filter_merges_neighbours_into_their_midpoint() {
        let mut pts = vec![
            p(0.0, 0.0),
            p(4.0, 0.0),
            p(30.0, 0.0),
            p(36.0, 8.0),
            p(50.0, 0.0),
        ];
        merge_close(&mut pts, 10.0);
        // 0 and 4 → 2; 30 and (36, 8) are exactly 10 apart: kept; 50 is 15.2 from (36, 8).
        assert!(
            close(
                &pts,
                &[p(2.0, 0.0), p(30.0, 0.0), p(36.0, 8.0), p(50.0, 0.0)]
            ),
            "{pts:?}"
        );
        // A chain collapses step by step: 0, 3 → 1.5; with 6 → 3.75; with 9 → 6.375.
        let mut chain = vec![p(0.0, 0.0), p(3.0, 0.0), p(6.0, 0.0), p(9.0, 0.0)];
        merge_close(&mut chain, 10.0);
        assert!(close(&chain, &[p(6.375, 0.0)]), "{chain:?}");
    }

    #[test]
    fn resample_keeps_ends_spacing_and_corners() {
        // A flat row with a sharp 45° ramp corner at x = 13.
        let pts = [p(-100.0, 0.0), p(13.0, 0.0), p(100.0, 87.0)];
        let mut out = Vec::new();
        resample(&pts, 10.0, 0.0, 20.0, &mut out);
        assert_eq!(out.first(), Some(&pts[0]));
        assert_eq!(out.last(), Some(&pts[2]));
        assert!(out.contains(&pts[1]), "the corner is a station: {out:?}");
        for w in out.windows(2) {
            let d = w[0].distance(w[1]);
            assert!((2.5..=15.0).contains(&d), "gap {d} in {out:?}");
        }
        // Staggered by half a station: x = 0 is a station at phase 0, ±5 at phase ½.
        assert!(out.iter().any(|q| q.x == 0.0));
        let mut half = Vec::new();
        resample(&pts, 10.0, 0.5, 180.0, &mut half);
        assert!(
            half.iter().any(|q| (q.x - 5.0).abs() < 1e-9)
                && half.iter().any(|q| (q.x + 5.0).abs() < 1e-9)
        );
    }

    #[test]
    fn subdivide_adds_points_on_long_segments_only() {
        // (0,0)→(30,0) is 30 long: with max 10 it gets points at 10 and 20; (30,0)→(33,4) is 5 long.
        let row = Row {
            z_mm: 7.0,
            points: vec![p(0.0, 0.0), p(30.0, 0.0), p(33.0, 4.0)],
        };
        let out = subdivide(&row, 10.0);
        assert_eq!(
            out.points,
            vec![
                p(0.0, 0.0),
                p(10.0, 0.0),
                p(20.0, 0.0),
                p(30.0, 0.0),
                p(33.0, 4.0)
            ]
        );
        assert_eq!(out.z_mm, 7.0);
        // 25 long with max 10: three pieces of 8.33.
        let out = subdivide(
            &Row {
                z_mm: 0.0,
                points: vec![p(0.0, 0.0), p(0.0, 25.0)],
            },
            10.0,
        );
        assert_eq!(out.points.len(), 4);
        assert!((out.points[1].y - 25.0 / 3.0).abs() < 1e-12);
        assert_eq!(subdivide(&row, 0.0), row);
    }

    #[test]
    fn thin_close_keeps_a_subset_and_the_ends() {
        let row = Row::new(
            0.0,
            vec![
                p(0.0, 0.0),
                p(2.0, 0.0),
                p(4.0, 0.0),
                p(6.0, 0.0),
                p(20.0, 0.0),
                p(22.0, 0.0),
            ],
        );
        let thin = thin_close(&row, 5.0);
        assert_eq!(thin.points, vec![p(0.0, 0.0), p(6.0, 0.0), p(22.0, 0.0)]);
        let two = Row::new(0.0, vec![p(0.0, 0.0), p(1.0, 0.0)]);
        assert_eq!(thin_close(&two, 5.0).points, two.points);
    }

    #[test]
    fn blend_is_linear_in_t() {
        let prev = [p(-10.0, 0.0), p(10.0, 0.0)];
        let cur = [p(-20.0, 10.0), p(0.0, 20.0), p(20.0, 10.0)];
        let mut out = Vec::new();
        blend(&prev, &cur, 0.5, &mut out);
        assert!(
            close(
                &out,
                &[
                    p(-15.0, 6.25),
                    p(-10.0, 7.5),
                    p(0.0, 10.0),
                    p(10.0, 7.5),
                    p(15.0, 6.25)
                ]
            ),
            "{out:?}"
        );
    }

    #[test]
    fn resampled_strip_has_a_row_every_z_d_or_less() {
        let prev = Row::new(
            0.0,
            (0..50).map(|i| p(-400.0 + 16.0 * i as f64, 0.0)).collect(),
        );
        let cur = Row {
            z_mm: 100.0,
            ..prev.clone()
        };
        let mut interp = Interpolator::new(InterpolationParams {
            keep_measured: false,
            ..InterpolationParams::default()
        });
        interp.first_row(&prev);
        let strip = interp.strip(&prev, &cur);
        assert_eq!(strip.interpolated.len(), 5);
        assert_eq!(strip.current.z_mm, 100.0);
        // Stations ≈ 2/√3 · 100/6 = 19.2 mm apart on an 784 mm row.
        let n = strip.current.len();
        assert!((40..=44).contains(&n), "{n}");
    }

    fn row_strategy(z: f64) -> impl Strategy<Value = Row> {
        proptest::collection::vec((-400.0..400.0f64, 0.0..150.0f64), 0..40)
            .prop_map(move |v| Row::new(z, v.into_iter().map(|(x, y)| p(x, y)).collect()))
    }

    proptest! {
        #[test]
        fn paper_rows_stay_sorted_and_inside_the_inputs(prev in row_strategy(0.0), cur in row_strategy(100.0)) {
            let rows = interpolate_paper(&prev, &cur, &InterpolationParams::paper());
            prop_assert_eq!(rows.len(), 5);
            let all: Vec<PlanePoint> = prev.points.iter().chain(&cur.points).copied().collect();
            let (x0, x1) = all.iter().fold((f64::MAX, f64::MIN), |(a, b), q| (a.min(q.x), b.max(q.x)));
            let (y0, y1) = all.iter().fold((f64::MAX, f64::MIN), |(a, b), q| (a.min(q.y), b.max(q.y)));
            for r in &rows {
                prop_assert!(r.points.windows(2).all(|w| w[0].x < w[1].x));
                for q in &r.points {
                    prop_assert!(q.x >= x0 - 1e-9 && q.x <= x1 + 1e-9 && q.y >= y0 - 1e-9 && q.y <= y1 + 1e-9);
                }
            }
        }

        #[test]
        fn resampled_rows_are_sorted_and_keep_the_ends(prev in row_strategy(0.0), cur in row_strategy(100.0)) {
            let mut interp = Interpolator::new(InterpolationParams { keep_measured: false, ..InterpolationParams::default() });
            interp.first_row(&prev);
            let strip = interp.strip(&prev, &cur);
            for r in strip.rows() {
                prop_assert!(r.points.windows(2).all(|w| w[0].x < w[1].x));
            }
            if cur.len() >= 2 {
                prop_assert_eq!(strip.current.points.first(), cur.points.first());
                prop_assert_eq!(strip.current.points.last(), cur.points.last());
            }
        }
    }
}
