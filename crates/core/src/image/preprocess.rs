//! Preprocessing (paper §III-A): ROI, grayscale by the weighted average, 3×3 median, global threshold.
//!
//! The reference stages ([`grayscale`], [`median3x3`], [`threshold`]) follow OpenCV bit for bit
//! (`cvtColor(RGB2GRAY)`, `medianBlur(3)` with replicated borders, `threshold(THRESH_BINARY)`).
//! [`binarize`] computes the same binary image much faster, by two exact reformulations:
//! - a gray value is a convex combination of the channels, so a 64-pixel run whose bytes are all
//!   `≤ t` is background without computing any gray value;
//! - the median of nine values exceeds `t` exactly when at least five of them do, so the median
//!   followed by the threshold is a 5-of-9 majority vote over the thresholded pixels, done 64 pixels
//!   at a time with bitwise adders.

use super::bitmap::{BitIter, Bitmap, Occupancy};
use super::threshold::{BackgroundParams, FrameThreshold, ThresholdMode, frame_threshold};
use crate::frame::{Frame, Roi};

/// ITU-R BT.601 luma weights in OpenCV's 14-bit fixed point (`R2Y`, `G2Y`, `B2Y`; they sum to 2^14).
const R2Y: u32 = 4899;
const G2Y: u32 = 9617;
const B2Y: u32 = 1868;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PreprocessError {
    #[error("the ROI {roi} lies outside the {width}x{height} frame")]
    RoiOutside { roi: Roi, width: u32, height: u32 },
    #[error("the frame is empty ({width}x{height})")]
    EmptyFrame { width: u32, height: u32 },
    #[error("the ROI {roi} is too tall: at most {max} rows are supported")]
    TooTall { roi: Roi, max: u32 },
}

/// The tallest ROI the pruned skeleton can index (rows are stored as `u16`, one value reserved).
const MAX_ROI_HEIGHT: u32 = u16::MAX as u32 - 1;

/// Parameters of preprocessing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreprocessParams {
    /// Global binarisation threshold (§III-A, "an empirical threshold"): a pixel is laser when its
    /// gray value is strictly above it, as OpenCV's `THRESH_BINARY`. With
    /// [`ThresholdMode::Background`] the floor of each frame's threshold.
    pub threshold: u8,
    /// Whether the threshold is fixed (the paper's) or raised above a bright frame's background.
    pub mode: ThresholdMode,
    /// How [`ThresholdMode::Background`] reads the background.
    pub background: BackgroundParams,
}

impl Default for PreprocessParams {
    fn default() -> Self {
        PreprocessParams {
            threshold: 60,
            mode: ThresholdMode::default(),
            background: BackgroundParams::default(),
        }
    }
}

impl PreprocessParams {
    /// This frame's threshold ([`frame_threshold`]).
    pub fn frame_threshold(&self, view: &RoiView) -> FrameThreshold {
        frame_threshold(view, self.threshold, self.mode, &self.background)
    }
}

/// A borrowed rectangle of 8-bit gray (`channels == 1`) or interleaved RGB (`channels == 3`) pixels.
#[derive(Debug, Clone, Copy)]
pub struct RoiView<'a> {
    bytes: &'a [u8],
    width: usize,
    height: usize,
    /// Bytes from one row to the next.
    stride: usize,
    channels: usize,
}

impl<'a> RoiView<'a> {
    /// A view of `roi` inside `frame` (no copy). Errors when the ROI is empty or leaves the frame.
    pub fn new(frame: &'a Frame, roi: Roi) -> Result<RoiView<'a>, PreprocessError> {
        let (width, height) = (frame.width(), frame.height());
        if width == 0 || height == 0 {
            return Err(PreprocessError::EmptyFrame { width, height });
        }
        if !roi.fits(width, height) {
            return Err(PreprocessError::RoiOutside { roi, width, height });
        }
        if roi.height > MAX_ROI_HEIGHT {
            return Err(PreprocessError::TooTall {
                roi,
                max: MAX_ROI_HEIGHT,
            });
        }
        let channels = frame.channels();
        let stride = width as usize * channels;
        let start = roi.y as usize * stride + roi.x as usize * channels;
        Ok(RoiView {
            bytes: &frame.as_bytes()[start..],
            width: roi.width as usize,
            height: roi.height as usize,
            stride,
            channels,
        })
    }

    /// The whole frame.
    pub fn full(frame: &'a Frame) -> Result<RoiView<'a>, PreprocessError> {
        RoiView::new(frame, Roi::full(frame.width(), frame.height()))
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Row `y`: `width * channels` bytes.
    #[inline]
    pub fn row(&self, y: usize) -> &'a [u8] {
        let start = y * self.stride;
        &self.bytes[start..start + self.width * self.channels]
    }

    /// Column `x`, read pixel by pixel down the rows (`x < width`).
    #[inline]
    pub fn column(&self, x: usize) -> Column<'a> {
        debug_assert!(x < self.width);
        Column {
            bytes: self.bytes,
            stride: self.stride,
            offset: x * self.channels,
            rgb: self.channels != 1,
        }
    }
}

/// One column of a [`RoiView`]: the gray value of any row without slicing the row out first.
#[derive(Debug, Clone, Copy)]
pub struct Column<'a> {
    bytes: &'a [u8],
    stride: usize,
    offset: usize,
    rgb: bool,
}

