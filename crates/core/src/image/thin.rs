//! Zhang–Suen thinning (paper §III-B; T. Y. Zhang and C. Y. Suen, "A fast parallel algorithm for
//! thinning digital patterns", CACM 27(3), 1984), computed 64 pixels at a time.
//!
//! Each iteration has the paper's two subiterations. A pixel P1 with neighbours P2…P9 (N, NE, E, SE,
//! S, SW, W, NW) is deleted when 2 ≤ B(P1) ≤ 6 (foreground neighbours), A(P1) = 1 (0→1 transitions
//! in P2, P3, …, P9, P2), and in the first subiteration P2·P4·P6 = 0 and P4·P6·P8 = 0, in the second
//! P2·P4·P8 = 0 and P2·P6·P8 = 0. All pixels of a subiteration are decided on the image as it was
//! before it, so a whole word of 64 pixels is decided by a few dozen bitwise operations.
//!
//! Two additions make the result the one-pixel-wide, 8-connected line the later stages expect:
//! - The 1984 algorithm erases some tiny components outright (a 2×2 square, the last pixels of a
//!   2-pixel-thick diagonal). When a subiteration would delete every pixel of a component, its first
//!   pixel (row-major) is kept, so every 8-connected component of the input survives.
//! - Zhang–Suen leaves 4-connected "staircase" corners (a pixel with, say, its north and east
//!   neighbours set). A final sequential pass removes each such pixel whose neighbours stay
//!   8-connected without it ([`remove_staircases`]).

use super::bitmap::{BitIter, Bitmap, Neighbours};

/// Zhang–Suen thinning followed by staircase removal: a one-pixel-wide, 8-connected skeleton with
/// the 8-connected components of the input.
pub fn zhang_suen(input: &Bitmap) -> Bitmap {
    let mut img = input.clone();
    thin_in_place(&mut img);
    remove_staircases(&mut img);
    img
}

/// The Zhang–Suen iterations alone (with the component guard), until neither subiteration
/// deletes a pixel.
///
/// Only rows that can change are visited: a pixel's verdict depends on its 3×3 window alone, so
/// a row is examined again only when it or a neighbouring row lost a pixel since the last
/// subiteration of the same kind (the first two subiterations examine every row).
pub fn thin_in_place(img: &mut Bitmap) {
    if img.is_empty() {
        return;
    }
    let h = img.height();
    // Per row, the span of words holding foreground (empty when first > last).
    let mut spans: Vec<(usize, usize)> = (0..h)
        .map(|y| word_span(img.padded_row(y as isize)))
        .collect();
    // Rows changed by the previous subiteration and by the one before it.
    let mut changed_prev = vec![true; h];
    let mut changed_prev2 = vec![true; h];
    let mut changed = vec![false; h];
    let mut rows = Vec::with_capacity(h);
    let mut scratch = Scratch::new(img.words_per_row());
    let mut second = false;
    let mut quiet = 0;
    while quiet < 2 {
        rows.clear();
        rows.extend((0..h).filter(|&y| {
            spans[y].0 <= spans[y].1
                && (y.saturating_sub(1)..=(y + 1).min(h - 1))
                    .any(|r| changed_prev[r] || changed_prev2[r])
        }));
        changed.fill(false);
        let deleted = subiteration(img, &rows, &spans, second, &mut scratch, &mut changed);
        if deleted.is_empty() {
            quiet += 1;
        } else {
            quiet = 0;
            keep_vanishing_components(img, &deleted);
            for y in 0..h {
                if changed[y] {
                    spans[y] = word_span(img.padded_row(y as isize));
                }
            }
        }
        std::mem::swap(&mut changed_prev2, &mut changed_prev);
        std::mem::swap(&mut changed_prev, &mut changed);
        second = !second;
    }
}

/// First and last word (padded indices) of a row holding foreground; `(1, 0)` when empty.
fn word_span(row: &[u64]) -> (usize, usize) {
    match (
        row.iter().position(|&w| w != 0),
        row.iter().rposition(|&w| w != 0),
    ) {
        (Some(a), Some(b)) => (a, b),
        _ => (1, 0),
    }
}

/// Buffers reused across subiterations.
struct Scratch {
    /// The old contents of the last row modified (row `saved_row`).
    saved: Vec<u64>,
    saved_row: Option<usize>,
    del: Vec<u64>,
}

impl Scratch {
    fn new(words: usize) -> Scratch {
        Scratch {
            saved: vec![0; words + 2],
            saved_row: None,
            del: vec![0; words + 2],
        }
    }
}

