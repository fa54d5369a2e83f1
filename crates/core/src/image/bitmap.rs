//! A binary image packed 64 pixels to a word, the data type between binarisation and thinning.
//!
//! Every row carries one zero word of padding on each side and the image one zero row above and
//! below, so the 3×3 neighbourhood of any pixel is read without bounds checks (outside is background).

/// A packed binary image. Bit `i` of word `w` of a row is column `64 w + i`.
#[derive(Clone, PartialEq, Eq)]
pub struct Bitmap {
    width: usize,
    height: usize,
    /// Words per stored row, padding included (`words + 2`).
    stride: usize,
    data: Vec<u64>,
}

impl Bitmap {
    /// An all-background image.
    pub fn new(width: usize, height: usize) -> Bitmap {
        let stride = width.div_ceil(64) + 2;
        Bitmap {
            width,
            height,
            stride,
            data: vec![0; stride * (height + 2)],
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Words holding pixels in each row (padding excluded).
    pub(crate) fn words_per_row(&self) -> usize {
        self.stride - 2
    }

    /// Whether the image has no pixels at all (zero width or height).
    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }

    /// Row `y` with its padding words: index 0 and `words_per_row() + 1` are always zero.
    /// `y` may be -1 or `height` (the zero rows).
    #[inline]
    pub(crate) fn padded_row(&self, y: isize) -> &[u64] {
        let start = (y + 1) as usize * self.stride;
        &self.data[start..start + self.stride]
    }

    #[inline]
    pub(crate) fn padded_row_mut(&mut self, y: usize) -> &mut [u64] {
        let start = (y + 1) * self.stride;
        &mut self.data[start..start + self.stride]
    }

    /// The pixel at column `x`, row `y`; outside the image is background.
    #[inline]
    pub fn get(&self, x: isize, y: isize) -> bool {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return false;
        }
        let (x, y) = (x as usize, y as usize);
        self.data[(y + 1) * self.stride + 1 + x / 64] >> (x % 64) & 1 == 1
    }

    /// Sets one pixel; panics if `(x, y)` lies outside (a programming error, not input data).
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, on: bool) {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside {}x{}",
            self.width,
            self.height
        );
        let word = &mut self.data[(y + 1) * self.stride + 1 + x / 64];
        let bit = 1u64 << (x % 64);
        if on {
            *word |= bit;
        } else {
            *word &= !bit;
        }
    }

    /// Number of foreground pixels.
    pub fn count_ones(&self) -> usize {
        self.data.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Foreground pixels `(x, y)` in row-major order.
    pub fn ones(&self) -> Ones<'_> {
        // The padding words are zero, so the rows' words can be walked as one run.
        let rows = &self.data[self.stride..self.stride * (self.height + 1)];
        Ones {
            words: rows,
            stride: self.stride,
            index: 0,
            word: rows.first().copied().unwrap_or(0),
        }
    }

    /// The vertical runs of foreground, `(x, top, bottom)` (rows inclusive), in the row-major order of
    /// their tops. A run starts where a pixel has none above it and ends where it has none below, so a
    /// whole word of 64 columns is settled by two bitwise operations and only the runs' ends are visited.
    pub(crate) fn vertical_runs(&self) -> Vec<(u16, u16, u16)> {
        self.runs_in_words(|_| 1..self.stride - 1)
    }

    /// [`Bitmap::vertical_runs`] visiting only the words `occupied` marks (it must mark every word
    /// holding foreground, as binarisation's [`Occupancy`] does): a frame's stripe fills a few words of
    /// a third of the rows.
    pub(crate) fn vertical_runs_in(&self, occupied: &Occupancy) -> Vec<(u16, u16, u16)> {
        debug_assert_eq!(occupied.height, self.height);
        self.runs_in_words(|y| occupied.words(y))
    }

    /// The vertical runs, reading in each row `y` the padded word indices `words(y)` gives (they
    /// must include every word of the row that holds foreground).
    #[inline]
    fn runs_in_words<I: Iterator<Item = usize>>(
        &self,
        words: impl Fn(usize) -> I,
    ) -> Vec<(u16, u16, u16)> {
        let mut runs: Vec<(u16, u16, u16)> = Vec::with_capacity(2 * self.width);
        // The run each column has open (its index in `runs`).
        let mut open = vec![0u32; self.width];
        for y in 0..self.height {
            let (up, cur, down) = (
                self.padded_row(y as isize - 1),
                self.padded_row(y as isize),
                self.padded_row(y as isize + 1),
            );
            for j in words(y) {
                let c = cur[j];
                if c == 0 {
                    continue;
                }
                for b in BitIter(c & !up[j]) {
                    let x = (j - 1) * 64 + b;
                    open[x] = runs.len() as u32;
                    runs.push((x as u16, y as u16, y as u16));
                }
                for b in BitIter(c & !down[j]) {
                    let x = (j - 1) * 64 + b;
                    runs[open[x] as usize].2 = y as u16;
                }
            }
        }
        runs
    }

    /// Builds an image from a predicate.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> bool) -> Bitmap {
        let mut b = Bitmap::new(width, height);
        for y in 0..height {
            for x in 0..width {
                if f(x, y) {
                    b.set(x, y, true);
                }
            }
        }
        b
    }

    /// Parses a picture, one string per row: `#` (or `1`) is foreground, anything else background.
    /// Rows may differ in length; the width is the longest.
    pub fn from_rows(rows: &[&str]) -> Bitmap {
        let width = rows.iter().map(|r| r.chars().count()).max().unwrap_or(0);
        let cells: Vec<Vec<bool>> = rows
            .iter()
            .map(|r| r.chars().map(|c| c == '#' || c == '1').collect())
            .collect();
        Bitmap::from_fn(width, rows.len(), |x, y| {
            cells[y].get(x).copied().unwrap_or(false)
        })
    }

    /// A grayscale picture of the image: foreground 255, background 0.
    pub fn to_gray_image(&self) -> ::image::GrayImage {
        let mut img = ::image::GrayImage::new(self.width as u32, self.height as u32);
        for (x, y) in self.ones() {
            img.put_pixel(x as u32, y as u32, ::image::Luma([255]));
        }
        img
    }

    /// The mask that clears the padding bits past the last column of a row's last word.
    pub(crate) fn last_word_mask(&self) -> u64 {
        match self.width % 64 {
            0 => u64::MAX,
            r => (1u64 << r) - 1,
        }
    }
}

