//! The whole image stage for one frame: ROI view → binary → skeleton → pruned skeleton → features.

use std::time::Instant;

use super::bitmap::Bitmap;
use super::continuity;
use super::corners::{self, FastParams, HarrisParams};
use super::features::{self, PaperParams, PixelPoint, SimplifyParams};
use super::path::{self, PathParams};
use super::preprocess::{self, PreprocessError, PreprocessParams, RoiView};
use super::prune::{self, Skeleton};
use super::subpixel::{self, SubpixelParams};
use super::thin;
use crate::frame::{Frame, Roi};

/// The feature detector (`--method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Algorithm 1 of the paper (§III-C), step 2 in its literal wording: a point is dropped when its
    /// class equals the previous S1 point's, wherever that lies.
    Paper,
    /// Algorithm 1 with step 2 read as the paper's prose puts it ("the same slope parameter as their
    /// adjacent points"): the class is compared with the previous S1 point only when it is an
    /// 8-neighbour, so every staircase step reaches step 3, whose c31 and c32 tests then choose.
    #[serde(rename = "paper-adjacent")]
    PaperAdjacent,
    /// Harris corners on the skeleton (the paper's baseline).
    Harris,
    /// FAST-9 corners on the skeleton (the paper's baseline).
    Fast,
    /// The project's error-bounded polyline simplification of the skeleton.
    Simplify,
    /// The project's best: sub-pixel stripe centres per skeleton column, then the same
    /// error-bounded simplification over them. The default: the most accurate detector measured
    /// (docs/accuracy.md).
    #[default]
    Subpixel,
}

crate::choice!(Method {
    Paper => "paper", "Algorithm 1 of the paper, step 2 as worded (§III-C)";
    PaperAdjacent => "paper-adjacent", "Algorithm 1 with step 2 on adjacent points only";
    Harris => "harris", "Harris corners on the skeleton (the paper's baseline)";
    Fast => "fast", "FAST-9 corners on the skeleton (the paper's baseline)";
    Simplify => "simplify", "the skeleton simplified within an error bound";
    Subpixel => "subpixel", "sub-pixel stripe centres simplified within an error bound";
});

/// Every parameter of the image stage, with the paper's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageParams {
    pub preprocess: PreprocessParams,
    pub method: Method,
    pub paper: PaperParams,
    pub simplify: SimplifyParams,
    pub harris: HarrisParams,
    pub fast: FastParams,
    pub subpixel: SubpixelParams,
    /// Keep the binary image in the result (for the debug layer); costs a copy.
    pub keep_binary: bool,
    /// The full-resolution line areas and volume are measured on (areas and volume come from the
    /// full-resolution profile, whatever the detector).
    pub centre_line: CentreLine,
    /// Skeleton components smaller than this (pixels) that lie above other skeleton pixels (dust, specks
    /// of light above the line): removed before the topmost rule, only counted with the path, which
    /// passes over them by itself (the dusty-frame warning); 0 keeps and counts nothing, as the paper.
    /// The default trades dust taken for the line against pieces of a faint line removed with it
    /// (docs/method.md, "The small-piece filter"). Not used by `subpixel` on the stripe
    /// ([`LineSource::Stripe`]), which counts the specks its path passed over.
    pub min_component_px: usize,
    /// Short pieces of the pruned line far from the line around them (dust, glints, a reflection in a
    /// gap of the line) are replaced by the line below them or dropped
    /// ([`continuity::reject_outlier_pieces`]; `max_piece_px` 0 is the paper).
    pub continuity: continuity::ContinuityParams,
    /// How the line is chosen among the thinned skeleton's pixels of each column (`--line-choice`).
    pub line_choice: LineChoice,
    /// The costs of [`LineChoice::Path`].
    pub path: PathParams,
    /// What `subpixel` chooses its line among (`--line-source`).
    pub line_source: LineSource,
    /// The costs of [`LineChoice::Path`] over a binary stripe ([`LineSource::Stripe`]).
    pub stripe_path: PathParams,
}