impl Column<'_> {
    /// The gray value at row `y` (BT.601 for RGB, as [`grayscale`] computes it).
    #[inline(always)]
    pub fn gray(&self, y: usize) -> u8 {
        let i = y * self.stride + self.offset;
        if self.rgb {
            let p = &self.bytes[i..i + 3];
            luma(p[0], p[1], p[2])
        } else {
            self.bytes[i]
        }
    }
}

/// BT.601 gray value of one RGB pixel, rounded as OpenCV does.
#[inline(always)]
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((R2Y * r as u32 + G2Y * g as u32 + B2Y * b as u32 + (1 << 13)) >> 14) as u8
}

/// Grayscale conversion by the weighted average (RGB), or a copy (gray).
pub fn grayscale(view: &RoiView) -> ::image::GrayImage {
    let mut out = ::image::GrayImage::new(view.width as u32, view.height as u32);
    let w = view.width;
    for (y, dst) in out.chunks_exact_mut(w.max(1)).enumerate().take(view.height) {
        let src = view.row(y);
        if view.channels == 1 {
            dst.copy_from_slice(src);
        } else {
            for (d, px) in dst.iter_mut().zip(src.chunks_exact(3)) {
                *d = luma(px[0], px[1], px[2]);
            }
        }
    }
    out
}

/// 3×3 median filter with replicated borders (OpenCV `medianBlur(src, 3)`).
pub fn median3x3(img: &::image::GrayImage) -> ::image::GrayImage {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut out = ::image::GrayImage::new(w as u32, h as u32);
    let src = img.as_raw();
    let at = |x: isize, y: isize| {
        let x = x.clamp(0, w as isize - 1) as usize;
        let y = y.clamp(0, h as isize - 1) as usize;
        src[y * w + x]
    };
    for y in 0..h as isize {
        for x in 0..w as isize {
            let mut win = [0u8; 9];
            for (i, (dx, dy)) in (-1..=1)
                .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                .enumerate()
            {
                win[i] = at(x + dx, y + dy);
            }
            win.sort_unstable();
            out.put_pixel(x as u32, y as u32, ::image::Luma([win[4]]));
        }
    }
    out
}

/// Global binarisation: foreground where the gray value is strictly above `t`.
pub fn threshold(img: &::image::GrayImage, t: u8) -> Bitmap {
    let w = img.width() as usize;
    Bitmap::from_fn(w, img.height() as usize, |x, y| img.as_raw()[y * w + x] > t)
}

/// ROI → grayscale → 3×3 median → threshold, in one pass, equal to
/// `threshold(&median3x3(&grayscale(view)), t)` pixel for pixel.
pub fn binarize(view: &RoiView, t: u8) -> Bitmap {
    binarize_occupied(view, t).0
}

/// [`binarize`] and the words of each row that hold its foreground (exactly those), for the passes
/// after it to visit only them.
pub(crate) fn binarize_occupied(view: &RoiView, t: u8) -> (Bitmap, Occupancy) {
    let raw = threshold_bits(view, t);
    majority3x3(&raw)
}

/// The thresholded gray image, with each row's padding bits set to replicate its border pixels
/// (bit 63 of the left pad word = column 0, bit `width` = column `width − 1`), ready for
/// [`majority3x3`], and which of its data words hold a pixel.
struct RawBits {
    bits: Bitmap,
    occupied: Occupancy,
}

