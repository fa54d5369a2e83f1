//! Line choice by a path through every candidate of each column (the project's alternative to §III-B's
//! topmost rule, `--line-choice path`).
//!
//! The paper keeps the topmost skeleton pixel of each column: lower pixels are interference. That is right
//! for a reflection under a visible line, but a dust speck above the line wins its columns, and where a
//! faint line leaves a gap the reflection below it is the topmost pixel. Both are told apart from the line
//! by what is around them, not by their own column: a speck lies far above a line that runs on under it, a
//! reflection in a gap lies far below the line on both sides of the gap. So the line is chosen as one best
//! path over the columns, left to right (dynamic programming, as Viterbi over a chain of states):
//!
//! - the states of a column are its *candidates*, the vertical runs of skeleton pixels in it (a steep
//!   stretch of the line is one run; it stands for the column with its top pixel, as pruning does), plus
//!   "no pixel here" (a gap);
//! - a column covered earns [`PathParams::cover`], less [`PathParams::lower_penalty`] when another
//!   candidate lies above in the same column (the paper's preference for the upper one);
//! - a step from a candidate to one `du` columns further costs [`PathParams::jump_per_px`] per row of
//!   vertical distance beyond what a gap of `du − 1` columns allows ([`PathParams::gap_slope`] rows per
//!   column, 1 row for 8-connected neighbours), but never more than a *break*;
//! - a break ([`PathParams::break_cost`]) leaves the line anywhere and resumes it anywhere further right:
//!   a genuine step (a heap edge, an occlusion) costs one break and is followed when the line beyond it
//!   is longer than that; a speck or a reflection is an excursion, two breaks, and is taken only when it
//!   covers more than two breaks' worth of columns. The break costs less the longer the gap it spans,
//!   down to [`PathParams::start_cost`] after [`PathParams::max_gap`] columns: a piece of line after a long
//!   gap owes little to what came before it, so an isolated piece between occlusions is kept, as the
//!   topmost rule keeps it, but it must cover more columns than `start_cost` (the first piece too): a
//!   lone speck in a long gap of the line, with nothing to compare it with, is not worth starting for.
//!
//! Cost: one pass over the candidates. Each looks back over earlier columns only while the best score up
//! to a column could still beat what it has (scores only grow to the right), and not past the previous
//! column when a candidate there is its 8-connected neighbour (a shortcut: the path is then not always
//! the exact optimum, but a run of the skeleton is followed as one piece); so a column with one
//! candidate costs a few operations.
//!
//! [`choose_line_on_stripe`] runs the same path over the vertical runs of the binary stripe itself, not
//! thinned (`subpixel`'s default line source): each run stands for its column with its middle row.

use super::bitmap::{Bitmap, Occupancy};
use super::prune::Skeleton;

/// The costs of [`choose_line`] (see the module documentation), in units of one covered column. The
/// defaults trade specks and reflections taken for the line against pieces of a faint line left out;
/// they were chosen on simulated dusty scenes (docs/method.md, "The path line choice").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathParams {
    /// Earned by each column the line covers.
    pub cover: f32,
    /// Taken off a column's earnings when its candidate has another above it in the column: lower lines
    /// are interference (§III-B), so of two otherwise equal paths the upper wins. Just below `cover`: a
    /// lower candidate is worth almost nothing on its own (a reflection under a broken line does not pay
    /// for itself by covering its gaps), but the line under a speck is still taken rather than left as a
    /// gap.
    pub lower_penalty: f32,
    /// Cost per row of vertical distance beyond what the gap allows.
    pub jump_per_px: f32,
    /// Rows per column of gap a step may climb or fall at no cost (the line runs on behind an occlusion).
    /// `jump_per_px × gap_slope` stays below `cover`: otherwise leaving out the last columns before a gap
    /// would buy a cheaper jump across it.
    pub gap_slope: f32,
    /// The cost of leaving the line and resuming it elsewhere (the most any step costs).
    pub break_cost: f32,
    /// Columns over which a break's cost falls linearly to `start_cost`.
    pub max_gap: usize,
    /// What starting the line costs, at the frame's first piece or after a gap of more than `max_gap`
    /// columns: a piece of at most this many columns on its own is not taken.
    pub start_cost: f32,
}