/// Which words of each row of a [`Bitmap`] may hold foreground, one bit per padded word index (bit `j`
/// of a row's mask is word `j` of [`Bitmap::padded_row`]). A word not marked is background; a marked
/// one may still be empty. Binarisation knows it for free, so the passes after it visit only those
/// words: a frame's stripe fills a few words of a third of the rows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Occupancy {
    height: usize,
    /// Mask words per row.
    per_row: usize,
    masks: Vec<u64>,
}

impl Occupancy {
    /// Nothing marked, for an image of `stride` padded words a row and `height` rows.
    pub(crate) fn none(stride: usize, height: usize) -> Occupancy {
        let per_row = stride.div_ceil(64);
        Occupancy {
            height,
            per_row,
            masks: vec![0; per_row * height],
        }
    }

    /// The words of `bitmap` that hold foreground, found by reading every word.
    pub fn of(bitmap: &Bitmap) -> Occupancy {
        let mut occupied = Occupancy::none(bitmap.stride, bitmap.height);
        for y in 0..bitmap.height {
            let row = bitmap.padded_row(y as isize);
            let masks = occupied.row_mut(y);
            for (j, &word) in row.iter().enumerate() {
                masks[j / 64] |= u64::from(word != 0) << (j % 64);
            }
        }
        occupied
    }

    /// Row `y`'s mask words.
    #[inline]
    pub(crate) fn row(&self, y: usize) -> &[u64] {
        &self.masks[y * self.per_row..(y + 1) * self.per_row]
    }

    #[inline]
    pub(crate) fn row_mut(&mut self, y: usize) -> &mut [u64] {
        &mut self.masks[y * self.per_row..(y + 1) * self.per_row]
    }

    /// The marked words of row `y` (padded indices), left to right.
    #[inline]
    pub fn words(&self, y: usize) -> impl Iterator<Item = usize> + '_ {
        self.row(y)
            .iter()
            .enumerate()
            .flat_map(|(k, &m)| BitIter(m).map(move |b| 64 * k + b))
    }
}

impl std::fmt::Debug for Bitmap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "Bitmap {}x{}", self.width, self.height)?;
        for y in 0..self.height as isize {
            let line: String = (0..self.width as isize)
                .map(|x| if self.get(x, y) { '#' } else { '.' })
                .collect();
            writeln!(f, "{line}")?;
        }
        Ok(())
    }
}

/// The iterator of [`Bitmap::ones`]: skips empty words without looking at their bits (a skeleton
/// frame is mostly empty words).
pub struct Ones<'a> {
    words: &'a [u64],
    stride: usize,
    index: usize,
    /// What is left of `words[index]`.
    word: u64,
}

impl Iterator for Ones<'_> {
    type Item = (usize, usize);

    #[inline]
    fn next(&mut self) -> Option<(usize, usize)> {
        while self.word == 0 {
            self.index += 1;
            self.word = *self.words.get(self.index)?;
        }
        let b = self.word.trailing_zeros() as usize;
        self.word &= self.word - 1;
        let (y, w) = (self.index / self.stride, self.index % self.stride);
        Some(((w - 1) * 64 + b, y))
    }
}

/// Iterates the set bit positions of a word, lowest first.
pub(crate) struct BitIter(pub u64);

impl Iterator for BitIter {
    type Item = usize;

    #[inline]
    fn next(&mut self) -> Option<usize> {
        if self.0 == 0 {
            return None;
        }
        let b = self.0.trailing_zeros() as usize;
        self.0 &= self.0 - 1;
        Some(b)
    }
}