impl Default for ImageParams {
    fn default() -> Self {
        ImageParams {
            preprocess: PreprocessParams::default(),
            method: Method::default(),
            paper: PaperParams::default(),
            simplify: SimplifyParams::default(),
            harris: HarrisParams::default(),
            fast: FastParams::default(),
            subpixel: SubpixelParams::default(),
            keep_binary: false,
            centre_line: CentreLine::default(),
            min_component_px: 6,
            continuity: continuity::ContinuityParams::default(),
            line_choice: LineChoice::default(),
            path: PathParams::default(),
            line_source: LineSource::default(),
            stripe_path: PathParams::on_stripe(),
        }
    }
}

/// What [`Method::Subpixel`] chooses the line among before it reads the centres (`--line-source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LineSource {
    /// The binary stripe's vertical runs, without thinning: each column's run stands for the column
    /// with its middle row, where the centroid starts ([`path::choose_line_on_stripe`]). What a
    /// profiler's per-column peak search does; the skeleton only ever told the centroid which run to
    /// read. The default: no thinning and no small-piece walk, so far fewer instructions, and rows as
    /// accurate or better (docs/method.md, "Line source"). With the
    /// path line choice only: the paper's topmost rule reads from the skeleton, whose small specks are
    /// removed first ([`ImageParams::min_component_px`]); on the stripe a speck would win its columns.
    #[default]
    Stripe,
    /// The thinned, pruned skeleton's pixels (§III-B), as every other detector.
    Skeleton,
}

crate::choice!(LineSource {
    Stripe => "stripe", "the binary stripe's runs per column, without thinning";
    Skeleton => "skeleton", "the thinned, pruned skeleton (§III-B)";
});

/// How the laser line is chosen among the skeleton pixels of each column after thinning (`--line-choice`).
/// Either way the small pieces above the line go first ([`ImageParams::min_component_px`]) and the
/// continuity test runs after ([`ImageParams::continuity`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LineChoice {
    /// The topmost pixel of each column (paper §III-B: lower lines are interference).
    Topmost,
    /// The best path through every candidate of each column ([`path::choose_line`]): covering columns
    /// pays, jumps and breaks cost, the upper of two candidates is preferred; a speck above the line or a
    /// reflection in a gap is an excursion the path does not take. The default: on clean scenes it
    /// gives the topmost rule's line exactly, on dusty ones better rows and volume, for a few
    /// microseconds more a frame (docs/method.md, "The path line choice").
    #[default]
    Path,
}

crate::choice!(LineChoice {
    Topmost => "topmost", "the topmost pixel of each column (§III-B)";
    Path => "path", "the best path through every candidate of each column";
});

/// Which full-resolution line cross-sections and volume are computed from, for the detectors that work
/// on the integer skeleton (`subpixel` always uses its own sub-pixel line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CentreLine {
    /// The pruned skeleton's pixels (the paper's line). Zhang–Suen puts it about half a pixel above
    /// the stripe's centre on a flat belt and less on slopes, a bias a tare removes only in part
    /// (docs/method.md, "Areas and volume come from the stripe's centre line").
    Skeleton,
    /// The midpoint of the binary stripe's run in each skeleton column (half-pixel steps, unbiased;
    /// a few bit tests per column).
    Run,
    /// The gray-weighted centroid of the stripe's run in each skeleton column, as `subpixel` computes
    /// it: the most accurate of the three, for more instructions than either (docs/method.md, "Areas
    /// and volume come from the stripe's centre line").
    #[default]
    Gray,
}

crate::choice!(CentreLine {
    Skeleton => "skeleton", "the pruned skeleton's pixels (the paper's line)";
    Run => "run", "the midpoint of the binary stripe's run in each column";
    Gray => "gray", "the gray-weighted centroid of the stripe's run in each column";
});

/// Wall time of each step, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct StageTimings {
    pub binarize_us: f64,
    pub thin_us: f64,
    pub prune_us: f64,
    pub features_us: f64,
}