impl PathParams {
    /// The costs for a binary stripe's runs ([`choose_line_on_stripe`]): a speck or a glint is as wide
    /// as its spot there, where thinning leaves a few pixels of it, so a piece on its own must cover
    /// more columns to start the line; the skeleton's start cost let specks at the ROI's edge start it
    /// (docs/method.md, "Line source").
    pub fn on_stripe() -> PathParams {
        PathParams {
            start_cost: 12.0,
            ..PathParams::default()
        }
    }
}

impl Default for PathParams {
    fn default() -> Self {
        PathParams {
            cover: 1.0,
            lower_penalty: 0.99,
            jump_per_px: 1.0,
            gap_slope: 0.75,
            break_cost: 20.0,
            max_gap: 40,
            start_cost: 4.0,
        }
    }
}

/// No candidate (the empty path, or a gap).
const NONE: u32 = u32::MAX;

/// A vertical run of skeleton pixels in one column: one state of the path.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    top: u16,
    bottom: u16,
}

impl Candidate {
    /// Rows between two runs (0 when they overlap, 1 for 8-connected neighbours' rows).
    #[inline]
    fn distance(&self, other: &Candidate) -> u16 {
        self.top
            .saturating_sub(other.bottom)
            .max(other.top.saturating_sub(self.bottom))
    }
}

/// The laser line as the best path through the candidates of each column of a thinned image: at most one
/// pixel per column (the top of the chosen run), like [`super::prune::topmost_per_column`], which it
/// equals on a single 8-connected line.
pub fn choose_line(thinned: &Bitmap, params: &PathParams) -> Skeleton {
    let (w, h) = (thinned.width(), thinned.height());
    if !fits_u16(w, h) {
        return Skeleton::from_raw_rows(h, vec![Skeleton::NONE; w]);
    }
    let (rows, _) = best_path(w, h, thinned.vertical_runs(), params, |c| c.top, false);
    Skeleton::from_raw_rows(h, rows)
}

/// The line chosen among a binary stripe's runs ([`choose_line_on_stripe`]) and what it passed over.
#[derive(Debug, Clone, PartialEq)]
pub struct StripeLine {
    /// The middle row of the chosen run in each column (the upper middle of an even run).
    pub line: Skeleton,
    /// Specks above the line: pieces of runs above the chosen one in their columns, more than
    /// [`SPECK_CLEARANCE_PX`] rows above it and at most [`SPECK_MAX_COLUMNS`] columns wide.
    pub specks: usize,
}

/// Rows between a run above the line and the line's run for the run to count as a speck (closer, it is a
/// piece of the stripe split by a dark grain).
const SPECK_CLEARANCE_PX: u16 = 2;
/// The widest piece above the line counted as a speck (columns).
const SPECK_MAX_COLUMNS: usize = 12;

/// The best path through the vertical runs of a binary stripe (not thinned): each column's run stands for
/// the column with its middle row. The runs of a stripe overlap from one column to the next however steep
/// it is, so the path follows it as one piece; a speck, a glint or a reflection is a run of its own, as on
/// the skeleton, but as wide as its spot rather than thinned to a few pixels: `params.start_cost` must be
/// set accordingly ([`PathParams::on_stripe`]).
pub fn choose_line_on_stripe(binary: &Bitmap, params: &PathParams) -> StripeLine {
    choose_line_on_stripe_in(binary, &Occupancy::of(binary), params)
}

/// [`choose_line_on_stripe`] reading only the words `occupied` marks (every word holding foreground,
/// as [`super::preprocess::binarize_occupied`] gives them).
pub(crate) fn choose_line_on_stripe_in(
    binary: &Bitmap,
    occupied: &Occupancy,
    params: &PathParams,
) -> StripeLine {
    let (w, h) = (binary.width(), binary.height());
    if !fits_u16(w, h) {
        return StripeLine {
            line: Skeleton::from_raw_rows(h, vec![Skeleton::NONE; w]),
            specks: 0,
        };
    }
    let runs = binary.vertical_runs_in(occupied);
    let (rows, specks) = best_path(w, h, runs, params, |c| (c.top + c.bottom) / 2, true);
    StripeLine {
        line: Skeleton::from_raw_rows(h, rows),
        specks,
    }
}

