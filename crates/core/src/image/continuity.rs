//! The project's continuity test after pruning (`--continuity-piece`): the laser line is long and
//! continuous, while dust and glints above it, or a reflection seen through a gap of a faint line, are
//! short pieces far from the line around them. Such a piece is replaced by the line below it, or
//! dropped (docs/method.md, "The continuity test after pruning").

use super::bitmap::Bitmap;
use super::prune::Skeleton;

/// Columns at the end of a long piece its tangent is taken over.
const TANGENT_PX: usize = 8;
/// The steepest tangent continued (rows per column): a steeper end says little about what follows.
const MAX_TANGENT_SLOPE: f32 = 2.0;

/// The end of a long piece of the pruned line: its column, row, and the slope it ends with.
#[derive(Debug, Clone, Copy)]
struct PieceEnd {
    u: usize,
    v: f32,
    slope: f32,
}

impl PieceEnd {
    /// The tangent's row at column `u`.
    fn at(&self, u: usize) -> f32 {
        self.v + self.slope * (u as f32 - self.u as f32)
    }
}

/// The end at column `u` of a piece, with the slope from column `from` (inside the piece) to it.
fn end_tangent(rows: &[u16], u: usize, from: usize) -> PieceEnd {
    // A piece that runs on across gaps may have no pixel at `from`: the next column towards `u` with one.
    let has_pixel = |x: &usize| rows[*x] != Skeleton::NONE;
    let from = if from <= u {
        (from..=u).find(has_pixel)
    } else {
        (u..=from).rev().find(has_pixel)
    }
    .unwrap_or(u);
    let v = f32::from(rows[u]);
    let slope = if from == u {
        0.0
    } else {
        (v - f32::from(rows[from])) / (u as f32 - from as f32)
    };
    PieceEnd {
        u,
        v,
        slope: slope.clamp(-MAX_TANGENT_SLOPE, MAX_TANGENT_SLOPE),
    }
}

/// The project's continuity test after pruning (`--continuity-piece`, `--continuity-sunk-piece`,
/// `--continuity-offset`): the line is long and continuous, dust
/// and glints above it or reflections below it in a gap of the line are short and far from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuityParams {
    /// Pieces of the pruned line of at most this many columns are judged; 0 turns the test off (the paper).
    pub max_piece_px: usize,
    /// Neighbouring columns more than this many rows apart belong to different pieces, and a judged piece
    /// further than this from the line around it is not the line (px).
    pub max_offset_px: u16,
    /// How far (columns) on either side the line a piece is compared with may lie.
    pub reach_px: usize,
    /// Pieces up to this many columns long are judged too, but only when they lie below the line (a
    /// reflection filling a gap of a faint line).
    pub max_sunk_piece_px: usize,
    /// A piece runs on across a gap of at most this many empty columns when its rows on either side
    /// differ by at most `1 + chain_slope × gap` (the path's free step, [`super::path::PathParams`]);
    /// 0: a gap ends a piece. After the path over a binary stripe's runs: a heap's top broken into
    /// dashes is then one long piece, where each dash on its own, judged against the belt either side,
    /// would be swapped for the reflection under it.
    pub chain_gap_px: usize,
    /// Rows a piece may climb or fall per column of a gap it runs on across (see `chain_gap_px`).
    pub chain_slope: f32,
}

impl Default for ContinuityParams {
    fn default() -> Self {
        ContinuityParams {
            max_piece_px: 12,
            max_offset_px: 20,
            reach_px: 80,
            max_sunk_piece_px: 24,
            chain_gap_px: 0,
            chain_slope: 0.0,
        }
    }
}

