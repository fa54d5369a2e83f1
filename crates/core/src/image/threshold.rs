//! The frame's threshold (paper §III-A: "an empirical threshold", one gray level for every frame).
//!
//! A fixed level is right for a housed scanner, whose background stays dark. Under bright or
//! uneven ambient light (an open belt, sunlight through the housing) the background itself rises
//! above it, the binary image fills with background, and no laser line can be read. The
//! background-aware threshold keeps the paper's level as its floor and raises it, on such a frame
//! only, to just above the background: the level that all but the brightest few per cent of the
//! background stay under, plus a multiple of the sensor noise measured on the same frame.
//!
//! The background is read so that the line cannot take part in it, however much of the ROI it
//! covers: each sample is the darkest of a pixel and the samples [`BackgroundParams::reach`] rows
//! above and below it. The laser line (and a dust mote, a glint) is thinner than that, so one of
//! the three is off it; ambient light, gradients and a sunlit patch are smooth over those rows and
//! are read as they are.

use super::preprocess::{RoiView, luma};

/// How a frame's threshold is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThresholdMode {
    /// The paper's: the configured threshold on every frame.
    Fixed,
    /// The configured threshold, raised on a frame whose background reaches it ([`frame_threshold`]).
    #[default]
    Background,
}

crate::choice!(ThresholdMode {
    Fixed => "fixed", "the configured threshold on every frame (the paper's global threshold)";
    Background => "background", "the configured threshold, raised above a bright frame's background";
});

/// How the background-aware threshold reads a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackgroundParams {
    /// The share of the background samples at or below the background level: the rest is the
    /// brightest of the background (the top of a sunlit patch) and the noise's tail.
    pub quantile: f64,
    /// Rows above and below a sample whose samples are read with it (a multiple of `row_step`):
    /// more than half the thickest stripe.
    pub reach: usize,
    /// Gray levels above the background level per unit of the frame's noise.
    pub noise_factor: f64,
    /// The fewest gray levels between the background level and the threshold.
    pub min_margin: f64,
    /// Every `row_step`-th row is sampled: the cost is in the rows read, since a row's cache lines
    /// are fetched whichever of its pixels are sampled.
    pub row_step: usize,
    /// Every `column_step`-th pixel of a sampled row.
    pub column_step: usize,
}

impl Default for BackgroundParams {
    fn default() -> Self {
        BackgroundParams {
            quantile: 0.96,
            reach: 16,
            noise_factor: 4.0,
            min_margin: 8.0,
            row_step: 16,
            column_step: 8,
        }
    }
}

/// What [`frame_threshold`] found on a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameThreshold {
    /// The threshold the frame is binarised with.
    pub threshold: u8,
    /// The background level: the [`BackgroundParams::quantile`] of the background samples.
    pub background: u8,
    /// The sensor noise, gray levels: from the differences of horizontally neighbouring pixels,
    /// which a smooth background (gradients, a sunlit patch) leaves out.
    pub noise: f64,
}