/// Whether a `w`×`h` image's columns and rows fit the `u16` the runs and the line store them in (rows
/// below [`Skeleton::NONE`]); a larger image (no camera has one) gets no line.
fn fits_u16(w: usize, h: usize) -> bool {
    w > 0 && h > 0 && h < usize::from(Skeleton::NONE) && w <= usize::from(u16::MAX)
}

/// The dynamic programme of the module documentation over the vertical runs (`found`, as
/// [`Bitmap::vertical_runs`] gives them) of a `w`×`h` image that [`fits_u16`]: per column the row
/// `row_of` gives the chosen run ([`Skeleton::NONE`] where the path leaves a gap), and with
/// `count_specks` the specks it passed over above itself ([`StripeLine::specks`]; 0 without).
///
/// The loop nest over columns, candidates and the gap window stays one body: it is the line choice's
/// whole cost, and the score, best and candidate arrays it reads are kept in registers across it.
fn best_path(
    w: usize,
    h: usize,
    found: Vec<(u16, u16, u16)>,
    params: &PathParams,
    row_of: impl Fn(&Candidate) -> u16,
    count_specks: bool,
) -> (Vec<u16>, usize) {
    let mut rows = vec![Skeleton::NONE; w];
    debug_assert!(fits_u16(w, h));
    if found.is_empty() {
        return (rows, 0);
    }
    let Columns {
        start,
        cands,
        cand_col,
    } = Columns::of(w, &found);
    // score[c]: the best path ending at c; from[c]: its previous candidate. best[u]: the best path ending
    // at or before column u (0, the empty path, at least) and where it ends.
    let mut score = vec![0f32; cands.len()];
    let mut from = vec![NONE; cands.len()];
    let mut best: Vec<(f32, u32)> = vec![(0.0, NONE); w];
    let max_gap = params.max_gap.max(1);
    let free_slope = params.gap_slope.max(0.0);
    let start_cost = params.start_cost.max(0.0);
    // A break costs start_cost + full_break over one column, decay less for each column more of gap.
    let full_break = (params.break_cost - start_cost).max(0.0);
    let decay = full_break / max_gap as f32;
    for u in 0..w {
        let (s, e) = (start[u] as usize, start[u + 1] as usize);
        let before = if u > 0 { best[u - 1] } else { (0.0, NONE) };
        let mut column_best = before;
        for c in s..e {
            let cand = cands[c];
            // A start: after a gap of more than max_gap columns, or the first piece.
            let (mut value, mut prev) = if u > max_gap {
                best[u - max_gap - 1]
            } else {
                (0.0, NONE)
            };
            value -= start_cost;
            let reach = u.min(max_gap);
            for du in 1..=reach {
                let x = u - du;
                let (upto, upto_at) = best[x];
                if upto <= value {
                    break; // nothing at or before x can beat what there is
                }
                // A break from the best path up to x, cheaper the longer the gap.
                let break_cost = start_cost + (full_break - decay * (du - 1) as f32).max(0.0);
                if upto - break_cost > value {
                    (value, prev) = (upto - break_cost, upto_at);
                }
                let allowed = 1.0 + free_slope * (du - 1) as f32;
                let mut connected = false;
                for p in start[x] as usize..start[x + 1] as usize {
                    let d = cand.distance(&cands[p]);
                    connected |= d <= 1;
                    let excess = (f32::from(d) - allowed).max(0.0);
                    let cost = (params.jump_per_px * excess).min(break_cost);
                    if score[p] - cost > value {
                        (value, prev) = (score[p] - cost, p as u32);
                    }
                }
                // An 8-connected neighbour in the previous column: the run goes on, and what lies
                // further back is reached through it (the one shortcut, it keeps a reflection under
                // the line from looking back over the whole window).
                if du == 1 && connected {
                    break;
                }
            }
            let earned = if c > s {
                params.cover - params.lower_penalty
            } else {
                params.cover
            };
            score[c] = value + earned;
            from[c] = prev;
            if score[c] > column_best.0 {
                column_best = (score[c], c as u32);
            }
        }
        best[u] = column_best;
    }
    // Back along the best path.
    let mut at = best[w - 1].1;
    let mut chosen = vec![NONE; if count_specks { w } else { 0 }];
    while at != NONE {
        let c = at as usize;
        let u = usize::from(cand_col[c]);
        rows[u] = row_of(&cands[c]);
        if count_specks {
            chosen[u] = at;
        }
        at = from[c];
    }
    let specks = if count_specks {
        specks_above(&cands, &start, &chosen)
    } else {
        0
    };
    (rows, specks)
}

