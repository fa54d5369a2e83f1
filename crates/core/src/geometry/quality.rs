//! Mesh quality as in the paper's Figs. 9 and 11: the aspect ratio of a triangle is its longest edge over
//! its shortest altitude, `≥ 2/√3` (equilateral); below 2 is high quality, above 5 poor.

/// The smallest aspect ratio, of the equilateral triangle.
const MIN_ASPECT: f64 = 1.154_700_538_379_251_5;

/// Longest edge / shortest altitude = `L² / (2A)` (the shortest altitude is the one onto the longest edge);
/// infinite for a degenerate triangle.
pub fn aspect_ratio(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let sub = |p: [f64; 3], q: [f64; 3]| [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
    let (u, v, w) = (sub(b, a), sub(c, a), sub(c, b));
    let len2 = |e: [f64; 3]| e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
    let l2 = len2(u).max(len2(v)).max(len2(w));
    let cross = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let double_area = len2(cross).sqrt();
    if double_area > 0.0 {
        l2 / double_area
    } else {
        f64::INFINITY
    }
}

/// Where aspect ratios are measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QualitySpace {
    /// The 3-D triangles of the surface.
    #[default]
    Surface,
    /// Their plan view `(x, z)`, where they are triangulated.
    Plan,
}

/// Bin edges of [`MeshQuality::histogram`]: `[2/√3, 1.5)`, `[1.5, 2)`, … `[10, ∞)`.
pub const HISTOGRAM_EDGES: [f64; 10] = [
    MIN_ASPECT,
    1.5,
    2.0,
    2.5,
    3.0,
    4.0,
    5.0,
    7.5,
    10.0,
    f64::INFINITY,
];

/// The aspect-ratio statistics of a mesh.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeshQuality {
    pub triangles: usize,
    /// Share (0–1) of triangles with aspect ratio below 2 (high quality).
    pub share_below_2: f64,
    /// Share (0–1) of triangles with aspect ratio above 5 (poor).
    pub share_above_5: f64,
    pub median: f64,
    /// Counts per bin of [`HISTOGRAM_EDGES`] (`HISTOGRAM_EDGES.len() − 1` bins).
    pub histogram: Vec<usize>,
}

/// Counts of `values` in the bins `[edges[k], edges[k + 1])`; values outside all bins are not counted.
pub fn histogram(values: &[f64], edges: &[f64]) -> Vec<usize> {
    let mut counts = vec![0; edges.len().saturating_sub(1)];
    for &v in values {
        let k = edges.partition_point(|&e| e <= v);
        if k >= 1 && k < edges.len() {
            counts[k - 1] += 1;
        } else if k == edges.len() && v == f64::INFINITY && !counts.is_empty() {
            // Degenerate triangles belong to the open last bin.
            *counts.last_mut().expect("non-empty") += 1;
        }
    }
    counts
}

/// Aspect-ratio statistics of triangles given by vertex positions `[x, y, z]` and indices.
pub fn mesh_quality<P: Copy + Into<[f64; 3]>>(
    positions: &[P],
    triangles: impl IntoIterator<Item = [usize; 3]>,
    space: QualitySpace,
) -> MeshQuality {
    let pos = |i: usize| {
        let p: [f64; 3] = positions[i].into();
        match space {
            QualitySpace::Surface => p,
            QualitySpace::Plan => [p[0], 0.0, p[2]],
        }
    };
    let ratios: Vec<f64> = triangles
        .into_iter()
        .filter(|t| t.iter().all(|&i| i < positions.len()))
        .map(|[a, b, c]| aspect_ratio(pos(a), pos(b), pos(c)))
        .collect();
    quality_of_ratios(ratios)
}

/// Statistics of precomputed aspect ratios.
fn quality_of_ratios(mut ratios: Vec<f64>) -> MeshQuality {
    let n = ratios.len();
    if n == 0 {
        return MeshQuality {
            histogram: vec![0; HISTOGRAM_EDGES.len() - 1],
            ..Default::default()
        };
    }
    let histogram = histogram(&ratios, &HISTOGRAM_EDGES);
    let below = ratios.iter().filter(|&&r| r < 2.0).count();
    let above = ratios.iter().filter(|&&r| r > 5.0).count();
    ratios.sort_by(f64::total_cmp);
    MeshQuality {
        triangles: n,
        share_below_2: below as f64 / n as f64,
        share_above_5: above as f64 / n as f64,
        median: ratios[n / 2],
        histogram,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aspect_ratios_of_known_triangles() {
        let eq = aspect_ratio(
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 0.0, 3f64.sqrt() / 2.0],
        );
        assert!((eq - MIN_ASPECT).abs() < 1e-12, "{eq}");
        // Right isosceles: hypotenuse √2 over altitude 1/√2 = 2.
        let right = aspect_ratio([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        assert!((right - 2.0).abs() < 1e-12, "{right}");
        // 10 × 1 right triangle: L = √101, A = 5 → 101 / 10.
        let thin = aspect_ratio([0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
        assert!((thin - 10.1).abs() < 1e-12, "{thin}");
        assert_eq!(
            aspect_ratio([0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]),
            f64::INFINITY
        );
    }

    #[test]
    fn shares_and_histogram() {
        let q = quality_of_ratios(vec![1.2, 1.9, 2.0, 4.0, 5.0, 6.0, 12.0, f64::INFINITY]);
        assert_eq!(q.triangles, 8);
        assert_eq!(q.share_below_2, 2.0 / 8.0);
        assert_eq!(q.share_above_5, 3.0 / 8.0);
        assert_eq!(q.histogram, vec![1, 1, 1, 0, 0, 1, 2, 0, 2]);
    }

    #[test]
    fn plan_view_ignores_height() {
        let pos = [
            [0.0, 0.0, 0.0],
            [1.0, 5.0, 0.0],
            [0.5, 0.0, 3f64.sqrt() / 2.0],
        ];
        let plan = mesh_quality(&pos, [[0, 1, 2]], QualitySpace::Plan);
        let surf = mesh_quality(&pos, [[0, 1, 2]], QualitySpace::Surface);
        assert!(plan.median < 1.16 && surf.median > 2.0);
    }
}
