//! The paper's baselines (§V-A): Harris and FAST corners on the pruned skeleton, as OpenCV computes
//! them (`cornerHarris(img, 2, 3, 0.04)` with the usual `> 0.01 · max` test, and
//! `FAST(img, 10, true)`, type 9/16), restricted to skeleton pixels and ordered along the line.

use super::features::PixelPoint;
use super::prune::Skeleton;

/// Harris parameters (OpenCV's `cornerHarris` arguments used by the paper).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HarrisParams {
    /// Harris free parameter k.
    pub k: f32,
    /// A skeleton pixel is a corner when its response exceeds this share of the frame's maximum.
    pub relative_threshold: f32,
}

impl Default for HarrisParams {
    fn default() -> Self {
        HarrisParams {
            k: 0.04,
            relative_threshold: 0.01,
        }
    }
}

/// Reflect-101 index (OpenCV's `BORDER_DEFAULT`): …, 2, 1 | 0, 1, 2, …, n−1 | n−2, ….
#[inline]
fn reflect101(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let mut i = i;
    while i < 0 || i >= n {
        i = if i < 0 { -i } else { 2 * n - 2 - i };
    }
    i as usize
}

/// Harris corners on the skeleton (foreground 1.0, background 0.0): Sobel 3×3 gradients, their
/// products summed over the 2×2 block (OpenCV anchors an even box at (1, 1), so offsets −1 and 0),
/// R = det − k·trace², borders reflected. Only rows near the skeleton can respond, so only they are
/// computed; everything else has R = 0.
pub fn harris(skeleton: &Skeleton, params: &HarrisParams) -> Vec<PixelPoint> {
    let (w, h) = (skeleton.width(), skeleton.height());
    if skeleton.is_empty() {
        return Vec::new();
    }
    let (vmin, vmax) = skeleton
        .pixels()
        .fold((usize::MAX, 0), |(lo, hi), (_, v)| (lo.min(v), hi.max(v)));
    // Gradients are non-zero within 1 px of a skeleton pixel (and of its reflection at a border);
    // the 2×2 box widens that by one more row above.
    let y0 = vmin.saturating_sub(2);
    let y1 = (vmax + 2).min(h - 1);
    let band = y1 - y0 + 1;
    let rows = skeleton.rows();
    let at = |x: isize, y: isize| -> f32 {
        let (x, y) = (reflect101(x, w), reflect101(y, h));
        (rows[x] as usize == y) as u8 as f32
    };
    // Sobel gradients over the band plus one row above (for the 2×2 box).
    let gy0 = y0.saturating_sub(1);
    let gband = y1 - gy0 + 1;
    let mut dxx = vec![0f32; w * gband];
    let mut dxy = vec![0f32; w * gband];
    let mut dyy = vec![0f32; w * gband];
    for gy in 0..gband {
        let y = (gy0 + gy) as isize;
        for x in 0..w as isize {
            let p = |dx: isize, dy: isize| at(x + dx, y + dy);
            let gx = (p(1, -1) + 2.0 * p(1, 0) + p(1, 1)) - (p(-1, -1) + 2.0 * p(-1, 0) + p(-1, 1));
            let gyv =
                (p(-1, 1) + 2.0 * p(0, 1) + p(1, 1)) - (p(-1, -1) + 2.0 * p(0, -1) + p(1, -1));
            let i = gy * w + x as usize;
            dxx[i] = gx * gx;
            dxy[i] = gx * gyv;
            dyy[i] = gyv * gyv;
        }
    }
    let mut response = vec![0f32; w * band];
    let mut max_r = 0f32;
    for by in 0..band {
        let y = y0 + by;
        for x in 0..w {
            let (mut a, mut b, mut c) = (0f32, 0f32, 0f32);
            for oy in [-1isize, 0] {
                for ox in [-1isize, 0] {
                    let gx = reflect101(x as isize + ox, w);
                    let gyr = reflect101(y as isize + oy, h);
                    if gyr < gy0 || gyr > y1 {
                        continue; // outside the band all gradients are zero
                    }
                    let i = (gyr - gy0) * w + gx;
                    a += dxx[i];
                    b += dxy[i];
                    c += dyy[i];
                }
            }
            let r = a * c - b * b - params.k * (a + c) * (a + c);
            response[by * w + x] = r;
            max_r = max_r.max(r);
        }
    }
    if max_r <= 0.0 {
        return Vec::new();
    }
    let limit = params.relative_threshold * max_r;
    skeleton
        .pixels()
        .filter(|&(u, v)| response[(v - y0) * w + u] > limit)
        .map(|(u, v)| PixelPoint::new(u as f32, v as f32))
        .collect()
}

/// FAST parameters (OpenCV's defaults as the paper used them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FastParams {
    /// Intensity difference threshold (the skeleton is drawn 0/255).
    pub threshold: i32,
    /// Non-maximum suppression over the 3×3 neighbourhood.
    pub nonmax: bool,
}

impl Default for FastParams {
    fn default() -> Self {
        FastParams {
            threshold: 10,
            nonmax: true,
        }
    }
}

/// The 16-pixel Bresenham circle of radius 3 in OpenCV's order, as (dx, dy).
const CIRCLE: [(isize, isize); 16] = [
    (0, 3),
    (1, 3),
    (2, 2),
    (3, 1),
    (3, 0),
    (3, -1),
    (2, -2),
    (1, -3),
    (0, -3),
    (-1, -3),
    (-2, -2),
    (-3, -1),
    (-3, 0),
    (-3, 1),
    (-2, 2),
    (-1, 3),
];