fn threshold_bits(view: &RoiView, t: u8) -> RawBits {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { threshold_bits_avx2(view, t) };
    }
    match view.channels {
        1 => threshold_bits_of::<1, false>(view, t),
        _ => threshold_bits_of::<3, false>(view, t),
    }
}

/// [`threshold_bits`] compiled for AVX2: the dark test reads 32 bytes at a time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn threshold_bits_avx2(view: &RoiView, t: u8) -> RawBits {
    match view.channels {
        1 => threshold_bits_of::<1, true>(view, t),
        _ => threshold_bits_of::<3, true>(view, t),
    }
}

/// [`threshold_bits`] for `CH` channels; `AVX2` only where the caller checked the CPU has it.
#[inline(always)]
fn threshold_bits_of<const CH: usize, const AVX2: bool>(view: &RoiView, t: u8) -> RawBits {
    let (w, h) = (view.width, view.height);
    let mut bits = Bitmap::new(w, h);
    let mut occupied = Occupancy::none(w.div_ceil(64) + 2, h);
    let full = w / 64;
    for y in 0..h {
        let src = view.row(y);
        let dst = bits.padded_row_mut(y);
        let marks = occupied.row_mut(y);
        let mut any = false;
        // Blocks of 64 pixels. Gray ≤ max(R, G, B), so a block with no byte above t is background
        // without computing any gray value: one test settles it.
        for (k, block) in src.chunks_exact(64 * CH).enumerate() {
            if !block_above::<CH, AVX2>(block, t) {
                continue;
            }
            let mut word = 0u64;
            for (r, run) in block.chunks_exact(16 * CH).enumerate() {
                word |= run_above::<CH, AVX2>(run, t) << (16 * r);
            }
            if word != 0 {
                dst[1 + k] = word;
                marks[(1 + k) / 64] |= 1 << ((1 + k) % 64);
                any = true;
            }
        }
        // The last, partial word: runs of 16 pixels, then the pixels left.
        let rest = &src[full * 64 * CH..];
        if !rest.is_empty() {
            let mut runs = rest.chunks_exact(16 * CH);
            let mut word = 0u64;
            for (r, run) in runs.by_ref().enumerate() {
                word |= run_above::<CH, AVX2>(run, t) << (16 * r);
            }
            let tail = runs.remainder();
            let tail_bits = if CH == 1 {
                tail.iter()
                    .enumerate()
                    .fold(0u64, |acc, (i, &g)| acc | ((g > t) as u64) << i)
            } else {
                rgb_above(tail, t)
            };
            word |= tail_bits << ((rest.len() - tail.len()) / CH);
            if word != 0 {
                dst[1 + full] = word;
                marks[(1 + full) / 64] |= 1 << ((1 + full) % 64);
                any = true;
            }
        }
        if any {
            // Replicate the border columns into the padding (OpenCV's BORDER_REPLICATE).
            // The padding is not marked: it holds a pixel only beside a marked word.
            dst[0] = (dst[1] & 1) << 63;
            let last_px = (dst[1 + (w - 1) / 64] >> ((w - 1) % 64)) & 1;
            dst[1 + w / 64] |= last_px << (w % 64);
        }
    }
    RawBits { bits, occupied }
}

/// Whether any byte of a block of 64 pixels exceeds `t`.
#[inline(always)]
fn block_above<const CH: usize, const AVX2: bool>(block: &[u8], t: u8) -> bool {
    #[cfg(target_arch = "x86_64")]
    if CH == 3 && AVX2 {
        // SAFETY: AVX2 is only asked for by threshold_bits_avx2, which runs where the CPU has it.
        return unsafe { any_above_192_avx2(block, t) };
    }
    if CH == 1 {
        any_above_n::<64>(block, t)
    } else {
        any_above_n::<192>(block, t)
    }
}

/// Bit i set where pixel i of a run of 16 has a gray value above `t`.
#[inline(always)]
fn run_above<const CH: usize, const AVX2: bool>(run: &[u8], t: u8) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if CH == 3 && AVX2 {
        // SAFETY: AVX2 is only asked for by threshold_bits_avx2, which runs where the CPU has it.
        return unsafe { rgb_run_above_ssse3(run, t) };
    }
    if CH == 1 {
        gray_above_16(run, t)
    } else {
        rgb_run_above(run, t)
    }
}