/// The eight neighbours of every pixel of one word, as words (bit `i` = the neighbour of column `i`).
/// `up`, `cur`, `down` are padded rows and `j` (≥ 1) the word index within them.
#[derive(Clone, Copy)]
pub(crate) struct Neighbours {
    pub n: u64,
    pub ne: u64,
    pub e: u64,
    pub se: u64,
    pub s: u64,
    pub sw: u64,
    pub w: u64,
    pub nw: u64,
}

impl Neighbours {
    #[inline(always)]
    pub fn of(up: &[u64], cur: &[u64], down: &[u64], j: usize) -> Neighbours {
        let east = |r: &[u64]| (r[j] >> 1) | (r[j + 1] << 63);
        let west = |r: &[u64]| (r[j] << 1) | (r[j - 1] >> 63);
        Neighbours {
            n: up[j],
            ne: east(up),
            e: east(cur),
            se: east(down),
            s: down[j],
            sw: west(down),
            w: west(cur),
            nw: west(up),
        }
    }

    /// In the order P2…P9 of Zhang & Suen: N, NE, E, SE, S, SW, W, NW.
    #[inline(always)]
    pub fn ring(&self) -> [u64; 8] {
        [
            self.n, self.ne, self.e, self.se, self.s, self.sw, self.w, self.nw,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ones_are_every_foreground_pixel_in_row_major_order() {
        for (w, h) in [(0, 0), (0, 3), (3, 0), (1, 1), (64, 2), (130, 5)] {
            let img = Bitmap::from_fn(w, h, |x, y| (x * 7 + y * 3) % 5 == 0 || x + 1 == w);
            let naive: Vec<(usize, usize)> = (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .filter(|&(x, y)| img.get(x as isize, y as isize))
                .collect();
            assert_eq!(img.ones().collect::<Vec<_>>(), naive, "{w}x{h}");
            assert_eq!(img.ones().count(), img.count_ones());
        }
    }

    #[test]
    fn get_set_and_ones_agree_across_word_boundaries() {
        let mut b = Bitmap::new(130, 3);
        for &(x, y) in &[(0, 0), (63, 1), (64, 1), (127, 2), (129, 2)] {
            b.set(x, y, true);
        }
        assert_eq!(b.count_ones(), 5);
        assert_eq!(
            b.ones().collect::<Vec<_>>(),
            vec![(0, 0), (63, 1), (64, 1), (127, 2), (129, 2)]
        );
        assert!(b.get(64, 1) && !b.get(65, 1) && !b.get(-1, 0) && !b.get(0, 3));
        b.set(64, 1, false);
        assert!(!b.get(64, 1));
    }

    #[test]
    fn neighbour_words_see_across_word_boundaries() {
        // Pixels at column 63 and 64 of row 1; the neighbours of column 64 include column 63 (west).
        let mut b = Bitmap::new(128, 3);
        b.set(63, 1, true);
        b.set(64, 0, true);
        let (up, cur, down) = (b.padded_row(0), b.padded_row(1), b.padded_row(2));
        let nb = Neighbours::of(up, cur, down, 2); // word holding columns 64..127
        assert_eq!(nb.w & 1, 1, "column 64 sees column 63 to its west");
        assert_eq!(nb.n & 1, 1, "column 64 sees (64, 0) to its north");
        let nb0 = Neighbours::of(up, cur, down, 1);
        assert_eq!(nb0.e >> 63, 0, "column 63 has nothing east in row 1");
        assert_eq!(nb0.ne >> 63, 1, "column 63 sees (64, 0) to its north-east");
    }

    #[test]
    fn from_rows_reads_a_picture() {
        let b = Bitmap::from_rows(&["#..", ".#", "..#"]);
        assert_eq!((b.width(), b.height()), (3, 3));
        assert_eq!(b.ones().collect::<Vec<_>>(), vec![(0, 0), (1, 1), (2, 2)]);
    }

    #[test]
    fn vertical_runs_are_each_columns_runs_in_the_order_of_their_tops() {
        let b = Bitmap::from_rows(&["#.#", "#..", "..#", "#.#"]);
        // Column 0: rows 0–1 and 3; column 2: row 0 and rows 2–3.
        assert_eq!(
            b.vertical_runs(),
            vec![(0, 0, 1), (2, 0, 0), (2, 2, 3), (0, 3, 3)]
        );
        assert!(Bitmap::new(70, 4).vertical_runs().is_empty());
        // Across a word boundary and down to the last row.
        for (w, h) in [(1, 1), (64, 3), (130, 7)] {
            let img = Bitmap::from_fn(w, h, |x, y| (x * 5 + y * y * 3) % 7 < 3 || x + 1 == w);
            let mut naive = Vec::new();
            for x in 0..w {
                let mut y = 0;
                while y < h {
                    if img.get(x as isize, y as isize) {
                        let top = y;
                        while y + 1 < h && img.get(x as isize, y as isize + 1) {
                            y += 1;
                        }
                        naive.push((x as u16, top as u16, y as u16));
                    }
                    y += 1;
                }
            }
            naive.sort_by_key(|&(x, top, _)| (top, x));
            assert_eq!(img.vertical_runs(), naive, "{w}x{h}");
        }
    }
}
