//! Sub-pixel stripe centres: the project's refinement beyond the paper's integer skeleton.
//!
//! The skeleton says which column holds the line and roughly where; the gray values across the
//! stripe say where its centre is. In each skeleton column the contiguous run of pixels above the
//! threshold that contains the skeleton pixel bounds the stripe (so a reflection below the line is
//! ignored like pruning does), and the centroid of `gray − threshold` over it is the centre
//! ([`CentreEstimator::Centroid`], the usual estimator for a saturating Gaussian stripe; a parabola fit
//! to a clipped peak is biased; [`CentreEstimator::HalfMax`] takes the stripe's core only). A centre
//! far from its neighbouring columns' median (a speckle grain, a glint) then takes that median.

use super::bitmap::Bitmap;
use super::features::PixelPoint;
use super::preprocess::RoiView;
use super::prune::Skeleton;

/// How the centre is read from the gray values across the stripe (`--centre-estimator`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CentreEstimator {
    /// The centroid of `gray − threshold` over the run above the global threshold: every lit pixel
    /// counts. The default: the most accurate measured, speckle and sunlight included (the more
    /// pixels, the more speckle averages out), though a background ramp across the stripe pulls it.
    #[default]
    Centroid,
    /// The centroid of `gray − half` over the pixels above half the stripe's own height above its
    /// local background (the darker end of the run): the stripe's core only, whatever the global
    /// threshold, the ambient or a flat, saturated or bloomed top. Unbiased on a sloping background,
    /// but fewer pixels average less speckle, and measured it loses to the centroid on every effect of
    /// a real camera (docs/method.md, "flowtwin's detectors").
    HalfMax,
}

crate::choice!(CentreEstimator {
    Centroid => "centroid", "the centroid of every pixel of the stripe above the threshold";
    HalfMax => "half-max", "the centroid of the stripe's core above half its height";
});

/// Parameters of the refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubpixelParams {
    /// How far (rows) above and below the skeleton pixel the run may extend.
    pub half_window: u16,
    /// The feature points' largest vertical distance (rows) from the sub-pixel line: smaller than
    /// `simplify`'s, since this method is the one the accuracy goals are held to. The floor of
    /// the bound: [`SubpixelParams::noise_factor`] raises it on a noisy line.
    pub epsilon: f64,
    /// The estimator across the stripe.
    pub estimator: CentreEstimator,
    /// A centre further than this many times the frame's centre noise (and at least
    /// [`SubpixelParams::outlier_min_px`]) from the median of its four neighbouring columns is an
    /// outlier (a speckle grain, a glint's bloom) and takes that median (0: no rejection).
    pub outlier_factor: f64,
    /// The smallest distance (rows) that makes a centre an outlier.
    pub outlier_min_px: f64,
    /// The simplification's bound follows the line's measured noise: `epsilon` is raised to this many
    /// times the frame's centre noise (0: the fixed `epsilon`), so a noisy stripe keeps the points its
    /// shape needs rather than one per wiggle.
    pub noise_factor: f64,
    /// A feature point's row from the dense line around it ([`fit_heights`]): a straight-line fit of
    /// up to this many centres on each side, the two sides fitted apart. 0 (the default): the point
    /// keeps its own column's centre, since the fitted points, though nearer the truth themselves in
    /// harsh light, make the polyline through them worse (docs/method.md, "Feature points' heights").
    pub fit_half_window: usize,
}

impl Default for SubpixelParams {
    fn default() -> Self {
        SubpixelParams {
            half_window: 8,
            epsilon: 0.5,
            estimator: CentreEstimator::default(),
            outlier_factor: 5.0,
            outlier_min_px: 1.0,
            noise_factor: 3.0,
            fit_half_window: 0,
        }
    }
}

/// The stripe centres of a skeleton ([`refine`]) and the line's noise across the stripe.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Refined {
    /// One centre per skeleton column, left to right (ROI pixels).
    pub centres: Vec<PixelPoint>,
    /// [`centre_noise`] of the centres before the outliers were replaced, rows.
    pub noise_px: f64,
}