/// One subiteration over `rows` (increasing). Every verdict is taken on the image as it was before
/// the subiteration: a modified row's old contents are kept for the row below it. Returns the
/// deleted pixels as (row, word index, bits) and marks the rows that changed.
#[allow(clippy::needless_range_loop)] // j also indexes the neighbouring rows
fn subiteration(
    img: &mut Bitmap,
    rows: &[usize],
    spans: &[(usize, usize)],
    second: bool,
    scratch: &mut Scratch,
    changed: &mut [bool],
) -> Vec<(usize, usize, u64)> {
    let mut deleted = Vec::new();
    scratch.saved_row = None;
    for &y in rows {
        let (first, last) = spans[y];
        let up_modified = y > 0 && scratch.saved_row == Some(y - 1);
        let (cur, down) = (img.padded_row(y as isize), img.padded_row(y as isize + 1));
        let up = if up_modified {
            &scratch.saved[..]
        } else {
            img.padded_row(y as isize - 1)
        };
        let mut row_any = 0u64;
        for j in first..=last {
            let c = cur[j];
            let d = if c == 0 {
                0
            } else {
                deletable_in(c, &Neighbours::of(up, cur, down, j), second)
            };
            scratch.del[j] = d;
            row_any |= d;
        }
        if row_any != 0 {
            scratch.saved.copy_from_slice(cur);
            scratch.saved_row = Some(y);
            changed[y] = true;
            let cur = img.padded_row_mut(y);
            for j in first..=last {
                let d = scratch.del[j];
                if d != 0 {
                    cur[j] &= !d;
                    deleted.push((y, j, d));
                }
            }
        }
    }
    deleted
}

/// [`deletable`] restricted to the pixels `c`, skipping the full test when none passes the
/// directional condition.
#[inline(always)]
fn deletable_in(c: u64, nb: &Neighbours, second: bool) -> u64 {
    let (n, e, s, w) = (nb.n, nb.e, nb.s, nb.w);
    let directional = if second {
        !(n & e & w) & !(n & s & w)
    } else {
        !(n & e & s) & !(e & s & w)
    };
    if c & directional == 0 {
        return 0;
    }
    c & deletable(nb, second)
}

/// The Zhang–Suen deletion conditions for 64 pixels at once (the caller masks with the pixels).
#[inline(always)]
fn deletable(nb: &Neighbours, second: bool) -> u64 {
    let (n, e, s, w) = (nb.n, nb.e, nb.s, nb.w);
    let directional = if second {
        !(n & e & w) & !(n & s & w)
    } else {
        !(n & e & s) & !(e & s & w)
    };
    let p = nb.ring();
    // A(P1) = 1: exactly one 0→1 transition around the ring.
    let (mut one, mut two) = (0u64, 0u64);
    // B(P1) ≥ 2 and B(P1) ≤ 6 (at least two background neighbours).
    let (mut f1, mut f2, mut z1, mut z2) = (0u64, 0u64, 0u64, 0u64);
    for k in 0..8 {
        let t = !p[k] & p[(k + 1) % 8];
        two |= one & t;
        one |= t;
        f2 |= f1 & p[k];
        f1 |= p[k];
        z2 |= z1 & !p[k];
        z1 |= !p[k];
    }
    one & !two & f2 & z2 & directional
}

/// Restores one pixel of every component that the last subiteration deleted entirely.
///
/// A component vanishes only if each of its pixels was deleted with no surviving neighbour, so only
/// such pixels are examined, by a flood fill over the deleted pixels.
fn keep_vanishing_components(img: &mut Bitmap, deleted: &[(usize, usize, u64)]) {
    let mut suspects = Vec::new();
    for &(y, j, d) in deleted {
        let (up, cur, down) = (
            img.padded_row(y as isize - 1),
            img.padded_row(y as isize),
            img.padded_row(y as isize + 1),
        );
        let nb = Neighbours::of(up, cur, down, j);
        let survivor_near = nb.ring().iter().fold(0, |acc, &v| acc | v);
        for b in BitIter(d & !survivor_near) {
            suspects.push(((j - 1) * 64 + b, y));
        }
    }
    if suspects.is_empty() {
        return;
    }
    let was_deleted = |x: isize, y: isize| -> bool {
        x >= 0
            && y >= 0
            && deleted.iter().any(|&(dy, j, d)| {
                dy == y as usize && j == x as usize / 64 + 1 && d >> (x as usize % 64) & 1 == 1
            })
    };
    for (x, y) in suspects {
        if img.get(x as isize, y as isize) {
            continue; // restored already, as part of an earlier suspect's component
        }
        if let Some(first) = wholly_deleted_component(img, &was_deleted, x, y) {
            img.set(first.0, first.1, true);
        }
    }
}