/// Whether any of the 192 bytes exceeds `t`, 32 at a time.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
fn any_above_192_avx2(bytes: &[u8], t: u8) -> bool {
    use std::arch::x86_64::*;
    let bytes: &[u8; 192] = bytes.try_into().expect("block of 192 bytes");
    let p = bytes.as_ptr() as *const __m256i;
    // SAFETY: the six loads read bytes 0..192 of the array.
    let (a, b, c) = unsafe {
        (
            _mm256_max_epu8(_mm256_loadu_si256(p), _mm256_loadu_si256(p.add(1))),
            _mm256_max_epu8(_mm256_loadu_si256(p.add(2)), _mm256_loadu_si256(p.add(3))),
            _mm256_max_epu8(_mm256_loadu_si256(p.add(4)), _mm256_loadu_si256(p.add(5))),
        )
    };
    let over = _mm256_subs_epu8(
        _mm256_max_epu8(_mm256_max_epu8(a, b), c),
        _mm256_set1_epi8(t as i8),
    );
    _mm256_testz_si256(over, over) == 0
}

/// Bit i set where RGB pixel i of the run (at most 64 pixels) has a gray value above `t`.
#[inline]
fn rgb_above(run: &[u8], t: u8) -> u64 {
    run.chunks_exact(3).enumerate().fold(0u64, |acc, (i, px)| {
        acc | ((luma(px[0], px[1], px[2]) > t) as u64) << i
    })
}

/// Whether any of the `N` bytes (a multiple of 16) exceeds `t`; the fixed size lets the loop unroll.
#[inline(always)]
fn any_above_n<const N: usize>(bytes: &[u8], t: u8) -> bool {
    let bytes: &[u8; N] = bytes.try_into().expect("block of N bytes");
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of the x86-64 baseline; every load reads 16 bytes inside the array.
        unsafe {
            let p = bytes.as_ptr() as *const __m128i;
            let mut acc = _mm_loadu_si128(p);
            for i in 1..N / 16 {
                acc = _mm_max_epu8(acc, _mm_loadu_si128(p.add(i)));
            }
            let over = _mm_subs_epu8(acc, _mm_set1_epi8(t as i8));
            _mm_movemask_epi8(_mm_cmpeq_epi8(over, _mm_setzero_si128())) != 0xFFFF
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        bytes.iter().fold(0u8, |m, &b| m.max(b)) > t
    }
}

/// Bit i set where RGB pixel i of 16 has a gray value above `t`. The bytes above `t` are found
/// 16 at a time; gray values are computed only for the pixels with some but not all of their bytes
/// above it (gray lies between the smallest and the largest channel), so a dark run costs a few
/// instructions and a noise pixel one gray value.
#[inline(always)]
fn rgb_run_above(run: &[u8], t: u8) -> u64 {
    let run: &[u8; 48] = run.try_into().expect("16 RGB pixels");
    #[cfg(target_arch = "x86_64")]
    let bytes_over: u64 = {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of the x86-64 baseline.
        let mask = |v: __m128i| unsafe { _mm_movemask_epi8(v) } as u32 as u64;
        let [a, b, c] = dark_bytes_48(run, t);
        !(mask(a) | mask(b) << 16 | mask(c) << 32) & 0xFFFF_FFFF_FFFF
    };
    #[cfg(not(target_arch = "x86_64"))]
    let bytes_over: u64 = run
        .iter()
        .enumerate()
        .fold(0u64, |acc, (i, &b)| acc | ((b > t) as u64) << i);
    if bytes_over == 0 {
        return 0;
    }
    // Bit 3i: pixel i has a byte above t; all three of its bytes. A gray value is at least the
    // smallest channel (the weights sum to 1 and it rounds to nearest), so a pixel whose three bytes
    // are above t is above it without computing it: most of a lit stripe.
    const FIRST_BYTES: u64 = 0x2492_4924_9249;
    let any = (bytes_over | bytes_over >> 1 | bytes_over >> 2) & FIRST_BYTES;
    let all = bytes_over & bytes_over >> 1 & bytes_over >> 2 & FIRST_BYTES;
    let mut out = 0u64;
    for bit in BitIter(all) {
        out |= 1 << (bit / 3);
    }
    for bit in BitIter(any & !all) {
        out |= ((luma(run[bit], run[bit + 1], run[bit + 2]) > t) as u64) << (bit / 3);
    }
    out
}

