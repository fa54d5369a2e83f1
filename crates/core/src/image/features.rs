//! Feature points of the skeleton (paper §III-C): Algorithm 1, and the project's own detector.
//!
//! Algorithm 1 classifies every skeleton pixel by the 3×3 convolution with kernel C1 (eq. 1) into
//! the classes of eq. (2), then filters the column-major sequence S1 twice: step 2 keeps class
//! changes (and endpoints) that are not too close to the last kept point, step 3 drops points
//! nearly on the line between their neighbours.
//!
//! [`simplify`] is the project's detector: the fewest vertices (chosen among the skeleton pixels,
//! greedily) such that the polyline stays within `epsilon` rows of every skeleton pixel. It bounds
//! the error the paper's error area integrates, instead of reacting to local slope classes.

use super::bitmap::Bitmap;
use super::prune::Skeleton;
use super::thin::ring_byte;

/// A feature point in ROI pixel coordinates (u to the right, v down).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PixelPoint {
    pub u: f32,
    pub v: f32,
}

impl PixelPoint {
    pub fn new(u: f32, v: f32) -> PixelPoint {
        PixelPoint { u, v }
    }
}

/// Kernel C1 of eq. (1) in ring order N, NE, E, SE, S, SW, W, NW
/// (C1 = [[1, 11, 7], [3, 0, 3], [7, 11, 1]]; it is point-symmetric, so convolution = correlation).
const C1_RING: [u32; 8] = [11, 7, 3, 1, 11, 7, 3, 1];

/// Eq. (2): the class `m` of a foreground pixel from its C1 response.
/// 9 endpoint (odd response), 8 square, 7 and 5 rising (steep, shallow), 3 and 1 descending
/// (shallow, steep), 0 collinear, isolated or anything else.
#[inline]
fn class_of_response(response: u32) -> u8 {
    match response {
        r if r % 2 == 1 => 9,
        8 => 8,
        18 => 7,
        10 => 5,
        4 => 3,
        12 => 1,
        _ => 0,
    }
}

/// The C1 response of a pixel from its ring byte (bit k set = ring neighbour k is foreground).
#[inline]
fn c1_response(ring: u8) -> u32 {
    (0..8)
        .filter(|k| ring >> k & 1 == 1)
        .map(|k| C1_RING[k])
        .sum()
}

/// The coefficients of Algorithm 1 (paper §V: (c2, c31, c32) = (2, 0.5, 30)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperParams {
    /// Step 2: points closer than `c2` (Manhattan, px) to the last retained point are removed.
    pub c2: u32,
    /// Step 3: a point at least `c31` px from the line joining the last retained point and the next
    /// point is kept ("the degree of collinearity").
    pub c31: f64,
    /// Step 3: a point at least `c32` (Manhattan, px) from the last retained point is kept
    /// ("to retain relatively sparse points").
    pub c32: u32,
}

/// Step 2's class comparison (§III-C: "remove the points with the same slope parameter as their
/// adjacent points"; Algorithm 1: m(x_k, y_k) = m(x_{k-1}, y_{k-1})).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SameClass {
    /// With S1(k−1), wherever it lies (the literal wording of step 2): on a staircase of one slope
    /// class every step after the first is dropped, so one point stands for a whole run of that class.
    #[default]
    Previous,
    /// With S1(k−1) only when it is an 8-neighbour of S1(k) (the prose's "adjacent points"): the
    /// second corner of each staircase step is dropped, the next step is kept, and step 3's
    /// collinearity (c31) and sparsity (c32) tests then decide.
    Adjacent,
}

impl Default for PaperParams {
    fn default() -> Self {
        PaperParams {
            c2: 2,
            c31: 0.5,
            c32: 30,
        }
    }
}

/// A pixel of S1: column, row and its eq. (2) class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Classified {
    pub u: i32,
    pub v: i32,
    pub m: u8,
}

