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

    /// The raw rows to change in place (each [`Skeleton::NONE`] or `< height`).
    pub(crate) fn rows_mut(&mut self) -> &mut [u16] {
        &mut self.rows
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
pub(crate) fn centre_on_runs(skeleton: &mut Skeleton, binary: &Bitmap) {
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