impl StageTimings {
    /// The times between the stage's five instants: start, binarised, thinned, line chosen, done.
    fn between([t0, t1, t2, t3, t4]: [Instant; 5]) -> StageTimings {
        let us = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e6;
        StageTimings {
            binarize_us: us(t0, t1),
            thin_us: us(t1, t2),
            prune_us: us(t2, t3),
            features_us: us(t3, t4),
        }
    }

    pub fn total_us(&self) -> f64 {
        self.binarize_us + self.thin_us + self.prune_us + self.features_us
    }
}

/// What the image stage makes of one frame.
#[derive(Debug, Clone)]
pub struct FrameFeatures {
    /// The binarised ROI, when [`ImageParams::keep_binary`] asked for it.
    pub binary: Option<Bitmap>,
    /// The skeleton after thinning and pruning.
    pub skeleton: Skeleton,
    /// Feature points in ROI pixels, left to right.
    pub features: Vec<PixelPoint>,
    /// The full-resolution line the features stand for, one point per skeleton column (sub-pixel
    /// centres with [`Method::Subpixel`], the skeleton pixels otherwise): what the error area of
    /// Table I is measured against.
    pub dense: Vec<PixelPoint>,
    /// The full-resolution stripe centre line ([`ImageParams::centre_line`]), one point per skeleton
    /// column: what cross-sections, volume and the tare are computed from.
    pub centre_line: Vec<PixelPoint>,
    /// Small skeleton pieces above the line ([`ImageParams::min_component_px`]): removed before the
    /// topmost rule, passed over by the path.
    pub specks_left_out: usize,
    /// The threshold this frame was binarised with ([`PreprocessParams::frame_threshold`]).
    pub threshold: u8,
    pub timings: StageTimings,
}

impl FrameFeatures {
    /// The result for a frame that could not be read: no skeleton, no features.
    pub fn empty() -> FrameFeatures {
        FrameFeatures {
            binary: None,
            skeleton: Skeleton::from_rows(0, &[]),
            features: Vec::new(),
            dense: Vec::new(),
            centre_line: Vec::new(),
            specks_left_out: 0,
            threshold: 0,
            timings: StageTimings::default(),
        }
    }
}

/// Runs the image stage on a ROI view, its threshold chosen for the frame
/// ([`PreprocessParams::frame_threshold`]; the time it takes counts as binarisation's).
pub fn detect(view: &RoiView, params: &ImageParams) -> FrameFeatures {
    let t0 = Instant::now();
    let threshold = params.preprocess.frame_threshold(view).threshold;
    let mut out = detect_at(view, params, threshold);
    out.timings.binarize_us += t0.elapsed().as_secs_f64() * 1e6 - out.timings.total_us();
    out
}