/// If the old component of `(x, y)` (survivors and deleted pixels) has no survivor, its first
/// pixel in row-major order.
fn wholly_deleted_component(
    img: &Bitmap,
    was_deleted: &impl Fn(isize, isize) -> bool,
    x: usize,
    y: usize,
) -> Option<(usize, usize)> {
    let mut stack = vec![(x, y)];
    let mut seen = vec![(x, y)];
    let mut first = (x, y);
    while let Some((cx, cy)) = stack.pop() {
        if (cy, cx) < (first.1, first.0) {
            first = (cx, cy);
        }
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                let (nx, ny) = (cx as isize + dx, cy as isize + dy);
                if img.get(nx, ny) {
                    return None; // a survivor: the component lives on
                }
                if was_deleted(nx, ny) && !seen.contains(&(nx as usize, ny as usize)) {
                    seen.push((nx as usize, ny as usize));
                    stack.push((nx as usize, ny as usize));
                }
            }
        }
    }
    Some(first)
}

/// Number of 8-connected groups among the foreground neighbours of a pixel, indexed by the ring
/// byte (bit k = P(k+2) of Zhang–Suen: N, NE, E, SE, S, SW, W, NW). Ring neighbours are adjacent
/// when consecutive, and the four edge neighbours (N, E, S, W) also touch their two neighbours two
/// steps away (N–E, E–S, S–W, W–N are diagonal neighbours of each other).
const RING_GROUPS: [u8; 256] = ring_groups();

const fn ring_groups() -> [u8; 256] {
    let mut table = [0u8; 256];
    let mut m = 0;
    while m < 256 {
        // Union-find over 8 ring positions.
        let mut parent = [0usize, 1, 2, 3, 4, 5, 6, 7];
        let mut k = 0;
        while k < 8 {
            let nexts = [(k + 1) % 8, (k + 2) % 8];
            let mut i = 0;
            while i < 2 {
                let other = nexts[i];
                let adjacent = i == 0 || k % 2 == 0;
                if adjacent && (m >> k) & 1 == 1 && (m >> other) & 1 == 1 {
                    let mut a = k;
                    while parent[a] != a {
                        a = parent[a];
                    }
                    let mut b = other;
                    while parent[b] != b {
                        b = parent[b];
                    }
                    if a != b {
                        parent[a] = b;
                    }
                }
                i += 1;
            }
            k += 1;
        }
        let mut groups = 0;
        let mut k2 = 0;
        while k2 < 8 {
            if (m >> k2) & 1 == 1 && parent[k2] == k2 {
                groups += 1;
            }
            k2 += 1;
        }
        table[m] = groups;
        m += 1;
    }
    table
}

/// The ring byte of pixel `(x, y)` (bit k = P(k+2): N, NE, E, SE, S, SW, W, NW), read straight
/// from the padded words. `(x, y)` must lie inside the image.
#[inline]
pub(crate) fn ring_byte(img: &Bitmap, x: isize, y: isize) -> u8 {
    debug_assert!(x >= 0 && y >= 0 && (x as usize) < img.width() && (y as usize) < img.height());
    // Bits x−1, x, x+1 of a padded row (padded bit index = column + 64).
    let trio = |row: &[u64]| -> u8 {
        let bit = x as usize + 63;
        let (wi, off) = (bit / 64, bit % 64);
        let lo = row[wi] >> off;
        let hi = if off > 61 {
            row[wi + 1] << (64 - off)
        } else {
            0
        };
        ((lo | hi) & 7) as u8
    };
    let (t, m, b) = (
        trio(img.padded_row(y - 1)),
        trio(img.padded_row(y)),
        trio(img.padded_row(y + 1)),
    );
    // Ring order N, NE, E, SE, S, SW, W, NW.
    (t >> 1 & 1)
        | (t >> 2 & 1) << 1
        | (m >> 2 & 1) << 2
        | (b >> 2 & 1) << 3
        | (b >> 1 & 1) << 4
        | (b & 1) << 5
        | (m & 1) << 6
        | (t & 1) << 7
}