/// The stripe centre of every skeleton column, left to right (ROI pixels). A column whose skeleton
/// pixel is not above the threshold in the gray image (it came from the median's smoothing) keeps
/// the skeleton row. With [`SubpixelParams::outlier_factor`], outliers then take their neighbours'
/// median ([`reject_outliers`]).
///
/// The walk over each column's run is the detector's inner loop and stays one closure, so that the
/// column view, the run's bounds and the two sums are one body the compiler keeps in registers.
pub(crate) fn refine(
    view: &RoiView,
    skeleton: &Skeleton,
    threshold: u8,
    params: &SubpixelParams,
) -> Refined {
    let h = view.height();
    let t = f64::from(threshold);
    let mut centres: Vec<PixelPoint> = skeleton
        .pixels()
        .map(|(u, v0)| {
            let skeleton_row = PixelPoint::new(u as f32, v0 as f32);
            if u >= view.width() || v0 >= h {
                return skeleton_row;
            }
            let col = view.column(u);
            let g0 = col.gray(v0);
            if g0 <= threshold {
                return skeleton_row;
            }
            let lo_limit = v0.saturating_sub(params.half_window as usize);
            let hi_limit = (v0 + params.half_window as usize).min(h - 1);
            // The run above the threshold that holds the skeleton pixel (the stripe, not a reflection
            // below it), weighted by the gray above the threshold as it is walked: every pixel of the
            // run is above it, so the centroid needs no second read. The sums are of integers, exact
            // in u64 as in f64.
            let weight = |g: u8| u64::from(g - threshold);
            let (mut sum_w, mut sum_wv) = (weight(g0), weight(g0) * v0 as u64);
            let (mut top, mut bottom) = (v0, v0);
            while top > lo_limit {
                let g = col.gray(top - 1);
                if g <= threshold {
                    break;
                }
                top -= 1;
                sum_w += weight(g);
                sum_wv += weight(g) * top as u64;
            }
            while bottom < hi_limit {
                let g = col.gray(bottom + 1);
                if g <= threshold {
                    break;
                }
                bottom += 1;
                sum_w += weight(g);
                sum_wv += weight(g) * bottom as u64;
            }
            let (mut sum_w, mut sum_wv) = (sum_w as f64, sum_wv as f64);
            if params.estimator == CentreEstimator::HalfMax {
                // The local background: the darker of the pixels just outside the run.
                let outside = |v: usize| f64::from(col.gray(v));
                let above = if top > 0 { outside(top - 1) } else { t };
                let below = if bottom + 1 < h {
                    outside(bottom + 1)
                } else {
                    t
                };
                let bg = above.min(below).min(t);
                let peak = (top..=bottom)
                    .map(|v| f64::from(col.gray(v)))
                    .fold(0.0, f64::max);
                let floor = (bg + 0.5 * (peak - bg)).max(t);
                (sum_w, sum_wv) = (0.0, 0.0);
                for v in top..=bottom {
                    let g = f64::from(col.gray(v));
                    if g > floor {
                        sum_w += g - floor;
                        sum_wv += (g - floor) * v as f64;
                    }
                }
            }
            if sum_w > 0.0 {
                PixelPoint::new(u as f32, (sum_wv / sum_w) as f32)
            } else {
                skeleton_row
            }
        })
        .collect();
    // The medians once, for the noise and the outliers alike.
    let medians = neighbour_medians(&centres);
    let noise_px = noise_of(&centres, &medians);
    if params.outlier_factor > 0.0 {
        replace_outliers(
            &mut centres,
            &medians,
            noise_px,
            params.outlier_factor,
            params.outlier_min_px,
        );
    }
    Refined { centres, noise_px }
}