/// [`detect`] with the frame's threshold already chosen.
pub fn detect_at(view: &RoiView, params: &ImageParams, threshold: u8) -> FrameFeatures {
    if params.method == Method::Subpixel
        && params.line_source == LineSource::Stripe
        && params.line_choice == LineChoice::Path
    {
        return detect_on_stripe(view, params, threshold);
    }
    let t0 = Instant::now();
    let binary = preprocess::binarize(view, threshold);
    let t1 = Instant::now();
    let kept = params.keep_binary.then(|| binary.clone());
    // The centre line's run midpoints need the stripe before thinning.
    let unthinned =
        (params.centre_line == CentreLine::Run && !params.keep_binary).then(|| binary.clone());
    let mut thinned = binary;
    thin::thin_in_place(&mut thinned);
    thin::remove_staircases(&mut thinned);
    let t2 = Instant::now();
    // The small-piece filter keeps specks above the line from being taken for it by the topmost rule. The
    // path passes over them by itself, and removing them first would cost it pieces of a faint line
    // (docs/method.md, "The small-piece filter"), so with the path they are only counted, for the
    // dusty warning.
    let specks_left_out = match params.line_choice {
        LineChoice::Topmost => {
            prune::remove_small_components(&mut thinned, params.min_component_px)
        }
        LineChoice::Path if params.min_component_px > 1 => {
            prune::remove_small_components(&mut thinned.clone(), params.min_component_px)
        }
        LineChoice::Path => 0,
    };
    let mut skeleton = match params.line_choice {
        LineChoice::Topmost => prune::topmost_per_column(&thinned),
        LineChoice::Path => path::choose_line(&thinned, &params.path),
    };
    continuity::reject_outlier_pieces(&mut skeleton, &thinned, &params.continuity);
    let t3 = Instant::now();
    let (features, dense) = if params.method == Method::Subpixel {
        subpixel_features(view, &skeleton, params, threshold)
    } else {
        let dense = skeleton
            .pixels()
            .map(|(u, v)| PixelPoint::new(u as f32, v as f32))
            .collect();
        (detect_on_skeleton(&skeleton, params), dense)
    };
    let centre_line = match (params.method, params.centre_line) {
        (Method::Subpixel, _) | (_, CentreLine::Skeleton) => dense.clone(),
        (_, CentreLine::Gray) => {
            subpixel::refine(view, &skeleton, threshold, &params.subpixel).centres
        }
        (_, CentreLine::Run) => match unthinned.as_ref().or(kept.as_ref()) {
            Some(binary) => subpixel::run_centres(binary, &skeleton, params.subpixel.half_window),
            None => dense.clone(),
        },
    };
    FrameFeatures {
        binary: kept,
        skeleton,
        features,
        dense,
        centre_line,
        specks_left_out,
        threshold,
        timings: StageTimings::between([t0, t1, t2, t3, Instant::now()]),
    }
}

/// `subpixel`'s feature points and the sub-pixel line they stand for, from the line's column rows.
fn subpixel_features(
    view: &RoiView,
    line: &Skeleton,
    params: &ImageParams,
    threshold: u8,
) -> (Vec<PixelPoint>, Vec<PixelPoint>) {
    let refined = subpixel::refine(view, line, threshold, &params.subpixel);
    let dense = refined.centres;
    // The bound follows the line's own noise, so a noisy stripe is not chased wiggle by wiggle.
    let simplify = SimplifyParams {
        epsilon: params
            .subpixel
            .epsilon
            .max(params.subpixel.noise_factor * refined.noise_px),
        ..params.simplify
    };
    let mut points = features::simplify_points(&dense, &simplify);
    subpixel::fit_heights(&mut points, &dense, params.subpixel.fit_half_window);
    (points, dense)
}

/// [`detect`] for `subpixel` on the binary stripe ([`LineSource::Stripe`] with [`LineChoice::Path`]): no
/// thinning; the line is chosen among the stripe's runs, its rows are the runs' middles, and the centres
/// are read from there.
fn detect_on_stripe(view: &RoiView, params: &ImageParams, threshold: u8) -> FrameFeatures {
    let t0 = Instant::now();
    let (binary, occupied) = preprocess::binarize_occupied(view, threshold);
    let t1 = Instant::now();
    let chosen = path::choose_line_on_stripe_in(&binary, &occupied, &params.stripe_path);
    let (mut skeleton, specks_left_out) = (chosen.line, chosen.specks);
    // The continuity test's pieces run on across the gaps the path steps over for free
    // ([`continuity::ContinuityParams::chain_gap_px`]). A replaced piece takes the next foreground pixel
    // below it on the line's level: the top of a run, moved to the run's middle as the path's rows are.
    let chained = continuity::ContinuityParams {
        chain_gap_px: params.stripe_path.max_gap,
        chain_slope: params.stripe_path.gap_slope,
        ..params.continuity
    };
    if continuity::reject_outlier_pieces(&mut skeleton, &binary, &chained) > 0 {
        prune::centre_on_runs(&mut skeleton, &binary);
    }
    let t3 = Instant::now();
    let (features, dense) = subpixel_features(view, &skeleton, params, threshold);
    FrameFeatures {
        binary: params.keep_binary.then_some(binary),
        skeleton,
        features,
        centre_line: dense.clone(),
        dense,
        specks_left_out,
        threshold,
        // No thinning.
        timings: StageTimings::between([t0, t1, t1, t3, Instant::now()]),
    }
}