/// Replaces the short pieces of the pruned line that lie far from the long pieces around them by the next
/// skeleton pixel below them that does lie on the line's level, or by nothing. Returns the columns changed.
///
/// A piece is a run of adjacent columns whose rows differ by at most `max_offset_px` from one column to the
/// next; the reference pieces are those longer than both `max_piece_px` and `max_sunk_piece_px`. A shorter
/// piece is compared with the nearest reference on either side, when one of them lies within `reach_px`
/// columns: between two, the line may run anywhere between the chord joining their facing ends and the
/// tangents continuing them; past the line's last reference, at that one's end row. A piece of at most
/// `max_piece_px` columns outside that band by more than `max_offset_px` is judged off; a piece of at most
/// `max_sunk_piece_px` columns only when it lies below the band. The columns of a judged piece that lie in
/// the band stay.
pub(crate) fn reject_outlier_pieces(
    skeleton: &mut Skeleton,
    thinned: &Bitmap,
    params: &ContinuityParams,
) -> usize {
    if params.max_piece_px == 0 {
        return 0;
    }
    let rows = skeleton.rows();
    let pieces = pieces_of(rows, params);
    // References: longer than any judged piece.
    let judged_len = params.max_piece_px.max(params.max_sunk_piece_px);
    let long = |p: &(usize, usize)| p.1 - p.0 > judged_len;
    if pieces.iter().all(long) {
        return 0;
    }
    let mut fixes: Vec<(usize, u16)> = Vec::new();
    for (i, &piece) in pieces.iter().enumerate() {
        if long(&piece) {
            continue;
        }
        // The nearest long pieces on either side, however far: between two of them the line runs from one
        // to the other (a far one may climb or fall); past the line's last one, its end row is the level.
        // Each with the slope of its last (first) columns, for the tangent it continues along.
        let band = Band {
            left: pieces[..i]
                .iter()
                .rev()
                .find(|p| long(p))
                .map(|p| end_tangent(rows, p.1 - 1, p.1 - 1 - TANGENT_PX.min(p.1 - 1 - p.0))),
            right: pieces[i + 1..]
                .iter()
                .find(|p| long(p))
                .map(|p| end_tangent(rows, p.0, p.0 + TANGENT_PX.min(p.1 - 1 - p.0))),
        };
        // At least one of them within reach: nothing is judged in the middle of nowhere.
        let (start, end) = piece;
        let near = band.left.is_some_and(|t| t.u + params.reach_px >= start)
            || band.right.is_some_and(|t| t.u <= end + params.reach_px);
        if near {
            judge(rows, thinned, piece, &band, params, &mut fixes);
        }
    }
    let rows = skeleton.rows_mut();
    for &(u, v) in &fixes {
        rows[u] = v;
    }
    fixes.len()
}

/// The pieces of the pruned line, `[start, end)` columns: runs of columns whose rows differ by at most
/// `max_offset_px` from one column to the next, or across a gap by at most the free step
/// ([`ContinuityParams::chain_gap_px`]).
fn pieces_of(rows: &[u16], params: &ContinuityParams) -> Vec<(usize, usize)> {
    let mut pieces: Vec<(usize, usize)> = Vec::new();
    let mut u = 0;
    while u < rows.len() {
        if rows[u] == Skeleton::NONE {
            u += 1;
            continue;
        }
        let start = u;
        let mut last = u; // the piece's last column with a pixel
        loop {
            let reach = (last + 2 + params.chain_gap_px).min(rows.len());
            let Some(next) = (last + 1..reach).find(|&x| rows[x] != Skeleton::NONE) else {
                break;
            };
            let (gap, step) = (next - last - 1, rows[next].abs_diff(rows[last]));
            let joins = if gap == 0 {
                step <= params.max_offset_px
            } else {
                f32::from(step) <= 1.0 + params.chain_slope * gap as f32
            };
            if !joins {
                break;
            }
            last = next;
        }
        pieces.push((start, last + 1));
        u = last + 1;
    }
    pieces
}

/// The ends of the long pieces either side of a short one: the rows the line may take between them.
struct Band {
    left: Option<PieceEnd>,
    right: Option<PieceEnd>,
}

impl Band {
    /// The rows the line may take at column `u`: between the chord joining the two ends and the
    /// tangents continuing them (a convex top rises above the chord up to the tangents, a valley sinks
    /// below it), or the one end's row past the line's last long piece.
    fn at(&self, u: usize) -> Option<(f32, f32)> {
        match (self.left, self.right) {
            (Some(a), Some(b)) => {
                let chord = a.v + (b.v - a.v) * (u - a.u) as f32 / (b.u - a.u) as f32;
                let (ta, tb) = (a.at(u), b.at(u));
                Some((chord.min(ta).min(tb), chord.max(ta).max(tb)))
            }
            (Some(a), None) | (None, Some(a)) => Some((a.v, a.v)),
            (None, None) => None,
        }
    }
}