/// What a centre's neighbours say it should be: the median of the two columns either side (the
/// four must be adjacent columns, or there is no say). On a straight line of any slope that is the
/// line itself.
fn neighbour_median(c: &[PixelPoint], i: usize) -> Option<f32> {
    if i < 2 || i + 2 >= c.len() {
        return None;
    }
    let u = c[i].u;
    let near = [c[i - 2], c[i - 1], c[i + 1], c[i + 2]];
    let adjacent = near
        .iter()
        .zip([-2.0f32, -1.0, 1.0, 2.0])
        .all(|(p, d)| (p.u - u - d).abs() < 1e-3);
    if !adjacent {
        return None;
    }
    // The middle two of four: the larger of the pairs' minima and the smaller of their maxima.
    let [a, b, c, d] = near.map(|p| p.v);
    let (low, high) = (a.min(b).max(c.min(d)), a.max(b).min(c.max(d)));
    Some(0.5 * (low + high))
}

/// Every centre's [`neighbour_median`].
fn neighbour_medians(centres: &[PixelPoint]) -> Vec<Option<f32>> {
    (0..centres.len())
        .map(|i| neighbour_median(centres, i))
        .collect()
}

/// The line's noise across the stripe, rows: the robust spread (1.4826 × median absolute value) of
/// each centre's distance from its neighbours' median ([`neighbour_median`]); 0 with fewer than 8
/// such columns.
pub fn centre_noise(centres: &[PixelPoint]) -> f64 {
    noise_of(centres, &neighbour_medians(centres))
}

/// [`centre_noise`] with the medians computed.
fn noise_of(centres: &[PixelPoint], medians: &[Option<f32>]) -> f64 {
    let mut d: Vec<f32> = centres
        .iter()
        .zip(medians)
        .filter_map(|(c, m)| m.map(|m| (c.v - m).abs()))
        .collect();
    if d.len() < 8 {
        return 0.0;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f32::total_cmp);
    1.4826 * f64::from(*m)
}

/// Replaces every centre further than `factor` × the line's noise `noise_px` ([`centre_noise`]), and at
/// least `min_px`, from its neighbours' median by that median. Returns how many were replaced.
pub fn reject_outliers(
    centres: &mut [PixelPoint],
    noise_px: f64,
    factor: f64,
    min_px: f64,
) -> usize {
    let medians = neighbour_medians(centres);
    replace_outliers(centres, &medians, noise_px, factor, min_px)
}

/// [`reject_outliers`] with the medians computed (on the centres before any is replaced).
fn replace_outliers(
    centres: &mut [PixelPoint],
    medians: &[Option<f32>],
    noise_px: f64,
    factor: f64,
    min_px: f64,
) -> usize {
    let limit = (factor * noise_px).max(min_px) as f32;
    let mut replaced = 0;
    for (c, m) in centres.iter_mut().zip(medians) {
        if let Some(m) = *m
            && (c.v - m).abs() > limit
        {
            c.v = m;
            replaced += 1;
        }
    }
    replaced
}

/// Gives each feature point (one of `line`'s centres, matched by column) the row the dense line
/// around it says: a least-squares straight line through up to `half` centres on its left ending
/// at it, another through up to `half` on its right starting at it, each evaluated at the point's
/// column, and their mean (one side alone at the end of a piece; the point's own row with fewer
/// than three centres on both sides). The simplification keeps the points where the line deviates
/// most, which on a noisy line are the centres noise pushed furthest; a fit over the neighbours
/// averages that out, and fitting the sides apart keeps a kink's vertex where both sides meet.
/// A piece ends where consecutive centres are more than 1.5 columns apart.
pub fn fit_heights(points: &mut [PixelPoint], line: &[PixelPoint], half: usize) {
    if half == 0 || line.len() < 3 {
        return;
    }
    let mut j = 0;
    for p in points.iter_mut() {
        while j < line.len() && line[j].u < p.u {
            j += 1;
        }
        if j >= line.len() || line[j].u != p.u {
            continue;
        }
        let mut lo = j;
        while lo > 0 && j - lo < half && line[lo].u - line[lo - 1].u <= 1.5 {
            lo -= 1;
        }
        let mut hi = j;
        while hi + 1 < line.len() && hi - j < half && line[hi + 1].u - line[hi].u <= 1.5 {
            hi += 1;
        }
        let fits = [fit_at(&line[lo..=j], p.u), fit_at(&line[j..=hi], p.u)];
        let (sum, n) = fits
            .iter()
            .flatten()
            .fold((0.0, 0), |(s, n), v| (s + v, n + 1));
        if n > 0 {
            p.v = (sum / f64::from(n)) as f32;
        }
    }
}