/// The chosen detector on an already pruned skeleton ([`Method::Subpixel`] needs the gray image
/// and falls back to [`Method::Simplify`] here).
fn detect_on_skeleton(skeleton: &Skeleton, params: &ImageParams) -> Vec<PixelPoint> {
    match params.method {
        Method::Paper => features::paper(skeleton, &params.paper),
        Method::PaperAdjacent => {
            features::paper_with(skeleton, &params.paper, features::SameClass::Adjacent)
        }
        Method::Harris => corners::harris(skeleton, &params.harris),
        Method::Fast => corners::fast(skeleton, &params.fast),
        Method::Simplify | Method::Subpixel => features::simplify(skeleton, &params.simplify),
    }
}

/// Runs the image stage on the ROI of a full frame. Errors when the ROI does not fit the frame.
pub fn process_frame(
    frame: &Frame,
    roi: Roi,
    params: &ImageParams,
) -> Result<FrameFeatures, PreprocessError> {
    Ok(detect(&RoiView::new(frame, roi)?, params))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A gray frame with a 5-px-thick bright line at row `base + slope·u`, plus isolated salt noise.
    fn stripe_frame(w: u32, h: u32) -> Frame {
        let img = ::image::GrayImage::from_fn(w, h, |x, y| {
            let centre = 40.0 + 0.25 * x as f64;
            let salt = (x * 7919 + y * 104729) % 997 == 0;
            if (y as f64 - centre).abs() <= 2.0 || salt {
                ::image::Luma([220])
            } else {
                ::image::Luma([15])
            }
        });
        Frame::Gray(img)
    }

    #[test]
    fn a_clean_line_gives_a_skeleton_on_its_centre_and_few_features() {
        let frame = stripe_frame(300, 120);
        let out =
            process_frame(&frame, Roi::full(300, 120), &ImageParams::default()).expect("fits");
        // The median removes the salt, so every column has exactly one pixel near the centre line.
        assert!(out.skeleton.len() >= 290, "{}", out.skeleton.len());
        for (u, v) in out.skeleton.pixels() {
            let centre = 40.0 + 0.25 * u as f64;
            assert!(
                (v as f64 - centre).abs() <= 1.5,
                "column {u}: {v} vs {centre}"
            );
        }
        for &method in <Method as crate::choice::Choice>::ALL {
            let p = ImageParams {
                method,
                ..Default::default()
            };
            let f = detect_on_skeleton(&out.skeleton, &p);
            assert!(
                f.windows(2).all(|w| w[0].u < w[1].u),
                "{method}: sorted along the line"
            );
            if matches!(method, Method::Paper | Method::Simplify | Method::Subpixel) {
                assert!(
                    f.len() >= 2 && f.len() < out.skeleton.len() / 4,
                    "{method}: {}",
                    f.len()
                );
            }
        }
    }

    #[test]
    fn both_line_sources_read_the_same_centres_on_a_clean_stripe() {
        let frame = stripe_frame(300, 120);
        let view = RoiView::full(&frame).expect("view");
        let run = |line_source| {
            let params = ImageParams {
                method: Method::Subpixel,
                line_source,
                ..Default::default()
            };
            detect(&view, &params)
        };
        let (stripe, skeleton) = (run(LineSource::Stripe), run(LineSource::Skeleton));
        // Thinning shortens the line at its ends; in every column of the skeleton's line both read the
        // same run of the stripe, whose centroid is its middle (a flat stripe 4–5 px thick).
        assert!(skeleton.dense.len() >= 290 && stripe.dense.len() >= skeleton.dense.len());
        for p in &skeleton.dense {
            let q = stripe.dense.iter().find(|q| q.u == p.u).expect("column");
            assert!(
                (p.v - q.v).abs() < 1e-4,
                "column {}: {} vs {}",
                p.u,
                p.v,
                q.v
            );
            let centre = 40.0 + 0.25 * p.u;
            assert!(
                (q.v - centre).abs() <= 0.5,
                "column {}: {} vs {centre}",
                p.u,
                q.v
            );
        }
        // Its line is the runs' middles, and nothing was thinned.
        for (u, v) in stripe.skeleton.pixels() {
            assert!(
                (v as f32 - (40.0 + 0.25 * u as f32)).abs() <= 1.0,
                "column {u}: {v}"
            );
        }
        assert_eq!((stripe.timings.thin_us, stripe.specks_left_out), (0.0, 0));
        assert_eq!(stripe.centre_line, stripe.dense);
        // The paper's topmost rule reads from the skeleton whatever the line source.
        let topmost = |line_source| {
            let params = ImageParams {
                method: Method::Subpixel,
                line_choice: LineChoice::Topmost,
                line_source,
                ..Default::default()
            };
            detect(&view, &params)
        };
        let (a, b) = (topmost(LineSource::Stripe), topmost(LineSource::Skeleton));
        assert_eq!((&a.skeleton, &a.dense), (&b.skeleton, &b.dense));
    }

    #[test]
    fn frames_without_a_line_give_empty_results() {
        let dark = Frame::Gray(::image::GrayImage::from_pixel(64, 32, ::image::Luma([10])));
        let out = process_frame(&dark, Roi::full(64, 32), &ImageParams::default()).expect("fits");
        assert!(out.skeleton.is_empty() && out.features.is_empty());
        // All white: one blob, thinned to a line; no panic, at most one pixel per column.
        let white = Frame::Rgb(::image::RgbImage::from_pixel(
            64,
            32,
            ::image::Rgb([255, 255, 255]),
        ));
        let out = process_frame(&white, Roi::full(64, 32), &ImageParams::default()).expect("fits");
        assert!(out.skeleton.len() <= 64);
        // A ROI outside the frame is an error, not a panic.
        assert!(matches!(
            process_frame(
                &dark,
                Roi {
                    x: 60,
                    y: 0,
                    width: 10,
                    height: 10
                },
                &ImageParams::default()
            ),
            Err(PreprocessError::RoiOutside { .. })
        ));
        let empty = Frame::Gray(::image::GrayImage::new(0, 0));
        assert!(matches!(
            process_frame(&empty, Roi::full(0, 0), &ImageParams::default()),
            Err(PreprocessError::EmptyFrame { .. })
        ));
    }

    #[test]
    fn the_run_centre_line_has_no_half_pixel_bias_on_an_even_stripe() {
        // A flat 6-px stripe on rows 40..=45: its centre is row 42.5; the skeleton sits on a middle row.
        let frame = Frame::Gray(::image::GrayImage::from_fn(120, 80, |_, y| {
            ::image::Luma([if (40..=45).contains(&y) { 220 } else { 15 }])
        }));
        let view = RoiView::full(&frame).expect("view");
        let inner = |pts: &[PixelPoint]| -> Vec<f32> {
            pts.iter()
                .filter(|p| (5.0..115.0).contains(&p.u))
                .map(|p| p.v)
                .collect()
        };
        let run = detect(
            &view,
            &ImageParams {
                method: Method::Paper,
                centre_line: CentreLine::Run,
                ..Default::default()
            },
        );
        let rows = inner(&run.centre_line);
        assert!(rows.len() > 100, "{} columns", rows.len());
        assert!(rows.iter().all(|&v| v == 42.5), "{rows:?}");
        let skeleton = detect(
            &view,
            &ImageParams {
                method: Method::Paper,
                centre_line: CentreLine::Skeleton,
                ..Default::default()
            },
        );
        let rows = inner(&skeleton.centre_line);
        assert!(rows.iter().all(|&v| v == 42.0 || v == 43.0), "{rows:?}");
        let gray = detect(&view, &ImageParams::default());
        assert!(
            inner(&gray.centre_line)
                .iter()
                .all(|&v| (v - 42.5).abs() < 1e-4)
        );
        // The features and the line they stand for do not depend on the measuring line.
        assert_eq!(run.features, skeleton.features);
        assert_eq!(run.dense, skeleton.dense);
    }

    #[test]
    fn a_heap_in_dashes_over_its_reflection_keeps_its_dashes() {
        // The belt on row 150 left of column 92 and right of 216; between them a heap rising half a row
        // a column to 31 rows above it, seen in six 9-column dashes (a 9-column gap after each), and
        // the dashes' weaker reflection 28 rows below them, near the belt's level. Stripes 5 rows thick.
        let heap =
            |x: u32| 150.0 - 0.5 * (x.saturating_sub(92).min(216u32.saturating_sub(x))) as f64;
        let dash = |x: u32| (100..208).contains(&x) && (x - 100) % 18 < 9;
        let frame = Frame::Gray(::image::GrayImage::from_fn(300, 200, |x, y| {
            let y = f64::from(y);
            let belt = !(92..216).contains(&x) && (y - 150.0).abs() <= 2.0;
            let top = dash(x) && (y - heap(x)).abs() <= 2.0;
            let reflection = dash(x) && (y - heap(x) - 28.0).abs() <= 2.0;
            ::image::Luma(if belt || top {
                [230]
            } else if reflection {
                [120]
            } else {
                [15]
            })
        }));
        let params = ImageParams {
            method: Method::Subpixel,
            ..ImageParams::default()
        };
        let out = process_frame(&frame, Roi::full(300, 200), &params).expect("fits");
        // The path follows the dashes up the heap: each step across a gap climbs less than the gap
        // allows. The dashes near the top lie more than 20 rows above the chord joining the belt on
        // either side, and each is shorter than the continuity test's pieces: judged against the belt
        // alone they would be swapped for the reflection under them.
        let on_heap =
            (100..208)
                .filter(|&u| dash(u))
                .filter(|&u| match out.skeleton.row(u as usize) {
                    Some(v) => (v as f64 - heap(u)).abs() <= 1.5,
                    None => false,
                });
        assert_eq!(on_heap.count(), 54, "{:?}", &out.skeleton.rows()[92..216]);
        for u in (0..90).chain(218..300) {
            assert_eq!(out.skeleton.row(u), Some(150), "column {u}");
        }
    }

    #[test]
    fn a_speck_above_the_line_is_left_out_by_either_line_choice_and_counted() {
        // A flat 5-px line on rows 60..=64 and a 4×3 speck on rows 20..=22, columns 100..=103.
        let frame = Frame::Gray(::image::GrayImage::from_fn(200, 100, |x, y| {
            let line = (60..=64).contains(&y);
            let speck = (20..=22).contains(&y) && (100..=103).contains(&x);
            ::image::Luma([if line || speck { 230 } else { 15 }])
        }));
        let roi = Roi::full(200, 100);
        // Without the filter the continuity test is off too: the line choice alone.
        let run = |line_choice: LineChoice, min_component_px: usize| {
            let mut params = ImageParams {
                method: Method::Paper,
                line_choice,
                min_component_px,
                ..ImageParams::default()
            };
            if min_component_px == 0 {
                params.continuity.max_piece_px = 0;
            }
            process_frame(&frame, roi, &params).expect("fits")
        };
        let on_line = |out: &FrameFeatures| (100..=103).all(|u| out.skeleton.row(u) == Some(62));
        for choice in [LineChoice::Topmost, LineChoice::Path] {
            let out = run(choice, 6);
            assert!(
                on_line(&out),
                "{choice:?}: {:?}",
                &out.skeleton.rows()[98..106]
            );
            assert_eq!(out.specks_left_out, 1, "{choice:?}");
        }
        // Without the additions the topmost rule takes the speck for the line; the path passes over it.
        let topmost = run(LineChoice::Topmost, 0);
        assert!(
            (100..=103).any(|u| topmost.skeleton.row(u).is_some_and(|v| v < 30)),
            "{:?}",
            &topmost.skeleton.rows()[98..106]
        );
        let path = run(LineChoice::Path, 0);
        assert!(on_line(&path), "{:?}", &path.skeleton.rows()[98..106]);
        assert_eq!((topmost.specks_left_out, path.specks_left_out), (0, 0));
    }
}