/// Judges one short piece against the band around it: when it is off, each of its columns off the
/// line's level takes the next pixel of `thinned` below it on that level, or none (into `fixes`).
fn judge(
    rows: &[u16],
    thinned: &Bitmap,
    (start, end): (usize, usize),
    band: &Band,
    params: &ContinuityParams,
    fixes: &mut Vec<(usize, u16)>,
) {
    let limit = f32::from(params.max_offset_px);
    // Short pieces are judged both ways; longer ones only when they lie below the line (reflections
    // lie below it, §III-B, and a faint line can leave long stretches of them in its gaps).
    let both_ways = end - start <= params.max_piece_px;
    let off = (start..end)
        .filter(|&u| rows[u] != Skeleton::NONE)
        .any(|u| {
            band.at(u).is_some_and(|(lo, hi)| {
                let v = f32::from(rows[u]);
                v - hi > limit || (both_ways && lo - v > limit)
            })
        });
    if !off {
        return;
    }
    for (u, &row) in rows.iter().enumerate().take(end).skip(start) {
        if row == Skeleton::NONE {
            continue; // a gap the piece runs on across
        }
        let Some((lo, hi)) = band.at(u) else { continue };
        let e = 0.5 * (lo + hi);
        if f32::from(row) >= lo - limit && f32::from(row) <= hi + limit {
            continue; // this column of the piece is on the line's level
        }
        // The next skeleton pixel down the column on the line's level, if any.
        let below = (usize::from(row) + 1..thinned.height())
            .find(|&y| thinned.get(u as isize, y as isize) && (y as f32 - e).abs() <= limit);
        fixes.push((u, below.map_or(Skeleton::NONE, |y| y as u16)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::prune::topmost_per_column;

    /// A thinned image and its pruned line from rows of `(column range, row)` strokes.
    fn strokes(
        w: usize,
        h: usize,
        strokes: &[(std::ops::Range<usize>, usize)],
    ) -> (Bitmap, Skeleton) {
        let mut img = Bitmap::new(w, h);
        for (cols, row) in strokes {
            for u in cols.clone() {
                img.set(u, *row, true);
            }
        }
        let s = topmost_per_column(&img);
        (img, s)
    }

    #[test]
    fn a_speck_above_the_line_gives_way_to_the_line_below_it() {
        // The line at row 40 over 60 columns; a 3-px speck at row 2 above columns 30..33 wins pruning.
        let (img, mut s) = strokes(60, 50, &[(0..60, 40), (30..33, 2)]);
        assert_eq!(s.row(31), Some(2));
        let p = ContinuityParams::default();
        assert_eq!(reject_outlier_pieces(&mut s, &img, &p), 3);
        assert!((0..60).all(|u| s.row(u) == Some(40)), "{:?}", s.rows());
    }

    #[test]
    fn a_line_in_dashes_runs_on_across_its_gaps_and_a_speck_off_it_does_not() {
        // The line at row 40 over columns 0..60 and 180..220; between them a heap's top in six 9-column
        // dashes climbing 4 rows from one to the next across 9-column gaps (rows 30, 26, ..., 10), and a
        // speck at row 2 over columns 12..15, above the line's first piece.
        let dashes: Vec<(std::ops::Range<usize>, usize)> = (0..6)
            .map(|k| (70 + 18 * k..79 + 18 * k, 30 - 4 * k))
            .collect();
        let mut all = vec![(0..60, 40), (180..220, 40), (12..15, 2)];
        all.extend(dashes.iter().cloned());
        let (img, mut s) = strokes(220, 50, &all);
        // Each dash alone is a short piece more than 20 rows above the chord joining the belt: judged off.
        let alone = ContinuityParams::default();
        let mut t = s.clone();
        assert_eq!(reject_outlier_pieces(&mut t, &img, &alone), 3 + 27);
        assert!(
            dashes[3..]
                .iter()
                .all(|(c, _)| c.clone().all(|u| t.row(u).is_none()))
        );
        // Running on across gaps that climb no more than the path's free step, they are one long piece.
        let chained = ContinuityParams {
            chain_gap_px: 40,
            chain_slope: 0.75,
            ..ContinuityParams::default()
        };
        assert_eq!(reject_outlier_pieces(&mut s, &img, &chained), 3);
        for (cols, row) in &dashes {
            assert!(
                cols.clone().all(|u| s.row(u) == Some(*row as u16)),
                "{:?}",
                s.rows()
            );
        }
        // The speck, 38 rows above the line, joins nothing and gives way to the line below it.
        assert!(
            (12..15).all(|u| s.row(u) == Some(40)),
            "{:?}",
            &s.rows()[10..16]
        );
    }

    #[test]
    fn a_reflection_in_a_gap_of_the_line_is_dropped_and_a_near_piece_stays() {
        // Line at row 10 with gaps at 20..26 and 40..46; in the first gap a reflection 25 rows lower (more
        // than max_offset_px = 20 from the line), in the second a piece of the line 6 rows lower (a step).
        let (img, mut s) = strokes(
            70,
            50,
            &[
                (0..20, 10),
                (20..26, 35),
                (26..40, 10),
                (40..46, 16),
                (46..70, 10),
            ],
        );
        let p = ContinuityParams::default();
        assert_eq!(reject_outlier_pieces(&mut s, &img, &p), 6);
        assert!((20..26).all(|u| s.row(u).is_none()));
        assert!((40..46).all(|u| s.row(u) == Some(16)));
        assert!(
            (0..20)
                .chain(26..40)
                .chain(46..70)
                .all(|u| s.row(u) == Some(10))
        );
    }

    #[test]
    fn longer_pieces_are_judged_only_below_the_line() {
        // Line at row 30 over columns 0..40 and 60..100; in the gap 40..60 (20 columns: longer than
        // max_piece_px = 12, within max_sunk_piece_px = 24) a reflection 25 rows below: dropped.
        let (img, mut s) = strokes(100, 60, &[(0..40, 30), (40..60, 55), (60..100, 30)]);
        let p = ContinuityParams::default();
        assert_eq!(reject_outlier_pieces(&mut s, &img, &p), 20);
        assert!((40..60).all(|u| s.row(u).is_none()));
        // The same 20 columns 25 rows above the line are not judged (a piece that long above the line is
        // more likely the line itself, on a particle, than a speck).
        let (img, mut s) = strokes(100, 60, &[(0..40, 30), (40..60, 5), (60..100, 30)]);
        assert_eq!(reject_outlier_pieces(&mut s, &img, &p), 0);
        assert!((40..60).all(|u| s.row(u) == Some(5)));
    }

    #[test]
    fn nothing_is_judged_without_a_long_piece_in_reach_or_with_the_test_off() {
        // Only short pieces (no reference): left alone.
        let (img, mut s) = strokes(40, 50, &[(0..5, 10), (5..10, 40), (10..15, 10)]);
        let before = s.clone();
        assert_eq!(
            reject_outlier_pieces(&mut s, &img, &ContinuityParams::default()),
            0
        );
        assert_eq!(s, before);
        // The paper (max_piece_px = 0): the speck stays.
        let (img, mut s) = strokes(60, 50, &[(0..60, 40), (30..33, 2)]);
        let off = ContinuityParams {
            max_piece_px: 0,
            ..Default::default()
        };
        assert_eq!(reject_outlier_pieces(&mut s, &img, &off), 0);
        assert_eq!(s.row(31), Some(2));
        // A speck beyond reach of the line (200 columns of nothing in between) is not judged.
        let (img, mut s) = strokes(300, 50, &[(0..60, 40), (290..293, 2)]);
        assert_eq!(
            reject_outlier_pieces(&mut s, &img, &ContinuityParams::default()),
            0
        );
    }
}