/// Whether `p` is a redundant staircase pixel: two perpendicular edge neighbours set (N&E, E&S,
/// S&W or W&N) and its neighbours 8-connected without it.
#[inline]
fn is_staircase(ring: u8) -> bool {
    const N: u8 = 1;
    const E: u8 = 1 << 2;
    const S: u8 = 1 << 4;
    const W: u8 = 1 << 6;
    let perpendicular = [N | E, E | S, S | W, W | N]
        .into_iter()
        .any(|pair| ring & pair == pair);
    perpendicular && RING_GROUPS[ring as usize] == 1
}

/// Removes staircase pixels in row-major order until none is left. Each removal keeps the
/// neighbours connected and the pixel had two of them, so no component is split or erased.
/// Candidates (a pixel with two perpendicular edge neighbours) are found 64 at a time; only they
/// are examined one by one, in order, on the image as it changes; after the first pass only the
/// neighbours of removed pixels can have become staircases.
pub fn remove_staircases(img: &mut Bitmap) {
    let words = img.words_per_row();
    let mut candidates = Vec::new();
    for y in 0..img.height() {
        let (up, cur, down) = (
            img.padded_row(y as isize - 1),
            img.padded_row(y as isize),
            img.padded_row(y as isize + 1),
        );
        for j in 1..=words {
            let c = cur[j];
            if c == 0 {
                continue;
            }
            let nb = Neighbours::of(up, cur, down, j);
            let (n, e, s, w) = (nb.n, nb.e, nb.s, nb.w);
            let perpendicular = c & ((n & e) | (e & s) | (s & w) | (w & n));
            for b in BitIter(perpendicular) {
                candidates.push(((j - 1) * 64 + b, y));
            }
        }
    }
    let (w, h) = (img.width() as isize, img.height() as isize);
    while !candidates.is_empty() {
        let mut removed = Vec::new();
        for &(x, y) in &candidates {
            if img.get(x as isize, y as isize)
                && is_staircase(ring_byte(img, x as isize, y as isize))
            {
                img.set(x, y, false);
                removed.push((x, y));
            }
        }
        candidates.clear();
        for (x, y) in removed {
            for dy in -1isize..=1 {
                for dx in -1isize..=1 {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    if (0..w).contains(&nx) && (0..h).contains(&ny) && img.get(nx, ny) {
                        candidates.push((nx as usize, ny as usize));
                    }
                }
            }
        }
        candidates.sort_unstable_by_key(|&(x, y)| (y, x));
        candidates.dedup();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The 1984 algorithm pixel by pixel, without the guard or staircase pass: the reference the
    /// bit-parallel subiterations must match.
    fn zhang_suen_scalar(input: &Bitmap) -> Bitmap {
        let mut img = input.clone();
        loop {
            let mut changed = false;
            for second in [false, true] {
                let mut kill = Vec::new();
                for (x, y) in img.ones() {
                    let (x, y) = (x as isize, y as isize);
                    let p: Vec<bool> = [
                        (0, -1),
                        (1, -1),
                        (1, 0),
                        (1, 1),
                        (0, 1),
                        (-1, 1),
                        (-1, 0),
                        (-1, -1),
                    ]
                    .iter()
                    .map(|(dx, dy)| img.get(x + dx, y + dy))
                    .collect();
                    let b = p.iter().filter(|&&v| v).count();
                    let a = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
                    // The paper's products: P2·P4·P6 = 0 and P4·P6·P8 = 0 (first), P2·P4·P8 = 0 and
                    // P2·P6·P8 = 0 (second).
                    let (p2, p4, p6, p8) = (p[0] as u8, p[2] as u8, p[4] as u8, p[6] as u8);
                    let dir = if second {
                        p2 * p4 * p8 == 0 && p2 * p6 * p8 == 0
                    } else {
                        p2 * p4 * p6 == 0 && p4 * p6 * p8 == 0
                    };
                    if (2..=6).contains(&b) && a == 1 && dir {
                        kill.push((x as usize, y as usize));
                    }
                }
                changed |= !kill.is_empty();
                for (x, y) in kill {
                    img.set(x, y, false);
                }
            }
            if !changed {
                return img;
            }
        }
    }

    fn components(img: &Bitmap) -> Vec<Vec<(usize, usize)>> {
        let mut seen = Bitmap::new(img.width(), img.height());
        let mut out = Vec::new();
        for (x, y) in img.ones() {
            if seen.get(x as isize, y as isize) {
                continue;
            }
            let mut comp = vec![];
            let mut stack = vec![(x, y)];
            seen.set(x, y, true);
            while let Some((cx, cy)) = stack.pop() {
                comp.push((cx, cy));
                for dy in -1isize..=1 {
                    for dx in -1isize..=1 {
                        let (nx, ny) = (cx as isize + dx, cy as isize + dy);
                        if img.get(nx, ny) && !seen.get(nx, ny) {
                            seen.set(nx as usize, ny as usize, true);
                            stack.push((nx as usize, ny as usize));
                        }
                    }
                }
            }
            out.push(comp);
        }
        out
    }

    /// One pixel wide: no pixel could go without changing the 8-connectivity around it. Where a
    /// 2×2 block remains, each of its pixels joins a branch of its own (its ring has ≥ 2 groups).
    fn is_one_pixel_wide(img: &Bitmap) -> bool {
        img.ones().all(|(x, y)| {
            let (x, y) = (x as isize, y as isize);
            let ring = ring_byte(img, x, y);
            let in_block = [(1, 1), (1, -1), (-1, 1), (-1, -1)]
                .iter()
                .any(|&(dx, dy)| {
                    img.get(x + dx, y) && img.get(x, y + dy) && img.get(x + dx, y + dy)
                });
            !is_staircase(ring) && (!in_block || RING_GROUPS[ring as usize] >= 2)
        })
    }

    #[test]
    fn ring_groups_of_worked_configurations() {
        assert_eq!(RING_GROUPS[0], 0);
        assert_eq!(RING_GROUPS[0b0000_0001], 1); // N alone
        assert_eq!(RING_GROUPS[0b0000_0101], 1); // N and E touch diagonally
        assert_eq!(RING_GROUPS[0b0001_0001], 2); // N and S
        assert_eq!(RING_GROUPS[0b0000_1010], 2); // NE and SE do not touch
        assert_eq!(RING_GROUPS[0b1111_1111], 1);
        assert_eq!(RING_GROUPS[0b0100_0100], 2); // E and W
    }

    #[test]
    fn horizontal_bar_thins_to_its_middle_row() {
        // A 5-pixel-thick bar, 20 long: the skeleton is one row, inside the bar, spanning most of it.
        let bar = Bitmap::from_fn(24, 9, |x, y| (2..22).contains(&x) && (2..7).contains(&y));
        let skel = zhang_suen(&bar);
        let pts: Vec<_> = skel.ones().collect();
        assert!(pts.iter().all(|&(_, y)| y == 4), "{skel:?}");
        let xs: Vec<usize> = pts.iter().map(|p| p.0).collect();
        assert!(
            xs.len() >= 14 && xs.windows(2).all(|w| w[1] == w[0] + 1),
            "{skel:?}"
        );
        assert!(is_one_pixel_wide(&skel));
    }

    #[test]
    fn vertical_bar_of_even_width_thins_to_one_column() {
        let bar = Bitmap::from_fn(10, 20, |x, y| (3..7).contains(&x) && (2..18).contains(&y));
        let skel = zhang_suen(&bar);
        let cols: std::collections::BTreeSet<usize> = skel.ones().map(|p| p.0).collect();
        assert_eq!(cols.len(), 1, "{skel:?}");
        let col = *cols.iter().next().expect("one column");
        assert!((3..7).contains(&col));
        assert!(skel.count_ones() >= 10, "{skel:?}");
    }

    #[test]
    fn thick_diagonal_thins_to_an_8_connected_diagonal() {
        // A band |x − y| ≤ 2 (5 pixels across the diagonal direction).
        let band = Bitmap::from_fn(30, 30, |x, y| {
            (x as isize - y as isize).abs() <= 2 && (3..27).contains(&x)
        });
        let skel = zhang_suen(&band);
        assert!(is_one_pixel_wide(&skel), "{skel:?}");
        assert_eq!(components(&skel).len(), 1);
        // Every skeleton pixel lies within the band and at most one per row.
        for (x, y) in skel.ones() {
            assert!((x as isize - y as isize).abs() <= 2);
        }
        let rows: Vec<usize> = skel.ones().map(|p| p.1).collect();
        let unique: std::collections::BTreeSet<_> = rows.iter().collect();
        assert_eq!(unique.len(), rows.len(), "{skel:?}");
    }

    #[test]
    fn staircase_of_known_width_becomes_a_single_stepped_line() {
        // A 3-pixel-thick staircase rising 1 row every 4 columns.
        let stairs = Bitmap::from_fn(40, 16, |x, y| {
            let top = 2 + x / 4;
            (1..39).contains(&x) && y >= top && y < top + 3
        });
        let skel = zhang_suen(&stairs);
        assert!(is_one_pixel_wide(&skel), "{skel:?}");
        assert_eq!(components(&skel).len(), 1);
        // One pixel per column over the interior: a function of x.
        let cols: Vec<usize> = skel.ones().map(|p| p.0).collect();
        let unique: std::collections::BTreeSet<_> = cols.iter().collect();
        assert_eq!(unique.len(), cols.len(), "{skel:?}");
        assert!(cols.len() >= 30);
    }

    #[test]
    fn small_components_are_kept() {
        // The 1984 algorithm erases a 2×2 square; the guard keeps one pixel of it.
        let sq = Bitmap::from_rows(&["....", ".##.", ".##.", "...."]);
        assert_eq!(zhang_suen_scalar(&sq).count_ones(), 0);
        let skel = zhang_suen(&sq);
        assert_eq!(skel.ones().collect::<Vec<_>>(), vec![(1, 1)]);
        // A lone pixel and a 1-wide line are already thin.
        let dot = Bitmap::from_rows(&["...", ".#.", "..."]);
        assert_eq!(zhang_suen(&dot), dot);
        let line = Bitmap::from_rows(&["......", ".####.", "......"]);
        assert_eq!(zhang_suen(&line), line);
    }

    #[test]
    fn empty_and_full_images_do_not_panic() {
        assert_eq!(zhang_suen(&Bitmap::new(0, 0)).count_ones(), 0);
        assert_eq!(zhang_suen(&Bitmap::new(5, 5)).count_ones(), 0);
        let full = Bitmap::from_fn(70, 9, |_, _| true);
        let skel = zhang_suen(&full);
        assert_eq!(components(&skel).len(), 1);
        assert!(is_one_pixel_wide(&skel));
    }

    fn blobs(w: usize, h: usize, seed: u64, n: usize) -> Bitmap {
        let mut s = seed | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let shapes: Vec<(f64, f64, f64, f64)> = (0..n)
            .map(|_| {
                let r = next();
                (
                    (r % w as u64) as f64,
                    ((r >> 16) % h as u64) as f64,
                    1.0 + ((r >> 32) % 5) as f64,
                    0.5 + ((r >> 40) % 4) as f64,
                )
            })
            .collect();
        Bitmap::from_fn(w, h, |x, y| {
            shapes.iter().any(|&(cx, cy, rx, ry)| {
                let (dx, dy) = ((x as f64 - cx) / rx, (y as f64 - cy) / ry);
                dx * dx + dy * dy <= 1.0
            })
        })
    }

    proptest! {
        #[test]
        fn bit_parallel_subiterations_match_the_scalar_algorithm(seed in any::<u64>(), w in 3usize..140, h in 3usize..24) {
            // Without the guard: compare on shapes whose components all survive the 1984 algorithm.
            let img = blobs(w, h, seed, 6);
            let expected = zhang_suen_scalar(&img);
            if components(&expected).len() == components(&img).len() {
                let mut got = img.clone();
                thin_in_place(&mut got);
                prop_assert_eq!(got, expected);
            }
        }

        #[test]
        fn skeleton_is_thin_and_keeps_components(seed in any::<u64>(), w in 3usize..140, h in 3usize..24, n in 1usize..10) {
            let img = blobs(w, h, seed, n);
            let skel = zhang_suen(&img);
            prop_assert!(is_one_pixel_wide(&skel), "{:?}\n{:?}", img, skel);
            // A subset of the input with the same number of components, each input component holding one.
            for (x, y) in skel.ones() {
                prop_assert!(img.get(x as isize, y as isize));
            }
            let comps = components(&img);
            prop_assert_eq!(components(&skel).len(), comps.len());
            for c in comps {
                prop_assert!(c.iter().any(|&(x, y)| skel.get(x as isize, y as isize)));
            }
        }

        #[test]
        fn random_noise_keeps_components(seed in any::<u64>(), w in 2usize..70, h in 2usize..12) {
            let mut s = seed | 1;
            let img = Bitmap::from_fn(w, h, |_, _| { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s % 3 != 0 });
            let skel = zhang_suen(&img);
            prop_assert!(is_one_pixel_wide(&skel), "{:?}\n{:?}", img, skel);
            prop_assert_eq!(components(&skel).len(), components(&img).len());
        }
    }
}
