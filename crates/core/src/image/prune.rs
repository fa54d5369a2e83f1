//! Pruning (paper §III-B): "the laser line located at the lower position on the same vertical
//! position is definitely an interference", so only the topmost skeleton pixel of each column stays.

use super::bitmap::{BitIter, Bitmap};

/// A pruned skeleton: at most one pixel per column, the laser line as a function of the column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skeleton {
    width: usize,
    height: usize,
    /// Row of the column's pixel, or [`Skeleton::NONE`].
    rows: Vec<u16>,
}

impl Skeleton {
    /// Marks a column without a skeleton pixel.
    pub const NONE: u16 = u16::MAX;

    /// A skeleton from one optional row per column (rows must be `< height`).
    pub fn from_rows(height: usize, rows: &[Option<u16>]) -> Skeleton {
        let rows: Vec<u16> = rows
            .iter()
            .map(|r| match r {
                Some(v) if (*v as usize) < height => *v,
                _ => Skeleton::NONE,
            })
            .collect();
        Skeleton {
            width: rows.len(),
            height,
            rows,
        }
    }

    /// A skeleton from its raw per-column rows ([`Skeleton::NONE`] where empty, every other row `< height`).
    pub(crate) fn from_raw_rows(height: usize, rows: Vec<u16>) -> Skeleton {
        debug_assert!(
            rows.iter()
                .all(|&r| r == Skeleton::NONE || usize::from(r) < height)
        );
        Skeleton {
            width: rows.len(),
            height,
            rows,
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The row of column `u`'s pixel.
    #[inline]
    pub fn row(&self, u: usize) -> Option<u16> {
        match self.rows.get(u) {
            Some(&r) if r != Skeleton::NONE => Some(r),
            _ => None,
        }
    }

    /// The raw per-column rows ([`Skeleton::NONE`] where empty).
    pub fn rows(&self) -> &[u16] {
        &self.rows
    }

    /// Skeleton pixels `(u, v)`, left to right.
    pub fn pixels(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.rows
            .iter()
            .enumerate()
            .filter(|(_, r)| **r != Skeleton::NONE)
            .map(|(u, &r)| (u, r as usize))
    }

    /// Number of skeleton pixels (the paper's "number of skeleton pixel").
    pub fn len(&self) -> usize {
        self.rows.iter().filter(|&&r| r != Skeleton::NONE).count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The skeleton as a binary image.
    pub fn to_bitmap(&self) -> Bitmap {
        let mut b = Bitmap::new(self.width, self.height);
        for (u, v) in self.pixels() {
            b.set(u, v, true);
        }
        b
    }
}

/// Moves every column's pixel to the middle of the vertical run of `binary` holding it (the upper
/// middle of an even run): the line chosen among a binary stripe's runs stands for the stripe's middle,
/// not its top edge. A pixel outside `binary`'s foreground stays.
pub fn centre_on_runs(skeleton: &mut Skeleton, binary: &Bitmap) {
    let h = binary.height();
    for (u, row) in skeleton.rows.iter_mut().enumerate() {
        if *row == Skeleton::NONE || !binary.get(u as isize, *row as isize) {
            continue;
        }
        let (x, v) = (u as isize, usize::from(*row));
        let mut top = v;
        while top > 0 && binary.get(x, top as isize - 1) {
            top -= 1;
        }
        let mut bottom = v;
        while bottom + 1 < h && binary.get(x, bottom as isize + 1) {
            bottom += 1;
        }
        *row = ((top + bottom) / 2) as u16;
    }
}

/// Keeps the topmost foreground pixel of every column.
pub fn topmost_per_column(skeleton: &Bitmap) -> Skeleton {
    let (w, h) = (skeleton.width(), skeleton.height());
    let mut rows = vec![Skeleton::NONE; w];
    let words = skeleton.words_per_row();
    let mut seen = vec![0u64; words];
    let mut remaining = w;
    for y in 0..h {
        if remaining == 0 {
            break;
        }
        let row = &skeleton.padded_row(y as isize)[1..=words];
        for (j, (&word, seen_w)) in row.iter().zip(seen.iter_mut()).enumerate() {
            let fresh = word & !*seen_w;
            if fresh == 0 {
                continue;
            }
            *seen_w |= fresh;
            for b in BitIter(fresh) {
                rows[j * 64 + b] = y as u16;
                remaining -= 1;
            }
        }
    }
    Skeleton {
        width: w,
        height: h,
        rows,
    }
}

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
pub fn reject_outlier_pieces(
    skeleton: &mut Skeleton,
    thinned: &Bitmap,
    params: &ContinuityParams,
) -> usize {
    if params.max_piece_px == 0 {
        return 0;
    }
    let rows = &skeleton.rows;
    let mut pieces: Vec<(usize, usize)> = Vec::new(); // [start, end) columns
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
    // References: longer than any judged piece.
    let judged_len = params.max_piece_px.max(params.max_sunk_piece_px);
    let long = |p: &(usize, usize)| p.1 - p.0 > judged_len;
    if pieces.iter().all(long) {
        return 0;
    }
    let mut changed = 0;
    let mut fixes: Vec<(usize, u16)> = Vec::new();
    for (i, &(start, end)) in pieces.iter().enumerate() {
        if long(&(start, end)) {
            continue;
        }
        // The nearest long pieces on either side, however far: between two of them the line runs from one
        // to the other (a far one may climb or fall); past the line's last one, its end row is the level.
        // Each with the slope of its last (first) columns, for the tangent it continues along.
        let left = pieces[..i]
            .iter()
            .rev()
            .find(|p| long(p))
            .map(|p| end_tangent(rows, p.1 - 1, p.1 - 1 - TANGENT_PX.min(p.1 - 1 - p.0)));
        let right = pieces[i + 1..]
            .iter()
            .find(|p| long(p))
            .map(|p| end_tangent(rows, p.0, p.0 + TANGENT_PX.min(p.1 - 1 - p.0)));
        // At least one of them within reach: nothing is judged in the middle of nowhere.
        let near = left.is_some_and(|t| t.u + params.reach_px >= start)
            || right.is_some_and(|t| t.u <= end + params.reach_px);
        // The rows the line may take at column u: between the chord joining the two ends and the tangents
        // continuing them (a convex top rises above the chord up to the tangents, a valley sinks below
        // it), or the one end's row past the line's last long piece.
        let band = |u: usize| -> Option<(f32, f32)> {
            match (left, right) {
                _ if !near => None,
                (Some(a), Some(b)) => {
                    let chord = a.v + (b.v - a.v) * (u - a.u) as f32 / (b.u - a.u) as f32;
                    let (ta, tb) = (a.at(u), b.at(u));
                    Some((chord.min(ta).min(tb), chord.max(ta).max(tb)))
                }
                (Some(a), None) | (None, Some(a)) => Some((a.v, a.v)),
                (None, None) => None,
            }
        };
        let limit = f32::from(params.max_offset_px);
        // Short pieces are judged both ways; longer ones only when they lie below the line (reflections
        // lie below it, §III-B, and a faint line can leave long stretches of them in its gaps).
        let both_ways = end - start <= params.max_piece_px;
        let off = (start..end)
            .filter(|&u| rows[u] != Skeleton::NONE)
            .any(|u| {
                band(u).is_some_and(|(lo, hi)| {
                    let v = f32::from(rows[u]);
                    v - hi > limit || (both_ways && lo - v > limit)
                })
            });
        if !off {
            continue;
        }
        for (u, &row) in rows.iter().enumerate().take(end).skip(start) {
            if row == Skeleton::NONE {
                continue; // a gap the piece runs on across
            }
            let Some((lo, hi)) = band(u) else { continue };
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
    for (u, v) in fixes {
        skeleton.rows[u] = v;
        changed += 1;
    }
    changed
}

/// Removes the 8-connected components of fewer than `min_px` pixels that lie above other skeleton pixels
/// (the project's addition before pruning, `--min-component`): a dust mote or a speck of light above the
/// laser line thins to a few pixels, and topmost-per-column pruning would take it for the line. A piece
/// that is one link of a chain of pieces at one level (a faint line broken up) stays. 0 keeps
/// everything (the paper).
/// Returns the number of pieces removed.
pub fn remove_small_components(skeleton: &mut Bitmap, min_px: usize) -> usize {
    if min_px <= 1 {
        return 0;
    }
    let (w, h) = (skeleton.width(), skeleton.height());
    // A piece can only lie above another pixel in a column holding two or more vertical runs; on a
    // clean frame there is none and the walk ends here.
    let mut last_row = vec![usize::MAX; w];
    let mut stacked = vec![false; w];
    let mut any_stacked = false;
    for (x, y) in skeleton.ones() {
        if last_row[x] != usize::MAX && y > last_row[x] + 1 {
            stacked[x] = true;
            any_stacked = true;
        }
        last_row[x] = y;
    }
    if !any_stacked {
        return 0;
    }
    let starts: Vec<(usize, usize)> = skeleton.ones().filter(|p| stacked[p.0]).collect();
    // The small components touching a stacked column, each once (at its first pixel in a stacked
    // column), then in the row-major order of their first pixels: removing one can end another's
    // shadowing, so the order is that of a walk over every component.
    let mut pieces: Vec<Vec<(usize, usize)>> = Vec::new();
    let mut piece: Vec<(usize, usize)> = Vec::with_capacity(min_px);
    // Every pixel a walk has reached: a small component is walked whole at its first start (the
    // starts come in row-major order, the order its first stacked pixel is found in), and a walk
    // that reaches a pixel seen before has reached a large component, since a small one seen before
    // would have been walked whole and held the start too.
    let mut seen = Bitmap::new(w, h);
    for &start in &starts {
        if seen.get(start.0 as isize, start.1 as isize) {
            continue;
        }
        let small = small_component(skeleton, &seen, start, min_px, &mut piece);
        for &(x, y) in &piece {
            seen.set(x, y, true);
        }
        if small {
            pieces.push(piece.clone());
        }
    }
    pieces.sort_by_cached_key(|piece| piece.iter().map(|p| (p.1, p.0)).min());
    let mut removed = 0;
    for piece in &pieces {
        if is_speck(skeleton, piece, h) {
            for &(x, y) in piece {
                skeleton.set(x, y, false);
            }
            removed += 1;
        }
    }
    removed
}

/// Columns on either side of a small piece searched for the rest of a broken line.
const CHAIN_GAP_PX: isize = 10;
/// Rows a neighbouring piece of a broken line may lie from the small piece's end.
const CHAIN_ROWS_PX: isize = 3;
/// Pixels walked from a link to see whether it runs on under the small piece.
const CHAIN_WALK_PX: usize = 160;

/// A small piece is a speck when it shadows something (a short piece of the line between two occlusions
/// has nothing below it) and is not one link of a chain: a faint line breaks into short pieces end to end
/// at one level, a mote or glint stands alone.
fn is_speck(skeleton: &Bitmap, piece: &[(usize, usize)], h: usize) -> bool {
    let shadows = piece.iter().any(|&(x, y)| {
        let bottom = piece
            .iter()
            .filter(|p| p.0 == x)
            .map(|p| p.1)
            .max()
            .unwrap_or(y);
        (bottom + 1..h).any(|yy| skeleton.get(x as isize, yy as isize))
    });
    if !shadows {
        return false;
    }
    // From every pixel of its leftmost and rightmost columns, outwards.
    let (Some(left), Some(right)) = (
        piece.iter().map(|p| p.0).min(),
        piece.iter().map(|p| p.0).max(),
    ) else {
        return false;
    };
    // A link is another piece at the end's level that does not run on under the piece: the line a speck
    // lies above also continues past the speck's ends, at its level when the speck is close above it.
    let mut seen: Vec<(usize, usize)> = Vec::new();
    let runs_under = |start: (usize, usize), seen: &mut Vec<(usize, usize)>| -> bool {
        seen.clear();
        seen.push(start);
        let mut next = 0;
        while next < seen.len() && seen.len() < CHAIN_WALK_PX {
            let (x, y) = seen[next];
            next += 1;
            if (left..=right).contains(&x) {
                return true;
            }
            for dy in -1isize..=1 {
                for dx in -1isize..=1 {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    if skeleton.get(nx, ny) && !seen.contains(&(nx as usize, ny as usize)) {
                        seen.push((nx as usize, ny as usize));
                    }
                }
            }
        }
        seen.iter().any(|p| (left..=right).contains(&p.0))
    };
    let mut linked = |x: usize, y: usize, dir: isize| {
        (1..=CHAIN_GAP_PX).any(|d| {
            let xx = x as isize + dir * d;
            (-CHAIN_ROWS_PX..=CHAIN_ROWS_PX).any(|dy| {
                let yy = y as isize + dy;
                skeleton.get(xx, yy)
                    && !piece.contains(&(xx as usize, yy as usize))
                    && !runs_under((xx as usize, yy as usize), &mut seen)
            })
        })
    };
    let chained = piece
        .iter()
        .any(|&(x, y)| (x == left && linked(x, y, -1)) || (x == right && linked(x, y, 1)));
    !chained
}

/// The 8-connected component of `start` into `piece` when it has fewer than `min_px` pixels (`true`);
/// `false` as soon as it reaches `min_px` or a pixel in `seen` (one of a large component's), so the
/// line costs at most `min_px` steps.
fn small_component(
    img: &Bitmap,
    seen: &Bitmap,
    start: (usize, usize),
    min_px: usize,
    piece: &mut Vec<(usize, usize)>,
) -> bool {
    piece.clear();
    piece.push(start);
    let mut next = 0;
    while next < piece.len() {
        let (x, y) = piece[next];
        next += 1;
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                let (nx, ny) = (x as isize + dx, y as isize + dy);
                if img.get(nx, ny) && !piece.contains(&(nx as usize, ny as usize)) {
                    if piece.len() + 1 >= min_px || seen.get(nx, ny) {
                        return false;
                    }
                    piece.push((nx as usize, ny as usize));
                }
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_on_runs_moves_each_pixel_to_its_runs_middle() {
        // Column 0: a run over rows 1–4 (middle 2, the upper of 2 and 3); column 1: rows 0–4 (middle 2);
        // column 2: a pixel on background stays; column 3: no pixel.
        let binary = Bitmap::from_rows(&[".#..", "##..", "##..", "##..", "##.."]);
        let mut line = Skeleton::from_rows(5, &[Some(4), Some(0), Some(3), None]);
        centre_on_runs(&mut line, &binary);
        assert_eq!(line.rows(), &[2, 2, 3, Skeleton::NONE]);
        // A pixel already in the middle stays where it is.
        centre_on_runs(&mut line, &binary);
        assert_eq!(line.rows(), &[2, 2, 3, Skeleton::NONE]);
    }

    #[test]
    fn a_forked_line_keeps_its_upper_branch() {
        // The line forks at column 3: the upper branch goes up, the lower (a reflection) goes down.
        let img = Bitmap::from_rows(&[
            ".......##", //
            ".....##..", //
            "####.....", //
            "....##...", //
            "......###", //
        ]);
        let s = topmost_per_column(&img);
        let got: Vec<Option<u16>> = (0..9).map(|u| s.row(u)).collect();
        let want = [2, 2, 2, 2, 3, 1, 1, 0, 0].map(Some);
        assert_eq!(got, want);
        assert_eq!(s.len(), 9);
    }

    #[test]
    fn empty_columns_stay_empty() {
        let img = Bitmap::from_rows(&["#..#", "#...", "...#"]);
        let s = topmost_per_column(&img);
        assert_eq!(s.pixels().collect::<Vec<_>>(), vec![(0, 0), (3, 0)]);
        assert_eq!(s.row(1), None);
        assert_eq!(s.to_bitmap().count_ones(), 2);
    }

    #[test]
    fn wide_images_cross_word_boundaries() {
        let img = Bitmap::from_fn(200, 4, |x, y| y == (x % 3) + 1 || y == 3);
        let s = topmost_per_column(&img);
        assert!((0..200).all(|u| s.row(u) == Some(((u % 3) + 1) as u16)));
    }

    #[test]
    fn small_pieces_above_the_line_go_and_short_pieces_of_the_line_stay() {
        let mut img = Bitmap::from_rows(&[
            "..#.........", // a speck above the line (3 px with the row below)
            ".##.........",
            "............",
            "............",
            "............",
            "............", // (more than CHAIN_ROWS_PX above the line: not a link of it)
            "#####...####", // the line, broken by an occlusion at columns 5..7 …
            "............",
            "......##....", // … where a 2-px piece of the line sits lower, with nothing below it
            "............",
        ]);
        assert_eq!(remove_small_components(&mut img, 4), 1);
        let s = topmost_per_column(&img);
        let rows: Vec<Option<u16>> = (0..12).map(|u| s.row(u)).collect();
        let r = |v: u16| Some(v);
        let want = vec![
            r(6),
            r(6),
            r(6),
            r(6),
            r(6),
            None,
            r(8),
            r(8),
            r(6),
            r(6),
            r(6),
            r(6),
        ];
        assert_eq!(rows, want);
        // A faint line broken into short pieces end to end, above a reflection: the pieces are links of
        // one chain (each has another within CHAIN_GAP_PX columns at its level) and stay.
        let mut faint = Bitmap::from_rows(&[
            "###..###...###..###", //
            "...................",
            "...................",
            "...................",
            "###################", // the reflection
        ]);
        assert_eq!(remove_small_components(&mut faint, 4), 0);
        assert_eq!(topmost_per_column(&faint).row(1), Some(0));
        // A speck close above the line is no link of it, even where the line passes its ends at its level:
        // flat (2 rows above) and sloped (the line y = 40 − x passes (15..21, 25..19) near the speck's end).
        let mut close = Bitmap::from_rows(&["..#", ".##", "...", "#####"]);
        assert_eq!(remove_small_components(&mut close, 4), 1);
        let mut sloped = Bitmap::new(40, 50);
        for x in 0..40 {
            sloped.set(x, 40 - x, true);
        }
        for x in 10..=12 {
            sloped.set(x, 22, true);
        }
        assert_eq!(remove_small_components(&mut sloped, 6), 1);
        assert_eq!(topmost_per_column(&sloped).row(11), Some(29));
        // 0 keeps everything (the paper): the speck wins its columns.
        let mut paper = Bitmap::from_rows(&["..#", ".##", "...", "###"]);
        assert_eq!(remove_small_components(&mut paper, 0), 0);
        assert_eq!(topmost_per_column(&paper).row(2), Some(0));
    }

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

    /// The walk over every component: the reference the column-filtered walk must match.
    fn remove_small_components_reference(skeleton: &mut Bitmap, min_px: usize) -> usize {
        let mut removed = 0;
        if min_px <= 1 {
            return removed;
        }
        let (w, h) = (skeleton.width(), skeleton.height());
        let mut seen = Bitmap::new(w, h);
        let mut component: Vec<(usize, usize)> = Vec::new();
        let mut stack: Vec<(usize, usize)> = Vec::new();
        let ones: Vec<(usize, usize)> = skeleton.ones().collect();
        for start in ones {
            if seen.get(start.0 as isize, start.1 as isize) {
                continue;
            }
            component.clear();
            seen.set(start.0, start.1, true);
            stack.push(start);
            while let Some((x, y)) = stack.pop() {
                component.push((x, y));
                for dy in -1isize..=1 {
                    for dx in -1isize..=1 {
                        let (nx, ny) = (x as isize + dx, y as isize + dy);
                        if skeleton.get(nx, ny) && !seen.get(nx, ny) {
                            seen.set(nx as usize, ny as usize, true);
                            stack.push((nx as usize, ny as usize));
                        }
                    }
                }
            }
            if component.len() < min_px && is_speck(skeleton, &component, h) {
                for &(x, y) in &component {
                    skeleton.set(x, y, false);
                }
                removed += 1;
            }
        }
        removed
    }

    proptest::proptest! {
        #[test]
        fn the_filtered_walk_removes_what_the_full_walk_removes(
            seed in proptest::prelude::any::<u64>(),
            w in 4usize..150,
            h in 4usize..40,
            min_px in 0usize..9,
        ) {
            // A wavy line near the bottom, plus random specks and short strokes anywhere.
            let mut state = seed | 1;
            let mut rnd = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state
            };
            let mut img = Bitmap::new(w, h);
            for x in 0..w {
                img.set(x, h - 2 - (x / 5) % 2, true);
            }
            for _ in 0..(rnd() % 12) {
                let (x, y) = ((rnd() as usize) % w, (rnd() as usize) % h);
                let len = (rnd() % 8) as usize;
                let (dx, dy) = ((rnd() % 3) as isize - 1, (rnd() % 3) as isize - 1);
                for k in 0..=len {
                    let (px, py) = (x as isize + dx * k as isize, y as isize + dy * k as isize);
                    if px >= 0 && py >= 0 && (px as usize) < w && (py as usize) < h {
                        img.set(px as usize, py as usize, true);
                    }
                }
            }
            let mut reference = img.clone();
            let want = remove_small_components_reference(&mut reference, min_px);
            let got = remove_small_components(&mut img, min_px);
            proptest::prop_assert_eq!(got, want);
            proptest::prop_assert_eq!(img, reference);
        }
    }
}