/// The 48 bytes of 16 RGB pixels as three vectors, 0xFF where a byte is at most `t` (SSE2).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn dark_bytes_48(run: &[u8; 48], t: u8) -> [std::arch::x86_64::__m128i; 3] {
    use std::arch::x86_64::*;
    let p = run.as_ptr() as *const __m128i;
    // SAFETY: SSE2 is part of the x86-64 baseline; the loads read bytes 0..48 of the array.
    unsafe {
        let (tv, zero) = (_mm_set1_epi8(t as i8), _mm_setzero_si128());
        [0, 1, 2].map(|i| _mm_cmpeq_epi8(_mm_subs_epu8(_mm_loadu_si128(p.add(i)), tv), zero))
    }
}

/// [`rgb_run_above`] with byte shuffles (SSSE3, part of AVX2): each pixel's three "above `t`" flags
/// are gathered into three vectors, one lane a pixel, so the pixels with all three bytes above `t`
/// and those with none come out as two 16-bit masks without a loop over bits; a gray value is
/// computed only for the pixels with some bytes above `t` but not all.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
fn rgb_run_above_ssse3(run: &[u8], t: u8) -> u64 {
    use std::arch::x86_64::*;
    let run: &[u8; 48] = run.try_into().expect("16 RGB pixels");
    let [da, db, dc] = dark_bytes_48(run, t);
    if _mm_movemask_epi8(_mm_and_si128(_mm_and_si128(da, db), dc)) == 0xFFFF {
        return 0; // all 48 bytes dark
    }
    // Lane i of channel k takes byte 3i + k of the 48: from `a` for 3i + k < 16, `b` below 32, `c`
    // above; −1 (0x80) zeroes the lanes another vector supplies.
    let gather = |k: i8| {
        let idx = |i: i8, lo: i8| {
            let at = 3 * i + k - lo;
            if (0..16).contains(&at) { at } else { -1 }
        };
        let mask = |lo: i8| {
            _mm_setr_epi8(
                idx(0, lo),
                idx(1, lo),
                idx(2, lo),
                idx(3, lo),
                idx(4, lo),
                idx(5, lo),
                idx(6, lo),
                idx(7, lo),
                idx(8, lo),
                idx(9, lo),
                idx(10, lo),
                idx(11, lo),
                idx(12, lo),
                idx(13, lo),
                idx(14, lo),
                idx(15, lo),
            )
        };
        _mm_or_si128(
            _mm_or_si128(
                _mm_shuffle_epi8(da, mask(0)),
                _mm_shuffle_epi8(db, mask(16)),
            ),
            _mm_shuffle_epi8(dc, mask(32)),
        )
    };
    let (r, g, bl) = (gather(0), gather(1), gather(2));
    let some_dark = _mm_movemask_epi8(_mm_or_si128(_mm_or_si128(r, g), bl)) as u32;
    let all_dark = _mm_movemask_epi8(_mm_and_si128(_mm_and_si128(r, g), bl)) as u32;
    // All three bytes above t: above it (gray lies between the smallest and the largest channel).
    let mut out = u64::from(!some_dark & 0xFFFF);
    for i in BitIter(u64::from(some_dark & !all_dark)) {
        out |= ((luma(run[3 * i], run[3 * i + 1], run[3 * i + 2]) > t) as u64) << i;
    }
    out
}

/// Bit i set where gray byte i of 16 exceeds `t`.
#[inline(always)]
fn gray_above_16(run: &[u8], t: u8) -> u64 {
    let run: &[u8; 16] = run.try_into().expect("16 gray pixels");
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of the x86-64 baseline; the load reads the 16 bytes of the array.
        unsafe {
            let v = _mm_loadu_si128(run.as_ptr() as *const __m128i);
            let over = _mm_subs_epu8(v, _mm_set1_epi8(t as i8));
            (!_mm_movemask_epi8(_mm_cmpeq_epi8(over, _mm_setzero_si128())) & 0xFFFF) as u64
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        run.iter()
            .enumerate()
            .fold(0u64, |acc, (i, &g)| acc | ((g > t) as u64) << i)
    }
}