/// The least-squares line `v(u)` through `points` (at least 3), evaluated at `u`.
fn fit_at(points: &[PixelPoint], u: f32) -> Option<f64> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let mu = points.iter().map(|p| f64::from(p.u)).sum::<f64>() / n;
    let mv = points.iter().map(|p| f64::from(p.v)).sum::<f64>() / n;
    let (mut suu, mut suv) = (0.0, 0.0);
    for p in points {
        let du = f64::from(p.u) - mu;
        suu += du * du;
        suv += du * (f64::from(p.v) - mv);
    }
    if suu <= 0.0 {
        return None;
    }
    Some(mv + suv / suu * (f64::from(u) - mu))
}

/// The centre of the binary stripe in every skeleton column: the midpoint of the run of foreground
/// pixels (before thinning) that holds the skeleton pixel, at most `half_window` rows either way.
///
/// Zhang–Suen leaves the skeleton of an even-width band on one of its two middle rows (the upper one
/// on these stripes), so the pixel skeleton reads about half a pixel high on a flat belt and less on
/// slopes; a tare cannot remove a bias that depends on the slope. The run's midpoint has no such bias
/// and needs only the binary image (no gray values), so it costs a few bit tests per column.
pub(crate) fn run_centres(
    binary: &Bitmap,
    skeleton: &Skeleton,
    half_window: u16,
) -> Vec<PixelPoint> {
    let reach = half_window as isize;
    skeleton
        .pixels()
        .map(|(u, v0)| {
            let (x, y0) = (u as isize, v0 as isize);
            if !binary.get(x, y0) {
                return PixelPoint::new(u as f32, v0 as f32);
            }
            let mut top = y0;
            while top > y0 - reach && binary.get(x, top - 1) {
                top -= 1;
            }
            let mut bottom = y0;
            while bottom < y0 + reach && binary.get(x, bottom + 1) {
                bottom += 1;
            }
            PixelPoint::new(u as f32, 0.5 * (top + bottom) as f32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line_of(f: impl Fn(f32) -> f32, us: impl Iterator<Item = u32>) -> Vec<PixelPoint> {
        us.map(|u| PixelPoint::new(u as f32, f(u as f32))).collect()
    }

    #[test]
    fn fitted_heights_keep_a_kink_and_average_the_noise_out() {
        // A V with its vertex at u = 10 (v = |u − 10|): each side's fit goes through the vertex
        // exactly, so the kink is kept, where one window across it would lift the vertex.
        let v = line_of(|u| (u - 10.0).abs(), 0..=20);
        let mut points = vec![v[0], v[10], v[20]];
        fit_heights(&mut points, &v, 4);
        assert!(points[1].v.abs() < 1e-5, "{:?}", points[1]);
        assert!(points[0].v.abs() - 10.0 < 1e-4 && points[2].v - 10.0 < 1e-4);

        // A flat line at 5 with ±0.3 alternating noise: the point at u = 10 sits on a +0.3 peak;
        // five centres on each side (5.3, 4.7, 5.3, 4.7, 5.3) fit flat at their mean 5.06.
        let noisy = line_of(
            |u| {
                5.0 + if (u as u32).is_multiple_of(2) {
                    0.3
                } else {
                    -0.3
                }
            },
            0..=20,
        );
        let mut points = vec![noisy[10]];
        fit_heights(&mut points, &noisy, 4);
        assert!((points[0].v - 5.06).abs() < 1e-5, "{:?}", points[0]);
    }

    #[test]
    fn a_fit_stays_on_its_own_piece_of_the_line() {
        // Two pieces, u 0..=10 at v = 20 and u 15..=25 at v = 40: the point at u = 10 ends the first
        // piece, so only its left side is fitted (20), not across the gap to 40.
        let mut line = line_of(|_| 20.0, 0..=10);
        line.extend(line_of(|_| 40.0, 15..=25));
        let mut points = vec![line[10], line[11]];
        fit_heights(&mut points, &line, 4);
        assert_eq!((points[0].v, points[1].v), (20.0, 40.0));
        // A point that is not a centre of the line, or a window of 0, is left as it is.
        let mut odd = vec![PixelPoint::new(12.0, 3.0)];
        fit_heights(&mut odd, &line, 4);
        assert_eq!(odd[0].v, 3.0);
        let mut kept = vec![PixelPoint::new(10.0, 7.0)];
        fit_heights(&mut kept, &line, 0);
        assert_eq!(kept[0].v, 7.0);
    }
    use crate::frame::Frame;

    /// A gray column image with a symmetric Gaussian stripe centred at `c` (sub-pixel).
    fn stripe(c: f64, w: u32, h: u32) -> Frame {
        Frame::Gray(::image::GrayImage::from_fn(w, h, |_, y| {
            let d = y as f64 - c;
            ::image::Luma([(10.0 + 300.0 * (-0.5 * (d / 1.8).powi(2)).exp()).min(255.0) as u8])
        }))
    }

    #[test]
    fn centroid_recovers_a_sub_pixel_centre() {
        for &c in &[20.0, 20.25, 20.5, 20.8] {
            let f = stripe(c, 4, 40);
            let view = RoiView::full(&f).expect("view");
            let skel = Skeleton::from_rows(40, &[Some(c.round() as u16); 4]);
            let pts = refine(&view, &skel, 60, &SubpixelParams::default()).centres;
            for p in pts {
                assert!((p.v as f64 - c).abs() < 0.08, "centre {c}: got {}", p.v);
            }
        }
    }

    /// One column: a Gaussian stripe (σ 1.8, `peak` above `bg`) at `c`, clipped at 255, on a
    /// background `bg + ramp·(y − c)` (sunlight falling off across the stripe).
    fn column(c: f64, peak: f64, bg: f64, ramp: f64, h: u32) -> Frame {
        Frame::Gray(::image::GrayImage::from_fn(1, h, |_, y| {
            let d = y as f64 - c;
            let g = bg + ramp * d + peak * (-0.5 * (d / 1.8).powi(2)).exp();
            ::image::Luma([g.clamp(0.0, 255.0) as u8])
        }))
    }

    fn centre_of(f: &Frame, c: f64, estimator: CentreEstimator) -> f64 {
        let view = RoiView::full(f).expect("view");
        let skel = Skeleton::from_rows(f.height() as usize, &[Some(c.round() as u16)]);
        let params = SubpixelParams {
            estimator,
            ..SubpixelParams::default()
        };
        f64::from(refine(&view, &skel, 60, &params).centres[0].v)
    }

    #[test]
    fn half_max_holds_the_centre_on_a_sloping_bright_background() {
        // Sunlight falling off across the stripe, 66 → 34 gray levels over ±8 rows around a
        // threshold of 60: the run's centroid leans to the bright side, the core's does not.
        for &c in &[20.0, 20.3, 20.7] {
            let f = column(c, 200.0, 50.0, -2.0, 40);
            let half = centre_of(&f, c, CentreEstimator::HalfMax);
            let whole = centre_of(&f, c, CentreEstimator::Centroid);
            assert!((half - c).abs() < 0.15, "half-max {half} for {c}");
            assert!(
                (whole - c).abs() > 2.0 * (half - c).abs(),
                "centroid {whole}, half-max {half} for {c}"
            );
        }
    }

    #[test]
    fn half_max_finds_the_middle_of_a_saturated_flat_top() {
        // 600 above the background clips over about 5 rows: the flat top's middle is the centre.
        for &c in &[30.0, 30.25, 30.5] {
            let f = column(c, 600.0, 10.0, 0.0, 60);
            let half = centre_of(&f, c, CentreEstimator::HalfMax);
            assert!((half - c).abs() < 0.15, "flat top: {half} for {c}");
        }
    }

    #[test]
    fn an_outlier_takes_its_neighbours_median_and_the_line_stays() {
        // A line of slope 0.3 with a little alternating noise, and one centre 3 rows off.
        let mut pts: Vec<PixelPoint> = (0..40)
            .map(|u| {
                let wiggle = if u % 2 == 0 { 0.05 } else { -0.05 };
                PixelPoint::new(u as f32, 10.0 + 0.3 * u as f32 + wiggle)
            })
            .collect();
        let clean = pts.clone();
        pts[17].v += 3.0;
        let noise = centre_noise(&pts);
        assert!((0.05..0.2).contains(&noise), "noise {noise}");
        assert_eq!(reject_outliers(&mut pts, noise, 5.0, 1.0), 1);
        assert!(
            (pts[17].v - clean[17].v).abs() < 0.15,
            "{} vs {}",
            pts[17].v,
            clean[17].v
        );
        for (i, (a, b)) in pts.iter().zip(&clean).enumerate() {
            if i != 17 {
                assert_eq!(a.v, b.v, "column {i} kept");
            }
        }
        // A straight line has no noise, and a gap between columns gives no neighbours' say.
        let line: Vec<PixelPoint> = (0..20)
            .map(|u| PixelPoint::new(u as f32, 0.5 * u as f32))
            .collect();
        assert_eq!(centre_noise(&line), 0.0);
        let gapped = [0.0f32, 1.0, 5.0, 6.0, 7.0].map(|u| PixelPoint::new(u, 9.0));
        assert_eq!(neighbour_median(&gapped, 2), None);
    }

    #[test]
    fn a_reflection_below_the_line_is_not_averaged_in() {
        // Line at 10, reflection at 16: separated by dark rows, so only the top run counts.
        let f = Frame::Gray(::image::GrayImage::from_fn(1, 30, |_, y| {
            ::image::Luma([match y {
                9..=11 => 200,
                15..=17 => 250,
                _ => 5,
            }])
        }));
        let view = RoiView::full(&f).expect("view");
        let skel = Skeleton::from_rows(30, &[Some(10)]);
        let p = refine(&view, &skel, 60, &SubpixelParams::default()).centres;
        assert!((p[0].v - 10.0).abs() < 1e-6, "{:?}", p);
    }

    #[test]
    fn run_centre_is_the_midpoint_of_the_stripe_run() {
        // Column 0: an even-width run 10..=15 (centre 12.5) and a reflection at 19..=20 below it;
        // column 1: an odd run 3..=7 (centre 5); column 2: the skeleton pixel is not in the binary.
        let b = Bitmap::from_fn(3, 24, |x, y| match x {
            0 => (10..=15).contains(&y) || (19..=20).contains(&y),
            1 => (3..=7).contains(&y),
            _ => false,
        });
        let skel = Skeleton::from_rows(24, &[Some(12), Some(4), Some(9)]);
        let c = run_centres(&b, &skel, 8);
        assert_eq!(c.len(), 3);
        assert_eq!((c[0].u, c[0].v), (0.0, 12.5));
        assert_eq!((c[1].u, c[1].v), (1.0, 5.0));
        assert_eq!((c[2].u, c[2].v), (2.0, 9.0));
        // The window bounds the run: 2 rows either way of row 12 → 10..=14.
        assert_eq!(run_centres(&b, &skel, 2)[0].v, 12.0);
    }
}