/// Step 1 on any binary image: S1, the pixels with a non-zero class in column-major order
/// (left to right, top to bottom in a column).
pub fn classify(img: &Bitmap) -> Vec<Classified> {
    let mut s1: Vec<Classified> = img
        .ones()
        .filter_map(|(x, y)| {
            let m = class_of_response(c1_response(ring_byte(img, x as isize, y as isize)));
            (m != 0).then_some(Classified {
                u: x as i32,
                v: y as i32,
                m,
            })
        })
        .collect();
    s1.sort_unstable_by_key(|p| (p.u, p.v));
    s1
}

/// Step 1 on a pruned skeleton (one pixel per column): the same S1 as [`classify`] on
/// `skeleton.to_bitmap()`, read straight from the neighbouring columns.
fn classify_skeleton(skeleton: &Skeleton) -> Vec<Classified> {
    const NE: u8 = 1 << 1;
    const E: u8 = 1 << 2;
    const SE: u8 = 1 << 3;
    const SW: u8 = 1 << 5;
    const W: u8 = 1 << 6;
    const NW: u8 = 1 << 7;
    let rows = skeleton.rows();
    let side = |u: Option<usize>, v: u16, up: u8, level: u8, down: u8| -> u8 {
        match u.and_then(|u| rows.get(u)) {
            Some(&r) if r != Skeleton::NONE => {
                if r + 1 == v {
                    up
                } else if r == v {
                    level
                } else if r == v + 1 {
                    down
                } else {
                    0
                }
            }
            _ => 0,
        }
    };
    let mut s1 = Vec::with_capacity(rows.len());
    for (u, &v) in rows.iter().enumerate() {
        if v == Skeleton::NONE {
            continue;
        }
        let ring = side(u.checked_sub(1), v, NW, W, SW) | side(Some(u + 1), v, NE, E, SE);
        let m = class_of_response(c1_response(ring));
        if m != 0 {
            s1.push(Classified {
                u: u as i32,
                v: v as i32,
                m,
            });
        }
    }
    s1
}

#[inline]
fn manhattan(a: (i32, i32), b: (i32, i32)) -> u32 {
    a.0.abs_diff(b.0) + a.1.abs_diff(b.1)
}

/// Step 2: drop a non-endpoint whose class equals the previous S1 point's, and any point closer
/// than `c2` (Manhattan) to the last retained one. The first point is retained.
pub fn step2(s1: &[Classified], c2: u32) -> Vec<(i32, i32)> {
    step2_with(s1, c2, SameClass::Previous)
}

/// [`step2`] with the class comparison of [`SameClass`].
fn step2_with(s1: &[Classified], c2: u32, same_class: SameClass) -> Vec<(i32, i32)> {
    let mut s2: Vec<(i32, i32)> = Vec::with_capacity(s1.len() / 2);
    for (k, p) in s1.iter().enumerate() {
        let here = (p.u, p.v);
        let keep = match (k.checked_sub(1).map(|i| s1[i]), s2.last()) {
            (None, _) | (_, None) => true,
            (Some(prev), Some(&last)) => {
                let compared = match same_class {
                    SameClass::Previous => true,
                    SameClass::Adjacent => prev.u.abs_diff(p.u) <= 1 && prev.v.abs_diff(p.v) <= 1,
                };
                (p.m == 9 || p.m != prev.m || !compared) && manhattan(here, last) >= c2
            }
        };
        if keep {
            s2.push(here);
        }
    }
    s2
}

/// Distance from `p` to the line through `a` and `b` (to `a` itself when they coincide).
#[inline]
fn distance_to_line(p: (i32, i32), a: (i32, i32), b: (i32, i32)) -> f64 {
    let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
    let (px, py) = ((p.0 - a.0) as f64, (p.1 - a.1) as f64);
    let len = (dx * dx + dy * dy).sqrt();
    if len == 0.0 {
        (px * px + py * py).sqrt()
    } else {
        (dx * py - dy * px).abs() / len
    }
}