/// 5-of-9 majority over each pixel's 3×3 window, rows and columns replicated at the borders, and the
/// words of its rows that hold foreground.
///
/// One function on purpose: it is binarisation's inner loop, and the candidate masks, the column sums
/// and the row slices it shares between its steps stay in registers and bounds-check-free only while
/// the steps sit in one body (docs/benchmarks.md, "Image stage", holds its cost).
fn majority3x3(raw: &RawBits) -> (Bitmap, Occupancy) {
    let src = &raw.bits;
    let (w, h) = (src.width(), src.height());
    let words = src.words_per_row();
    let mut out = Bitmap::new(w, h);
    let mut occupied = Occupancy::none(words + 2, h);
    if w == 0 || h == 0 {
        return (out, occupied);
    }
    let last_mask = src.last_word_mask();
    // The words within one word of a pixel of each row (a window's three columns lie in them).
    let per_row = raw.occupied.row(0).len();
    let mut near = vec![0u64; per_row * h];
    for (y, grown) in near.chunks_exact_mut(per_row).enumerate() {
        dilate(raw.occupied.row(y), grown);
    }
    let near_row = |y: usize| &near[y * per_row..(y + 1) * per_row];
    // Data words only (padded indices 1..=words).
    let mut data = vec![0u64; per_row];
    for j in 1..=words {
        data[j / 64] |= 1 << (j % 64);
    }
    let mut candidates = vec![0u64; data.len()];
    let mut summed = vec![0u64; data.len()];
    let stride = words + 2;
    let mut h0 = vec![0u64; stride];
    let mut h1 = vec![0u64; stride];
    for y in 0..h {
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
        // 5 of 9 needs pixels in two of the three rows (a row holds at most 3 of them), so only a word
        // near pixels of two rows can hold any: the stripe's few words, not a row of isolated noise.
        let mut any = 0;
        for (k, c) in candidates.iter_mut().enumerate() {
            let (a, b, d) = (near_row(yu)[k], near_row(y)[k], near_row(yd)[k]);
            *c = ((a & b) | (a & d) | (b & d)) & data[k];
            any |= *c;
        }
        if any == 0 {
            continue;
        }
        let (up, cur, down) = (
            src.padded_row(yu as isize),
            src.padded_row(y as isize),
            src.padded_row(yd as isize),
        );
        // Column sums of the three rows as 2-bit numbers (h1 h0), on the candidates and the word
        // either side of each.
        dilate(&candidates, &mut summed);
        for (k, &mask) in summed.iter().enumerate() {
            for j in BitIter(mask).map(|b| 64 * k + b) {
                let (a, b, c) = (up[j], cur[j], down[j]);
                h0[j] = a ^ b ^ c;
                h1[j] = (a & b) | (c & (a ^ b));
            }
        }
        let dst = out.padded_row_mut(y);
        let marks = occupied.row_mut(y);
        for (k, &mask) in candidates.iter().enumerate() {
            for j in BitIter(mask).map(|b| 64 * k + b) {
                // Five of a window's nine need two pixels in one of its columns (three columns of at
                // most one make three): a word of isolated noise has no column sum of two near it.
                let (x1, y1, z1) = (
                    h1[j],
                    (h1[j] << 1) | (h1[j - 1] >> 63),
                    (h1[j] >> 1) | (h1[j + 1] << 63),
                );
                if x1 | y1 | z1 == 0 {
                    continue;
                }
                let x0 = h0[j];
                let (y0, z0) = ((x0 << 1) | (h0[j - 1] >> 63), (x0 >> 1) | (h0[j + 1] << 63));
                // Total = (x0 + y0 + z0) + 2 (x1 + y1 + z1); the low sum's carry joins the twos.
                let ones = x0 ^ y0 ^ z0;
                let carry = (x0 & y0) | (z0 & (x0 ^ y0));
                // Count of the four "two" bits (x1, y1, z1, carry): at least 2, at least 3.
                let (a, b, c, d) = (x1, y1, z1, carry);
                let ge2 = (a & b) | (c & d) | ((a | b) & (c | d));
                let ge3 = (a & b & (c | d)) | (c & d & (a | b));
                // Total ≥ 5  ⇔  twos ≥ 3, or twos = 2 and the ones bit.
                let mut word = ge3 | (ge2 & ones);
                if j == words {
                    word &= last_mask;
                }
                if word != 0 {
                    dst[j] = word;
                    marks[k] |= 1 << (j % 64);
                }
            }
        }
    }
    (out, occupied)
}

/// A row's word mask grown by one word either way, into `grown`.
fn dilate(mask: &[u64], grown: &mut [u64]) {
    for (k, g) in grown.iter_mut().enumerate() {
        let m = mask[k];
        *g = m | m << 1 | m >> 1;
        if k > 0 {
            *g |= mask[k - 1] >> 63;
        }
        if k + 1 < mask.len() {
            *g |= mask[k + 1] << 63;
        }
    }
}

#[cfg(test)]
mod tests;