/// FAST-9 on the skeleton drawn 0/255: a pixel is a corner when 9 contiguous circle pixels are all
/// brighter than it by more than the threshold, or all darker. Its score is OpenCV's: the largest
/// threshold at which it stays a corner. With suppression a corner must beat all 8 neighbours.
/// A background pixel cannot be a corner here (a pruned skeleton puts at most 7 pixels on a
/// circle), so only skeleton pixels are tested; OpenCV skips a 3-pixel border.
pub fn fast(skeleton: &Skeleton, params: &FastParams) -> Vec<PixelPoint> {
    let (w, h) = (skeleton.width(), skeleton.height());
    let rows = skeleton.rows();
    let value = |x: isize, y: isize| -> i32 {
        if x < 0 || y < 0 || x as usize >= w || y as usize >= h {
            return 0;
        }
        if rows[x as usize] as usize == y as usize {
            255
        } else {
            0
        }
    };
    let score_at = |x: usize, y: usize| -> i32 {
        if x < 3 || y < 3 || x + 3 >= w || y + 3 >= h {
            return 0;
        }
        let p = value(x as isize, y as isize);
        let d: [i32; 16] = CIRCLE.map(|(dx, dy)| p - value(x as isize + dx, y as isize + dy));
        // The best arc of 9: the largest t such that all 9 differences exceed t (darker) or all
        // are below −t (brighter).
        let mut best = 0;
        for start in 0..16 {
            let (mut darker, mut brighter) = (i32::MAX, i32::MAX);
            for k in 0..9 {
                let v = d[(start + k) % 16];
                darker = darker.min(v);
                brighter = brighter.min(-v);
            }
            best = best.max(darker).max(brighter);
        }
        if best > params.threshold { best - 1 } else { 0 }
    };
    let scores: Vec<(usize, usize, i32)> = skeleton
        .pixels()
        .map(|(u, v)| (u, v, score_at(u, v)))
        .collect();
    let by_column: Vec<i32> = {
        let mut c = vec![0; w];
        for &(u, _, s) in &scores {
            c[u] = s;
        }
        c
    };
    let neighbour_score = |x: isize, y: isize| -> i32 {
        if x < 0 || x as usize >= w || rows[x as usize] as isize != y {
            0
        } else {
            by_column[x as usize]
        }
    };
    scores
        .iter()
        .filter(|&&(u, v, s)| {
            s > 0
                && (!params.nonmax
                    || (-1..=1).all(|dx: isize| {
                        (-1..=1).all(|dy: isize| {
                            (dx == 0 && dy == 0)
                                || s > neighbour_score(u as isize + dx, v as isize + dy)
                        })
                    }))
        })
        .map(|&(u, v, _)| PixelPoint::new(u as f32, v as f32))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn skel(rows: &[Option<u16>], h: usize) -> Skeleton {
        Skeleton::from_rows(h, rows)
    }

    #[test]
    fn reflect101_matches_opencv() {
        let got: Vec<usize> = (-3..8).map(|i| reflect101(i, 5)).collect();
        assert_eq!(got, vec![3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1]);
    }

    #[test]
    fn harris_finds_the_corner_of_a_bend_and_not_the_straight_middle() {
        // A horizontal line that bends down 45° at column 20.
        let rows: Vec<Option<u16>> = (0..40)
            .map(|u| Some(if u <= 20 { 10 } else { 10 + (u - 20) as u16 }))
            .collect();
        let corners = harris(&skel(&rows, 40), &HarrisParams::default());
        assert!(
            corners.iter().any(|p| (p.u - 20.0).abs() <= 1.0),
            "{corners:?}"
        );
        assert!(
            !corners.iter().any(|p| (8.0..=12.0).contains(&p.u)),
            "{corners:?}"
        );
    }

    #[test]
    fn fast_finds_bends_and_suppression_keeps_only_strict_maxima() {
        // A horizontal line bending down 45° at column 20.
        let rows: Vec<Option<u16>> = (0..40)
            .map(|u| Some(if u <= 20 { 10 } else { 10 + (u - 20) as u16 }))
            .collect();
        let s = skel(&rows, 40);
        let all = fast(
            &s,
            &FastParams {
                threshold: 10,
                nonmax: false,
            },
        );
        let us: Vec<f32> = all.iter().map(|p| p.u).collect();
        assert!(us.iter().any(|&u| (18.0..=22.0).contains(&u)), "{us:?}");
        assert!(!us.iter().any(|&u| (8.0..=14.0).contains(&u)), "{us:?}");
        // On a 0/255 image every corner scores 254, and OpenCV's suppression is strict: neighbouring
        // corners suppress each other, which is why FAST loses most of the line (paper, Fig. 7a).
        let kept = fast(&s, &FastParams::default());
        assert!(kept.iter().all(|p| all.contains(p)));
        for p in &kept {
            assert!(
                !all.iter()
                    .any(|q| q != p && (q.u - p.u).abs() <= 1.0 && (q.v - p.v).abs() <= 1.0)
            );
        }
        // A straight line is crossed by the circle on opposite sides: two arcs of 7, no corner.
        let straight: Vec<Option<u16>> = (0..40).map(|_| Some(10)).collect();
        assert!(
            fast(
                &skel(&straight, 20),
                &FastParams {
                    threshold: 10,
                    nonmax: false
                }
            )
            .is_empty()
        );
    }

    #[test]
    fn empty_skeleton_gives_no_corners() {
        let s = skel(&[None; 10], 10);
        assert!(harris(&s, &HarrisParams::default()).is_empty());
        assert!(fast(&s, &FastParams::default()).is_empty());
    }
}