/// Step 3: keep the first and last points; keep S2(k) when its distance to the line from the last
/// retained point to S2(k+1) is at least `c31`, or its Manhattan distance to the last retained
/// point is at least `c32`.
fn step3(s2: &[(i32, i32)], c31: f64, c32: u32) -> Vec<(i32, i32)> {
    let n = s2.len();
    if n <= 2 {
        return s2.to_vec();
    }
    let mut s3 = Vec::with_capacity(n);
    s3.push(s2[0]);
    for k in 1..n - 1 {
        let last = *s3.last().unwrap_or(&s2[0]);
        if distance_to_line(s2[k], last, s2[k + 1]) >= c31 || manhattan(s2[k], last) >= c32 {
            s3.push(s2[k]);
        }
    }
    s3.push(s2[n - 1]);
    s3
}

/// Algorithm 1 on a pruned skeleton: S3, the feature points, left to right (step 2 in its literal
/// wording, [`SameClass::Previous`]).
pub fn paper(skeleton: &Skeleton, params: &PaperParams) -> Vec<PixelPoint> {
    paper_with(skeleton, params, SameClass::Previous)
}

/// Algorithm 1 with step 2's class comparison chosen ([`SameClass`]).
pub fn paper_with(
    skeleton: &Skeleton,
    params: &PaperParams,
    same_class: SameClass,
) -> Vec<PixelPoint> {
    let s1 = classify_skeleton(skeleton);
    let s2 = step2_with(&s1, params.c2, same_class);
    step3(&s2, params.c31, params.c32)
        .into_iter()
        .map(|(u, v)| PixelPoint::new(u as f32, v as f32))
        .collect()
}

/// Parameters of the project's detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimplifyParams {
    /// The largest vertical distance (rows) allowed between the polyline and any skeleton pixel.
    pub epsilon: f64,
    /// Columns without skeleton across which a segment may run; a longer gap ends the line
    /// (its two sides become vertices).
    pub max_gap: u32,
    /// Move the vertices up or down (columns kept) to the least-squares fit of the line, which
    /// averages out the pixel staircase instead of following one of its steps.
    pub fit: bool,
}

impl Default for SimplifyParams {
    fn default() -> Self {
        SimplifyParams {
            epsilon: 1.5,
            max_gap: 3,
            fit: true,
        }
    }
}

/// The project's detector: a greedy error-bounded polyline through the skeleton.
///
/// From each vertex the segment is extended as far as its end stays inside the wedge of slopes that
/// keeps every skeleton pixel in between within `epsilon` rows (O(n), one pass). Since the skeleton
/// is a function of the column after pruning, the vertical error is exactly what the paper's error
/// area integrates.
pub fn simplify(skeleton: &Skeleton, params: &SimplifyParams) -> Vec<PixelPoint> {
    let pts: Vec<PixelPoint> = skeleton
        .pixels()
        .map(|(u, v)| PixelPoint::new(u as f32, v as f32))
        .collect();
    simplify_points(&pts, params)
}

/// Least-squares vertex heights: with the vertices' columns fixed, the heights that minimise the
/// summed squared vertical distance between the polyline and `line` (both increasing in u, every
/// vertex column a column of `line`). The polyline is linear in the heights (hat functions), so the
/// normal equations are tridiagonal and solved in one sweep.
fn fit_heights(line: &[PixelPoint], vertices: &mut [PixelPoint]) {
    let k = vertices.len();
    if k < 2 {
        return;
    }
    let (mut diag, mut off, mut rhs) = (vec![0f64; k], vec![0f64; k], vec![0f64; k]);
    let mut seg = 0;
    for p in line {
        let u = p.u as f64;
        while seg + 2 < k && u >= vertices[seg + 1].u as f64 {
            seg += 1;
        }
        let (ua, ub) = (vertices[seg].u as f64, vertices[seg + 1].u as f64);
        if u < ua || u > ub || ub <= ua {
            continue;
        }
        let t = (u - ua) / (ub - ua);
        let v = p.v as f64;
        diag[seg] += (1.0 - t) * (1.0 - t);
        diag[seg + 1] += t * t;
        off[seg] += t * (1.0 - t);
        rhs[seg] += (1.0 - t) * v;
        rhs[seg + 1] += t * v;
    }
    // Thomas algorithm; if a pivot vanishes (a vertex without data) the heights stay as they are.
    let (mut c, mut d) = (vec![0f64; k], vec![0f64; k]);
    for i in 0..k {
        let (lower, c_prev, d_prev) = if i > 0 {
            (off[i - 1], c[i - 1], d[i - 1])
        } else {
            (0.0, 0.0, 0.0)
        };
        let denom = diag[i] - lower * c_prev;
        if denom.abs() < 1e-12 {
            return;
        }
        c[i] = off[i] / denom;
        d[i] = (rhs[i] - lower * d_prev) / denom;
    }
    let mut h = vec![0f64; k];
    h[k - 1] = d[k - 1];
    for i in (0..k - 1).rev() {
        h[i] = d[i] - c[i] * h[i + 1];
    }
    if h.iter().all(|v| v.is_finite()) {
        for (vert, hv) in vertices.iter_mut().zip(h) {
            vert.v = hv as f32;
        }
    }
}