/// The threshold of one frame: `base` for [`ThresholdMode::Fixed`]; for
/// [`ThresholdMode::Background`] the larger of `base` and the background level plus
/// `max(noise_factor × noise, min_margin)`, at most 254 (a pixel must be strictly above it).
/// Reads a sixteenth of the rows (32 of a 500-row ROI).
pub fn frame_threshold(
    view: &RoiView,
    base: u8,
    mode: ThresholdMode,
    params: &BackgroundParams,
) -> FrameThreshold {
    if mode == ThresholdMode::Fixed {
        return FrameThreshold {
            threshold: base,
            background: 0,
            noise: 0.0,
        };
    }
    let (w, h, c) = (view.width(), view.height(), view.channels());
    let (step, column_step) = (params.row_step.max(1), params.column_step.max(1));
    let gray = |row: &[u8], x: usize| {
        if c == 1 {
            row[x]
        } else {
            luma(row[3 * x], row[3 * x + 1], row[3 * x + 2])
        }
    };
    // The samples on a grid of every `row_step`-th row and `column_step`-th column, each with its right-hand neighbour
    // for the noise; the background of a sample is then the darkest of it and the samples `apart`
    // grid rows above and below, so no pixel is read twice.
    let columns = w.saturating_sub(1).div_ceil(column_step);
    let rows = h.div_ceil(step);
    // Four histograms filled in turn and summed: most samples fall in a few bins, and one
    // histogram would make every increment wait for the one before.
    let mut grid = vec![0u8; rows * columns];
    let mut diffs = [[0u32; 256]; 4];
    for (r, y) in (0..h).step_by(step).enumerate() {
        let row = view.row(y);
        let cells = &mut grid[r * columns..(r + 1) * columns];
        for (k, (cell, x)) in cells
            .iter_mut()
            .zip((0..w.saturating_sub(1)).step_by(column_step))
            .enumerate()
        {
            let (a, b) = (gray(row, x), gray(row, x + 1));
            *cell = a;
            diffs[k & 3][usize::from(a.abs_diff(b))] += 1;
        }
    }
    let apart = (params.reach / step).max(1);
    let mut levels = [[0u32; 256]; 4];
    for r in 0..rows {
        let here = &grid[r * columns..(r + 1) * columns];
        let above = r
            .checked_sub(apart)
            .map(|a| &grid[a * columns..(a + 1) * columns]);
        let below =
            (r + apart < rows).then(|| &grid[(r + apart) * columns..(r + apart + 1) * columns]);
        for (k, &g) in here.iter().enumerate() {
            let mut background = g;
            if let Some(a) = above {
                background = background.min(a[k]);
            }
            if let Some(b) = below {
                background = background.min(b[k]);
            }
            levels[k & 3][usize::from(background)] += 1;
        }
    }
    let merge = |h: &[[u32; 256]; 4]| {
        let mut out = [0u32; 256];
        for part in h {
            for (o, v) in out.iter_mut().zip(part) {
                *o += v;
            }
        }
        out
    };
    let (levels, diffs) = (merge(&levels), merge(&diffs));
    let n = (rows * columns) as u32;
    if n == 0 {
        return FrameThreshold {
            threshold: base,
            background: 0,
            noise: 0.0,
        };
    }
    let quantile_of = |hist: &[u32; 256], q: f64| {
        let want = (q.clamp(0.0, 1.0) * f64::from(n)).ceil().max(1.0) as u32;
        let mut seen = 0;
        for (level, &count) in hist.iter().enumerate() {
            seen += count;
            if seen >= want {
                return level as u8;
            }
        }
        255
    };
    let background = quantile_of(&levels, params.quantile);
    // The median |a − b| of two independent samples of N(μ, σ²) is 0.6745 · √2 · σ = 0.954 σ; the
    // line, salt and dust are a few per cent of the pairs and barely move a median.
    let noise = f64::from(quantile_of(&diffs, 0.5)) / 0.954;
    let margin = (params.noise_factor * noise).max(params.min_margin);
    let raised = (f64::from(background) + margin).round().min(254.0) as u8;
    FrameThreshold {
        threshold: base.max(raised),
        background,
        noise,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Frame;

    fn gray_frame(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> Frame {
        Frame::Gray(::image::GrayImage::from_fn(w, h, |x, y| {
            ::image::Luma([f(x, y)])
        }))
    }

    /// The frame's threshold with the default parameters and a floor of 60.
    fn raised(view: &RoiView) -> FrameThreshold {
        frame_threshold(
            view,
            60,
            ThresholdMode::Background,
            &BackgroundParams::default(),
        )
    }

    /// A deterministic ±`a` pattern: the two neighbours of a pixel differ by 0 or 2a, half each.
    fn noise(x: u32, y: u32, a: i32) -> i32 {
        if (x / 2 + y).is_multiple_of(2) { a } else { -a }
    }

    #[test]
    fn a_dark_frame_keeps_the_configured_threshold() {
        // Background 20 ± 2 with a bright line on row 50: the background level is 22, the
        // noise small, 22 + 8 < 60.
        let f = gray_frame(200, 100, |x, y| {
            if y == 50 {
                250
            } else {
                (20 + noise(x, y, 2)) as u8
            }
        });
        let view = RoiView::full(&f).expect("view");
        let t = raised(&view);
        assert_eq!(t.threshold, 60);
        assert_eq!(t.background, 22);
        assert_eq!(
            frame_threshold(
                &view,
                60,
                ThresholdMode::Fixed,
                &BackgroundParams::default()
            )
            .threshold,
            60
        );
    }

    #[test]
    fn a_bright_background_raises_it_above_the_background_and_below_the_line() {
        // Background 90 ± 6. The pattern changes sign every two columns, so of the sampled pairs
        // (x, x + 1) with x a multiple of 8, x and x + 1 share a sign: the noise reads 0 and the
        // margin is the minimum, 8: 96 + 8 = 104. Rows 16 apart share the sign too.
        // The line is 19 rows thick (10 % of the frame, far above the quantile's 4 %), yet the
        // sampled row on it (48) reads background 16 rows above and below.
        let f = gray_frame(400, 200, |x, y| {
            if (41..=59).contains(&y) {
                230
            } else {
                (90 + noise(x, y, 6)) as u8
            }
        });
        let view = RoiView::full(&f).expect("view");
        let t = raised(&view);
        assert_eq!(t.background, 96);
        assert_eq!(t.threshold, 104);
        // Every background pixel is at or below it, the line above it.
        assert!(t.threshold >= 96 && t.threshold < 230);
    }

    #[test]
    fn the_margin_follows_the_measured_noise() {
        // Independent-looking noise: a hash of the position, uniform in [−12, 12] (σ = 7.2). The
        // median neighbour difference of a uniform on a width-24 range is 24 (1 − 1/√2) = 7.0,
        // read as noise 7.0 / 0.954 = 7.4; the margin 4 × 7.4 ≈ 29 is far above the minimum.
        let f = gray_frame(800, 200, |x, y| {
            let hsh = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503))
                .wrapping_mul(2_246_822_519)
                >> 16;
            (100 + (hsh % 25) as i32 - 12) as u8
        });
        let view = RoiView::full(&f).expect("view");
        let t = raised(&view);
        assert!((5.5..9.0).contains(&t.noise), "{t:?}");
        let margin = f64::from(t.threshold) - f64::from(t.background);
        assert!((margin - 4.0 * t.noise).abs() <= 1.0, "{t:?}");
        // The background level: the 96th percentile of the darkest of three values uniform in
        // 88..=112, where (1 − F)³ = 0.04: F = 0.66, 88 + 0.66 · 25 ≈ 104.
        assert!((102..=106).contains(&t.background), "{t:?}");
    }

    #[test]
    fn a_white_frame_caps_the_threshold_below_255() {
        let f = gray_frame(64, 64, |_, _| 255);
        let view = RoiView::full(&f).expect("view");
        let t = raised(&view);
        assert_eq!(t.threshold, 254);
    }
}