/// The candidates by column: those of column `u` are `cands[start[u]..start[u + 1]]`, top to bottom
/// (the order they were found in), `cand_col` the column of each.
struct Columns {
    start: Vec<u32>,
    cands: Vec<Candidate>,
    cand_col: Vec<u16>,
}

impl Columns {
    /// A counting sort of the runs `found` (column, top, bottom) of a `w`-column image.
    fn of(w: usize, found: &[(u16, u16, u16)]) -> Columns {
        let mut start = vec![0u32; w + 1];
        for &(x, _, _) in found {
            start[usize::from(x) + 1] += 1;
        }
        let mut total = 0;
        for n in start.iter_mut() {
            total += *n;
            *n = total;
        }
        let mut cands = vec![Candidate { top: 0, bottom: 0 }; found.len()];
        let mut cand_col = vec![0u16; found.len()];
        let mut fill: Vec<u32> = start[..w].to_vec();
        for &(u, top, bottom) in found {
            let slot = &mut fill[usize::from(u)];
            cands[*slot as usize] = Candidate { top, bottom };
            cand_col[*slot as usize] = u;
            *slot += 1;
        }
        Columns {
            start,
            cands,
            cand_col,
        }
    }
}

/// The pieces of candidates above the chosen ones ([`StripeLine::specks`]): a candidate joins the piece
/// of one in the previous column it touches (8-connected).
fn specks_above(cands: &[Candidate], start: &[u32], chosen: &[u32]) -> usize {
    // (candidate, piece) above the line in the previous column and in this one; (first, last) column of
    // each piece.
    let mut prev: Vec<(Candidate, usize)> = Vec::new();
    let mut cur: Vec<(Candidate, usize)> = Vec::new();
    let mut pieces: Vec<(usize, usize)> = Vec::new();
    for (u, &c) in chosen.iter().enumerate() {
        cur.clear();
        if c != NONE {
            let line = cands[c as usize];
            for a in &cands[start[u] as usize..c as usize] {
                if line.top.saturating_sub(a.bottom) <= SPECK_CLEARANCE_PX {
                    continue;
                }
                let piece = match prev.iter().find(|(p, _)| a.distance(p) <= 1) {
                    Some(&(_, i)) => {
                        pieces[i].1 = u;
                        i
                    }
                    None => {
                        pieces.push((u, u));
                        pieces.len() - 1
                    }
                };
                cur.push((*a, piece));
            }
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    pieces
        .iter()
        .filter(|(first, last)| last - first < SPECK_MAX_COLUMNS)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::prune::topmost_per_column;

    /// A thinned image from `(column range, row)` strokes.
    fn strokes(w: usize, h: usize, strokes: &[(std::ops::Range<usize>, usize)]) -> Bitmap {
        let mut img = Bitmap::new(w, h);
        for (cols, row) in strokes {
            for u in cols.clone() {
                img.set(u, *row, true);
            }
        }
        img
    }

    fn rows(s: &Skeleton) -> Vec<Option<u16>> {
        (0..s.width()).map(|u| s.row(u)).collect()
    }

    #[test]
    fn a_dust_speck_above_the_line_is_skipped() {
        // The line at row 40 over 60 columns; a 3-px speck at row 2 above columns 30..33 wins pruning.
        let img = strokes(60, 50, &[(0..60, 40), (30..33, 2)]);
        assert_eq!(topmost_per_column(&img).row(31), Some(2));
        // Through the speck: 3 covered columns for two breaks (40); under it: 3 × 0.01 and no jump.
        let s = choose_line(&img, &PathParams::default());
        assert!((0..60).all(|u| s.row(u) == Some(40)), "{:?}", rows(&s));
    }

    #[test]
    fn a_reflection_in_a_gap_of_the_line_is_not_taken() {
        // Line at row 10 with a gap at 20..30 where a reflection 25 rows lower shows alone: taking it
        // covers 10 columns (10) for two breaks (40); bridging the gap costs nothing (level line).
        let img = strokes(70, 50, &[(0..20, 10), (20..30, 35), (30..70, 10)]);
        assert_eq!(topmost_per_column(&img).row(25), Some(35));
        let s = choose_line(&img, &PathParams::default());
        assert!((20..30).all(|u| s.row(u).is_none()), "{:?}", rows(&s));
        assert!((0..20).chain(30..70).all(|u| s.row(u) == Some(10)));
        // A reflection under the line everywhere: the upper one wins (0.99 more per column).
        let img = strokes(70, 50, &[(0..70, 10), (10..60, 38)]);
        let s = choose_line(&img, &PathParams::default());
        assert!((0..70).all(|u| s.row(u) == Some(10)), "{:?}", rows(&s));
    }

    #[test]
    fn a_broken_line_over_a_whole_reflection_keeps_its_pieces() {
        // A faint line at row 10 in pieces of 5 columns with gaps of 3, over a reflection at row 38 that
        // runs on under the gaps. Topmost takes the reflection in every gap; the path keeps the line's
        // pieces (bridging a gap of a level line is free) and leaves the gaps empty: the reflection earns
        // 1 per gap column but pays 0.99 per line column it runs under and a break at either end.
        let mut pieces: Vec<(std::ops::Range<usize>, usize)> =
            (0..12).map(|i| (i * 8..i * 8 + 5, 10)).collect();
        pieces.push((0..96, 38));
        let img = strokes(96, 50, &pieces);
        assert_eq!(topmost_per_column(&img).row(6), Some(38));
        let s = choose_line(&img, &PathParams::default());
        for u in 0..96 {
            let want = (u % 8 < 5).then_some(10);
            assert_eq!(s.row(u), want, "column {u}: {:?}", rows(&s));
        }
    }

    #[test]
    fn a_lone_speck_in_a_long_gap_is_not_taken() {
        // The line over columns 0..60 and 200..260 (an occlusion between), a 3-px speck at column 130, 30
        // rows up, with nothing to compare it with: not worth the start cost (4). Topmost keeps it.
        let img = strokes(260, 60, &[(0..60, 40), (129..132, 10), (200..260, 40)]);
        assert_eq!(topmost_per_column(&img).row(130), Some(10));
        let s = choose_line(&img, &PathParams::default());
        assert!((60..200).all(|u| s.row(u).is_none()), "{:?}", rows(&s));
        assert_eq!(s.len(), 120);
    }

    #[test]
    fn a_step_in_the_line_is_followed() {
        // A heap edge: the line at row 10 over columns 0..40, then on the belt at row 45 (no gap), then
        // behind an occlusion (gap 80..90) at row 30: each step costs at most one break, far less than
        // the line after it.
        let img = strokes(130, 60, &[(0..40, 10), (40..80, 45), (90..130, 30)]);
        let s = choose_line(&img, &PathParams::default());
        assert_eq!(rows(&s), rows(&topmost_per_column(&img)));
        // A short piece of the line on its own between two long gaps is kept, as the topmost rule keeps it.
        let img = strokes(200, 60, &[(0..40, 10), (90..100, 50), (150..200, 12)]);
        let s = choose_line(&img, &PathParams::default());
        assert!((90..100).all(|u| s.row(u) == Some(50)), "{:?}", rows(&s));
    }

    #[test]
    fn a_steep_stretch_is_one_candidate_per_column() {
        // The line falls 6 rows in column 5 (a vertical run), then goes on: no jump, the run's top stands
        // for the column (as pruning takes it).
        let img = Bitmap::from_rows(&[
            "######.....",
            ".....#.....",
            ".....#.....",
            ".....#.....",
            ".....#.....",
            ".....#.....",
            "......#####",
        ]);
        let s = choose_line(&img, &PathParams::default());
        assert_eq!(rows(&s), rows(&topmost_per_column(&img)));
    }

    /// A binary stripe 7 rows thick whose top is `top(u)`, over the columns `cols`.
    fn stripe(img: &mut Bitmap, cols: std::ops::Range<usize>, top: impl Fn(usize) -> usize) {
        for u in cols {
            for v in top(u)..top(u) + 7 {
                img.set(u, v, true);
            }
        }
    }

    #[test]
    fn a_binary_stripe_is_followed_at_its_middle_steep_or_not_and_a_speck_above_is_counted() {
        // Level at rows 30–36 over columns 0..60, then falling 3 rows a column over 60..70 (each run
        // overlaps the next), then level at rows 60–66; a 6×4 speck on rows 5–8 above columns 20..26.
        let top = |u: usize| match u {
            0..60 => 30,
            60..70 => 30 + 3 * (u - 59),
            _ => 60,
        };
        let mut img = Bitmap::new(120, 80);
        stripe(&mut img, 0..120, top);
        for u in 20..26 {
            for v in 5..9 {
                img.set(u, v, true);
            }
        }
        let chosen = choose_line_on_stripe(&img, &PathParams::on_stripe());
        assert!(
            (0..120).all(|u| chosen.line.row(u) == Some(top(u) as u16 + 3)),
            "{:?}",
            rows(&chosen.line)
        );
        assert_eq!(chosen.specks, 1);
        // A piece above the line wider than a speck is not one.
        let mut wide = img.clone();
        for u in 80..100 {
            for v in 5..9 {
                wide.set(u, v, true);
            }
        }
        assert_eq!(
            choose_line_on_stripe(&wide, &PathParams::on_stripe()).specks,
            1
        );
    }

    #[test]
    fn a_blob_on_its_own_is_not_taken_for_a_piece_of_the_stripe() {
        // The stripe over columns 100..700; a glint 9 columns wide at the ROI's edge, 90 columns from it.
        let mut img = Bitmap::new(760, 80);
        stripe(&mut img, 100..700, |_| 40);
        stripe(&mut img, 0..9, |_| 10);
        let chosen = choose_line_on_stripe(&img, &PathParams::on_stripe());
        assert!((0..9).all(|u| chosen.line.row(u).is_none()));
        assert!((100..700).all(|u| chosen.line.row(u) == Some(43)));
        // With the skeleton's start cost the blob is worth starting the line for.
        let skeleton_costs = choose_line_on_stripe(&img, &PathParams::default());
        assert_eq!(skeleton_costs.line.row(4), Some(13));
    }

    #[test]
    fn empty_and_degenerate_images() {
        for (w, h) in [(0, 0), (0, 5), (5, 0), (1, 1), (3, 3)] {
            let s = choose_line(&Bitmap::new(w, h), &PathParams::default());
            assert!(s.is_empty());
            assert_eq!(s.width(), w);
        }
        // A piece no longer than the start cost on its own is not worth starting the line for.
        let short = Bitmap::from_rows(&["####....", "........"]);
        assert!(choose_line(&short, &PathParams::default()).is_empty());
        let long = Bitmap::from_rows(&["#####...", "........"]);
        assert_eq!(choose_line(&long, &PathParams::default()).len(), 5);
    }

    proptest::proptest! {
        #[test]
        fn on_a_single_line_the_path_is_the_topmost_pixel(
            seed in proptest::prelude::any::<u64>(),
            w in 5usize..300,
            h in 2usize..120,
        ) {
            // A random walk of an 8-connected line across the image, with steep stretches.
            let mut rng = crate::rng::Rng::new(seed);
            let mut rnd = move || rng.next_u64();
            let mut img = Bitmap::new(w, h);
            let mut y = (rnd() as usize) % h;
            for x in 0..w {
                img.set(x, y, true);
                // A step of -3..=3 rows drawn as a vertical run in the next column.
                let dy = (rnd() % 7) as isize - 3;
                let ny = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                if x + 1 < w {
                    let (a, b) = if ny > y { (y + 1, ny) } else { (ny, y.saturating_sub(1).max(ny)) };
                    for yy in a..=b {
                        img.set(x + 1, yy, true);
                    }
                }
                y = ny;
            }
            let topmost = topmost_per_column(&img);
            let s = choose_line(&img, &PathParams::default());
            proptest::prop_assert_eq!(&s, &topmost);
            // A reflection: part of the line copied 20–35 rows lower (one more candidate below in each of
            // its columns) changes nothing.
            let offset = 20 + (rnd() % 16) as usize;
            let (a, b) = ((rnd() as usize) % w, (rnd() as usize) % w);
            let mut reflected = img.clone();
            for (x, y) in img.ones() {
                if (a.min(b)..=a.max(b)).contains(&x) && y + offset < h {
                    reflected.set(x, y + offset, true);
                }
            }
            proptest::prop_assert_eq!(topmost_per_column(&reflected), topmost.clone());
            proptest::prop_assert_eq!(choose_line(&reflected, &PathParams::default()), topmost);
        }
    }
}