/// [`simplify`] over any points with increasing `u` (e.g. sub-pixel stripe centres): the vertices
/// are a subset of the points.
pub(crate) fn simplify_points(pts: &[PixelPoint], params: &SimplifyParams) -> Vec<PixelPoint> {
    let n = pts.len();
    if n <= 2 {
        return pts.to_vec();
    }
    let eps = params.epsilon.max(0.0);
    let max_step = params.max_gap as f64 + 1.0;
    let mut out = vec![pts[0]];
    let mut i = 0;
    while i < n - 1 {
        let (ui, vi) = (pts[i].u as f64, pts[i].v as f64);
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut best = i + 1;
        for j in i + 1..n {
            if (pts[j].u - pts[j - 1].u) as f64 > max_step {
                // A gap: the line ends at the point before it (or crosses it from the anchor).
                best = if j - 1 > i { best.min(j - 1) } else { j };
                break;
            }
            let du = pts[j].u as f64 - ui;
            let dv = pts[j].v as f64 - vi;
            let slope = dv / du;
            if slope >= lo - 1e-12 && slope <= hi + 1e-12 {
                best = j;
            }
            lo = lo.max((dv - eps) / du);
            hi = hi.min((dv + eps) / du);
            if lo > hi {
                break;
            }
        }
        out.push(pts[best]);
        i = best;
    }
    if params.fit {
        fit_heights(pts, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: u8 = 1;
    const NE: u8 = 1 << 1;
    const E: u8 = 1 << 2;
    const SE: u8 = 1 << 3;
    const S: u8 = 1 << 4;
    const SW: u8 = 1 << 5;
    const W: u8 = 1 << 6;
    const NW: u8 = 1 << 7;

    #[test]
    fn every_one_and_two_neighbour_configuration_gets_its_eq2_class() {
        // One neighbour: the response is a single odd weight → endpoint.
        for k in 0..8 {
            assert_eq!(
                class_of_response(c1_response(1 << k)),
                9,
                "single neighbour {k}"
            );
        }
        // Two neighbours, worked out from C1 = [[1, 11, 7], [3, 0, 3], [7, 11, 1]].
        let expected: [(u8, u32, u8); 28] = [
            (N | NE, 18, 7),
            (N | E, 14, 0),
            (N | SE, 12, 1),
            (N | S, 22, 0),
            (N | SW, 18, 7),
            (N | W, 14, 0),
            (N | NW, 12, 1),
            (NE | E, 10, 5),
            (NE | SE, 8, 8),
            (NE | S, 18, 7),
            (NE | SW, 14, 0),
            (NE | W, 10, 5),
            (NE | NW, 8, 8),
            (E | SE, 4, 3),
            (E | S, 14, 0),
            (E | SW, 10, 5),
            (E | W, 6, 0),
            (E | NW, 4, 3),
            (SE | S, 12, 1),
            (SE | SW, 8, 8),
            (SE | W, 4, 3),
            (SE | NW, 2, 0),
            (S | SW, 18, 7),
            (S | W, 14, 0),
            (S | NW, 12, 1),
            (SW | W, 10, 5),
            (SW | NW, 8, 8),
            (W | NW, 4, 3),
        ];
        for (ring, response, class) in expected {
            assert_eq!(c1_response(ring), response, "ring {ring:08b}");
            assert_eq!(class_of_response(response), class, "ring {ring:08b}");
        }
        // Isolated pixel → 0; three neighbours (odd sum) → 9, literally as eq. (2) says.
        assert_eq!(class_of_response(c1_response(0)), 0);
        assert_eq!(class_of_response(c1_response(N | E | S)), 9);
    }

    #[test]
    fn classify_reads_column_major_and_matches_the_skeleton_fast_path() {
        // A rising then falling line (v down): columns 0..6.
        let img = Bitmap::from_rows(&[
            "...#...", //
            "..#.#..", //
            "##...##", //
        ]);
        let s1 = classify(&img);
        let fast = classify_skeleton(&super::super::prune::topmost_per_column(&img));
        assert_eq!(s1, fast);
        // Column 0: endpoint (E only); column 1: W and NE → 10 → 5; column 2: SW and NE → 14 → 0
        // (collinear, dropped); column 3: SW and SE → 8; column 4: NW, SE → 2 → 0; column 5: NW, E →
        // 4 → 3; column 6: endpoint.
        let classes: Vec<(i32, u8)> = s1.iter().map(|p| (p.u, p.m)).collect();
        assert_eq!(classes, vec![(0, 9), (1, 5), (3, 8), (5, 3), (6, 9)]);
    }

    fn cl(u: i32, v: i32, m: u8) -> Classified {
        Classified { u, v, m }
    }

    #[test]
    fn step2_on_a_hand_worked_sequence() {
        // c2 = 2. k=0 kept (first). k=1 same class 5 as k=0 → dropped. k=2 class 7 ≠ 5, distance to
        // (0,0) is 2+1 = 3 ≥ 2 → kept. k=3 class 3 ≠ 7 but 1 away from (2,1) → dropped. k=4 endpoint,
        // class 9, 2 away from (2,1) → kept. k=5 endpoint 1 away → dropped (closer than c2).
        let s1 = [
            cl(0, 0, 5),
            cl(1, 0, 5),
            cl(2, 1, 7),
            cl(3, 1, 3),
            cl(4, 1, 9),
            cl(5, 1, 9),
        ];
        assert_eq!(step2(&s1, 2), vec![(0, 0), (2, 1), (4, 1)]);
        // With c2 = 0 only the repeated class goes.
        assert_eq!(step2(&s1, 0), vec![(0, 0), (2, 1), (3, 1), (4, 1), (5, 1)]);
        assert!(step2(&[], 2).is_empty());
    }

    #[test]
    fn step2_adjacent_on_a_hand_worked_staircase() {
        // A rising staircase (v up the image): an endpoint, then three steps, each seen by S1 as the
        // two class-5 corners (4,10)/(5,9), (9,9)/(10,8), (14,8)/(15,7).
        let s1 = [
            cl(0, 10, 9),
            cl(4, 10, 5),
            cl(5, 9, 5),
            cl(9, 9, 5),
            cl(10, 8, 5),
            cl(14, 8, 5),
            cl(15, 7, 5),
        ];
        // The literal reading: after (4,10) (class 5 ≠ 9) every point repeats the previous class.
        assert_eq!(step2(&s1, 2), vec![(0, 10), (4, 10)]);
        // Adjacent: (5,9) is an 8-neighbour of (4,10) with its class → dropped; (9,9) repeats the class
        // of (5,9) but lies 4 columns away → compared with nothing, and 5+1 = 6 ≥ c2 from (4,10) →
        // kept; likewise (10,8) dropped, (14,8) kept (6 from (9,9)), (15,7) dropped.
        assert_eq!(
            step2_with(&s1, 2, SameClass::Adjacent),
            vec![(0, 10), (4, 10), (9, 9), (14, 8)]
        );
        // c2 still applies: with c2 = 7 the steps 6 apart are too close to the last retained point.
        assert_eq!(
            step2_with(&s1, 7, SameClass::Adjacent),
            vec![(0, 10), (9, 9)]
        );
    }

    /// The largest vertical distance (rows) between the skeleton and the polyline through `points`.
    fn polyline_deviation(rows: &[Option<u16>], points: &[PixelPoint]) -> f32 {
        let mut worst = 0.0f32;
        for w in points.windows(2) {
            let (a, b) = (w[0], w[1]);
            let span = rows.iter().enumerate().skip(a.u as usize);
            for (u, row) in span.take((b.u - a.u) as usize + 1) {
                if let Some(v) = *row {
                    let t = (u as f32 - a.u) / (b.u - a.u).max(1.0);
                    worst = worst.max((a.v + t * (b.v - a.v) - f32::from(v)).abs());
                }
            }
        }
        worst
    }

    #[test]
    fn paper_adjacent_follows_a_smooth_arc_that_paper_cuts() {
        // v = 60 − 0.004·u·(200 − u): a 40-row arc whose slope stays below 1, so the pruned skeleton
        // is an 8-connected staircase of class-5 steps up to the apex and class-3 steps after it.
        let rows: Vec<Option<u16>> = (0..=200)
            .map(|u| Some((60.0 - 0.004 * f64::from(u) * f64::from(200 - u)).round() as u16))
            .collect();
        let s = Skeleton::from_rows(64, &rows);
        let p = PaperParams::default();
        let previous = paper(&s, &p);
        let adjacent = paper_with(&s, &p, SameClass::Adjacent);
        // The literal reading keeps about one point per class run: the chord from the foot to the apex
        // sags by about a quarter of the arc's 40 rows.
        assert!(previous.len() <= 6, "{previous:?}");
        assert!(polyline_deviation(&rows, &previous) > 5.0, "{previous:?}");
        // The adjacent reading hands every step to step 3, whose c32 = 30 keeps a point at least every
        // 30 px: a 30-px chord of this arc sags 0.004·30²/4 = 0.9 rows, plus the half-row rounding.
        assert!(adjacent.len() > previous.len(), "{adjacent:?}");
        assert!(polyline_deviation(&rows, &adjacent) <= 2.0, "{adjacent:?}");
        assert_eq!(adjacent.first(), Some(&PixelPoint::new(0.0, 60.0)));
        assert_eq!(adjacent.last(), Some(&PixelPoint::new(200.0, 60.0)));
    }

    #[test]
    fn step3_on_a_hand_worked_sequence() {
        // S2 = (0,0) (10,1) (20,2) (30,10) (31,10) (70,10).
        // k=1: line (0,0)→(20,2); distance of (10,1) is 0 → < 0.5; Manhattan to (0,0) = 11 < 30 → drop.
        // k=2: line (0,0)→(30,10); (20,2): |30·2 − 10·20| / √1000 = 140/31.6 = 4.43 ≥ 0.5 → keep.
        // k=3: line (20,2)→(31,10); (30,10): |11·8 − 8·10| / √185 = 8/13.6 = 0.59 ≥ 0.5 → keep.
        // k=4: line (30,10)→(70,10); (31,10) on it; Manhattan 1 → drop. Last (70,10) kept.
        let s2 = [(0, 0), (10, 1), (20, 2), (30, 10), (31, 10), (70, 10)];
        assert_eq!(
            step3(&s2, 0.5, 30),
            vec![(0, 0), (20, 2), (30, 10), (70, 10)]
        );
        // c32 = 10 keeps (10,1) too (Manhattan 11 ≥ 10).
        assert_eq!(
            step3(&s2, 0.5, 10),
            vec![(0, 0), (10, 1), (20, 2), (30, 10), (70, 10)]
        );
        assert_eq!(step3(&[(1, 1), (2, 2)], 0.5, 30), vec![(1, 1), (2, 2)]);
    }

    #[test]
    fn paper_on_a_straight_line_keeps_its_ends() {
        let rows: Vec<Option<u16>> = (0..100).map(|_| Some(7)).collect();
        let s = Skeleton::from_rows(20, &rows);
        assert_eq!(
            paper(&s, &PaperParams::default()),
            vec![PixelPoint::new(0.0, 7.0), PixelPoint::new(99.0, 7.0)]
        );
    }

    #[test]
    fn fit_heights_on_a_hand_worked_tent() {
        // Line (0,0) (1,1) (2,0), vertices at u = 0 and 2: by symmetry h0 = h2 = h and the squared
        // error 2h² + (h − 1)² is least at h = 1/3.
        let line = [
            PixelPoint::new(0.0, 0.0),
            PixelPoint::new(1.0, 1.0),
            PixelPoint::new(2.0, 0.0),
        ];
        let mut v = [PixelPoint::new(0.0, 0.0), PixelPoint::new(2.0, 0.0)];
        fit_heights(&line, &mut v);
        assert!(
            (v[0].v - 1.0 / 3.0).abs() < 1e-6 && (v[1].v - 1.0 / 3.0).abs() < 1e-6,
            "{v:?}"
        );
        // With the apex as a vertex the fit is exact.
        let mut v3 = [
            PixelPoint::new(0.0, 5.0),
            PixelPoint::new(1.0, 5.0),
            PixelPoint::new(2.0, 5.0),
        ];
        fit_heights(&line, &mut v3);
        for (a, b) in v3.iter().zip(&line) {
            assert!((a.v - b.v).abs() < 1e-6, "{v3:?}");
        }
    }

    #[test]
    fn fitted_vertices_average_out_a_pixel_staircase() {
        // A line of slope 0.3 rounded to whole rows: the fitted two-point polyline lies within
        // 0.1 px of the true line at its ends, the unfitted one up to 0.5 px off.
        let rows: Vec<Option<u16>> = (0..200)
            .map(|u| Some((10.0 + 0.3 * u as f64).round() as u16))
            .collect();
        let s = Skeleton::from_rows(100, &rows);
        let f = simplify(
            &s,
            &SimplifyParams {
                epsilon: 1.0,
                max_gap: 3,
                fit: true,
            },
        );
        assert_eq!(f.len(), 2, "{f:?}");
        assert!(
            (f[0].v - 10.0).abs() < 0.1 && (f[1].v - (10.0 + 0.3 * 199.0)).abs() < 0.1,
            "{f:?}"
        );
    }

    #[test]
    fn simplify_bounds_the_vertical_error() {
        // A parabola sampled per column: every skeleton pixel lies within epsilon of the polyline.
        let rows: Vec<Option<u16>> = (0..300)
            .map(|u| Some((50.0 + ((u as f64 - 150.0) / 12.0).powi(2)).round() as u16))
            .collect();
        let s = Skeleton::from_rows(400, &rows);
        let params = SimplifyParams {
            epsilon: 1.0,
            max_gap: 3,
            fit: false,
        };
        let f = simplify(&s, &params);
        assert!(f.len() < 40, "{} points", f.len());
        assert_eq!((f[0].u, f.last().map(|p| p.u)), (0.0, Some(299.0)));
        for (u, v) in s.pixels() {
            let seg = f
                .windows(2)
                .find(|w| w[0].u as usize <= u && u <= w[1].u as usize)
                .expect("covered");
            let t = (u as f32 - seg[0].u) / (seg[1].u - seg[0].u);
            let pv = seg[0].v + t * (seg[1].v - seg[0].v);
            assert!(
                (pv - v as f32).abs() <= 1.0 + 1e-4,
                "column {u}: {pv} vs {v}"
            );
        }
    }

    #[test]
    fn simplify_ends_lines_at_gaps() {
        let mut rows: Vec<Option<u16>> = (0..50).map(|_| Some(10)).collect();
        rows.extend((0..10).map(|_| None));
        rows.extend((0..50).map(|_| Some(10)));
        let s = Skeleton::from_rows(20, &rows);
        let f = simplify(&s, &SimplifyParams::default());
        let us: Vec<f32> = f.iter().map(|p| p.u).collect();
        assert_eq!(us, vec![0.0, 49.0, 60.0, 109.0]);
    }
}
