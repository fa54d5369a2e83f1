//! Drawing the laser stripe: the visible profile as a polyline in pixels, cut into per-column
//! vertical spans, each painted with a Gaussian cross-profile only in a narrow band around the line.

use super::noise::NoiseFields;

/// One piece of the line inside one pixel column: rows `v_lo..=v_hi` (sub-pixel) at full strength,
/// Gaussian fall-off outside, times `gain`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    pub col: i32,
    pub v_lo: f32,
    pub v_hi: f32,
    pub gain: f32,
    /// Cross-profile σ in pixels.
    pub sigma: f32,
}

/// Cuts the polyline `(u_i, v_i)` (pixels, consecutive points joined) into per-column spans.
/// `gain[i]` is the intensity at point i (the segment uses the mean of its ends).
pub fn spans_from_polyline(points: &[(f64, f64, f32)], sigma: f32, out: &mut Vec<Span>) {
    for seg in points.windows(2) {
        let (u0, v0, g0) = seg[0];
        let (u1, v1, g1) = seg[1];
        let gain = 0.5 * (g0 + g1);
        let (ua, va, ub, vb) = if u0 <= u1 {
            (u0, v0, u1, v1)
        } else {
            (u1, v1, u0, v0)
        };
        let du = ub - ua;
        let sane = du.is_finite() && du < 256.0 && va.is_finite() && vb.is_finite();
        if !sane {
            continue; // a jump across the image (near the horizon): not one piece of the line
        }
        if du < 1e-9 {
            out.push(Span {
                col: ua.round() as i32,
                v_lo: va.min(vb) as f32,
                v_hi: va.max(vb) as f32,
                gain,
                sigma,
            });
            continue;
        }
        let c_first = (ua + 0.5).floor() as i64; // column whose slab [c-0.5, c+0.5) holds ua
        let c_last = (ub + 0.5).floor() as i64;
        for c in c_first..=c_last {
            let lo = (c as f64 - 0.5).max(ua);
            let hi = (c as f64 + 0.5).min(ub);
            if hi < lo {
                continue;
            }
            let va_c = va + (vb - va) * (lo - ua) / du;
            let vb_c = va + (vb - va) * (hi - ua) / du;
            let (v_lo, v_hi) = (va_c.min(vb_c) as f32, va_c.max(vb_c) as f32);
            // Consecutive pieces of the line in one column that touch merge into one span.
            if let Some(last) = out.last_mut()
                && last.col == c as i32
                && last.sigma == sigma
                && v_lo <= last.v_hi + 0.01
                && v_hi >= last.v_lo - 0.01
            {
                last.v_lo = last.v_lo.min(v_lo);
                last.v_hi = last.v_hi.max(v_hi);
                last.gain = 0.5 * (last.gain + gain);
                continue;
            }
            out.push(Span {
                col: c as i32,
                v_lo,
                v_hi,
                gain,
                sigma,
            });
        }
    }
}

/// The stripe's cross-profile as a look-up table: `exp(-½ (|d|/σ)^p)` for the distance `d` from the
/// line in steps of 1/LUT_STEPS pixel, with its own σ on each side (`σ (1 − skew)` above the line,
/// `σ (1 + skew)` below), out to where it falls below e^-8. `p = 2`, `skew = 0` is the Gaussian.
#[derive(Debug, Clone)]
pub struct StripeLut {
    /// The nominal σ, pixels (what a span names its profile by).
    pub sigma: f32,
    above: Vec<f32>,
    below: Vec<f32>,
    reach: f32,
}

const LUT_STEPS: f32 = 32.0;

impl StripeLut {
    /// The Gaussian of standard deviation `sigma`.
    #[cfg(test)]
    pub fn new(sigma: f32) -> StripeLut {
        StripeLut::shaped(sigma, 2.0, 0.0)
    }

    /// The profile of exponent `exponent` (> 0; above 2 flat-topped, below 2 peaked with long
    /// tails) and asymmetry `skew` (in (−1, 1)).
    pub fn shaped(sigma: f32, exponent: f32, skew: f32) -> StripeLut {
        let side = |s: f32| {
            let reach = s * 16f32.powf(1.0 / exponent);
            let n = (reach * LUT_STEPS).ceil() as usize + 2;
            let values = (0..n)
                .map(|i| (-0.5 * (i as f32 / LUT_STEPS / s).powf(exponent)).exp())
                .collect();
            (values, reach)
        };
        let (above, ra) = side(sigma * (1.0 - skew));
        let (below, rb) = side(sigma * (1.0 + skew));
        StripeLut {
            sigma,
            above,
            below,
            reach: ra.max(rb),
        }
    }

    /// Reach of the profile in pixels (beyond it the value is < e^-8).
    pub fn reach(&self) -> f32 {
        self.reach
    }

    /// The profile at distance `d` (≥ 0) from the line, above it or below it (larger rows).
    #[inline]
    pub fn at(&self, d: f32, below: bool) -> f32 {
        let values = if below { &self.below } else { &self.above };
        // Linear interpolation keeps the profile smooth.
        let f = d.abs() * LUT_STEPS;
        let i = f as usize;
        if i + 1 >= values.len() {
            return 0.0;
        }
        let t = f - i as f32;
        values[i] + (values[i + 1] - values[i]) * t
    }
}

/// Where a frame's pixels go: a `w × h` RGB window of the full frame at `(x0, y0)`.
pub struct Target<'a> {
    pub x0: i32,
    pub y0: i32,
    pub w: i32,
    pub h: i32,
    pub buf: &'a mut [u8],
}

/// Walks the spans (sorted by column) column by column: for every column inside the window
/// `(x0, y0, w, h)`, the light of its spans (per row, the max over them) from row `r0` on, given to
/// `f(column, column in the window, r0, light)`.
fn for_each_column(
    spans: &[Span],
    luts: &[StripeLut],
    window: (i32, i32, i32, i32),
    scratch: &mut Vec<f32>,
    mut f: impl FnMut(i32, i32, i32, &[f32]),
) {
    let (x0, y0, w, h) = window;
    let mut i = 0;
    while i < spans.len() {
        let col = spans[i].col;
        let mut j = i;
        while j < spans.len() && spans[j].col == col {
            j += 1;
        }
        let group = &spans[i..j];
        i = j;
        let lc = col - x0;
        if lc < 0 || lc >= w {
            continue;
        }
        let lut_of = |s: &Span| luts.iter().find(|l| l.sigma == s.sigma).unwrap_or(&luts[0]);
        let reach = group
            .iter()
            .map(|s| lut_of(s).reach())
            .fold(0.0f32, f32::max);
        let lo = group.iter().map(|s| s.v_lo).fold(f32::INFINITY, f32::min) - reach;
        let hi = group
            .iter()
            .map(|s| s.v_hi)
            .fold(f32::NEG_INFINITY, f32::max)
            + reach;
        let r0 = (lo.ceil() as i32).max(y0);
        let r1 = (hi.floor() as i32).min(y0 + h - 1);
        if r1 < r0 {
            continue;
        }
        scratch.clear();
        scratch.resize((r1 - r0 + 1) as usize, 0.0);
        for s in group {
            let lut = lut_of(s);
            let a = ((s.v_lo - lut.reach()).ceil() as i32).max(r0);
            let b = ((s.v_hi + lut.reach()).floor() as i32).min(r1);
            for r in a..=b {
                let v = r as f32;
                let d = if v < s.v_lo {
                    s.v_lo - v
                } else if v > s.v_hi {
                    v - s.v_hi
                } else {
                    0.0
                };
                let val = s.gain * lut.at(d, v > s.v_hi);
                let slot = &mut scratch[(r - r0) as usize];
                if val > *slot {
                    *slot = val;
                }
            }
        }
        f(col, lc, r0, scratch);
    }
}

/// Paints the spans (sorted by column) onto the target: per pixel the max over the spans of the
/// column, times speckle, times the colour, added to the background and saturated at 255.
#[allow(clippy::too_many_arguments)]
pub fn paint_spans(
    spans: &[Span],
    luts: &[StripeLut],
    colour: [f32; 3],
    noise: &NoiseFields,
    speckle_offset: (usize, usize),
    target: &mut Target<'_>,
    scratch: &mut Vec<f32>,
) {
    let stride = target.w as usize * 3;
    let window = (target.x0, target.y0, target.w, target.h);
    for_each_column(spans, luts, window, scratch, |col, lc, r0, light| {
        for (k, &val) in light.iter().enumerate() {
            if val <= 0.0 {
                continue;
            }
            let r = r0 + k as i32;
            let sp = noise.speckle_at(col as usize, r as usize, speckle_offset.0, speckle_offset.1);
            let val = val * sp;
            let p = (r - target.y0) as usize * stride + lc as usize * 3;
            let px = &mut target.buf[p..p + 3];
            for ch in 0..3 {
                let out = f32::from(px[ch]) + val * colour[ch];
                px[ch] = if out >= 255.0 { 255 } else { (out + 0.5) as u8 };
            }
        }
    });
}

/// The light of one instant of the exposure: like [`paint_spans`] per column (the max over the
/// column's spans), but added to `acc` (the window's `w × h` intensities, before speckle and colour)
/// times `weight(row)`, the share of that row's exposure this instant stands for.
pub fn accumulate_spans(
    spans: &[Span],
    luts: &[StripeLut],
    window: (i32, i32, i32, i32),
    weight: &dyn Fn(i32) -> f32,
    acc: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let (_, y0, w, _) = window;
    for_each_column(spans, luts, window, scratch, |_, lc, r0, light| {
        for (k, &val) in light.iter().enumerate() {
            if val > 0.0 {
                let r = r0 + k as i32;
                acc[(r - y0) as usize * w as usize + lc as usize] += val * weight(r);
            }
        }
    });
}

/// What the sensor makes of the light it integrated ([`accumulate_spans`]): speckle, then the charge
/// above a full well spilling along the column ([`blooming`](crate::config::SensorConfig)),
/// then shot noise of the charge (`sqrt(shot_noise × signal)` gray levels), coloured and added to the
/// background (saturating at 255). `noise_key` seeds the per-pixel shot noise of this frame.
#[allow(clippy::too_many_arguments)]
pub fn expose(
    acc: &mut [f32],
    colour: [f32; 3],
    noise: &NoiseFields,
    speckle_offset: (usize, usize),
    blooming: f32,
    shot_noise: f32,
    noise_key: u64,
    target: &mut Target<'_>,
) {
    let (w, h) = (target.w as usize, target.h as usize);
    let cmax = colour.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    for r in 0..h {
        for c in 0..w {
            let v = &mut acc[r * w + c];
            if *v > 0.0 {
                *v *= noise.speckle_at(
                    c + target.x0 as usize,
                    r + target.y0 as usize,
                    speckle_offset.0,
                    speckle_offset.1,
                );
            }
        }
    }
    if blooming > 0.0 {
        // The brightest channel saturates at 255: charge beyond it spills up and down the column,
        // half of `blooming` of a row's excess into each neighbour, on until a row has room.
        let full = 255.0 / cmax;
        let half = 0.5 * blooming;
        for c in 0..w {
            let mut carry = 0f32;
            for r in 0..h {
                let a = &mut acc[r * w + c];
                *a += carry;
                carry = half * (*a - full).max(0.0);
            }
            let mut carry = 0f32;
            for r in (0..h).rev() {
                let a = &mut acc[r * w + c];
                *a += carry;
                carry = half * (*a - full).max(0.0);
            }
        }
    }
    let stride = w * 3;
    for r in 0..h {
        for c in 0..w {
            let mut val = acc[r * w + c];
            if val <= 0.0 {
                continue;
            }
            if shot_noise > 0.0 {
                let z =
                    quick_normal_of(super::rng::mix64(noise_key ^ ((r as u64) << 32 | c as u64)));
                // In units of the brightest channel's gray levels.
                let sd = (shot_noise * val * cmax).sqrt() / cmax;
                val = (val + sd * z).max(0.0);
            }
            let px = &mut target.buf[r * stride + c * 3..r * stride + c * 3 + 3];
            for ch in 0..3 {
                let out = f32::from(px[ch]) + val * colour[ch];
                px[ch] = if out >= 255.0 { 255 } else { (out + 0.5) as u8 };
            }
        }
    }
}

/// An approximately standard normal value from one 64-bit hash (sum of four 16-bit uniforms).
fn quick_normal_of(r: u64) -> f32 {
    let s = (r & 0xFFFF) + ((r >> 16) & 0xFFFF) + ((r >> 32) & 0xFFFF) + (r >> 48);
    ((s as f64 / 65536.0 - 2.0) * 3f64.sqrt()) as f32
}

/// Adds a small round Gaussian blob (a lit dust mote) at `(u, v)`.
pub fn paint_blob(
    u: f32,
    v: f32,
    radius: f32,
    peak: f32,
    colour: [f32; 3],
    target: &mut Target<'_>,
) {
    let reach = 3.0 * radius;
    let c0 = ((u - reach).ceil() as i32).max(target.x0);
    let c1 = ((u + reach).floor() as i32).min(target.x0 + target.w - 1);
    let r0 = ((v - reach).ceil() as i32).max(target.y0);
    let r1 = ((v + reach).floor() as i32).min(target.y0 + target.h - 1);
    let stride = target.w as usize * 3;
    for r in r0..=r1 {
        for c in c0..=c1 {
            let d2 = (c as f32 - u).powi(2) + (r as f32 - v).powi(2);
            let val = peak * (-d2 / (2.0 * radius * radius)).exp();
            let p = (r - target.y0) as usize * stride + (c - target.x0) as usize * 3;
            let px = &mut target.buf[p..p + 3];
            for ch in 0..3 {
                let out = f32::from(px[ch]) + val * colour[ch];
                px[ch] = out.min(255.0).round() as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sloped_segment_gives_one_span_per_column_covering_it() {
        let mut spans = Vec::new();
        spans_from_polyline(&[(10.0, 100.0, 1.0), (13.0, 103.0, 1.0)], 1.5, &mut spans);
        let cols: Vec<i32> = spans.iter().map(|s| s.col).collect();
        assert_eq!(cols, vec![10, 11, 12, 13]);
        // Column 11 covers u in [10.5, 11.5] → v in [100.5, 101.5].
        assert!((spans[1].v_lo - 100.5).abs() < 1e-5 && (spans[1].v_hi - 101.5).abs() < 1e-5);
    }

    #[test]
    fn the_gaussian_lut_matches_the_function() {
        let lut = StripeLut::new(1.6);
        for d in [0.0f32, 0.7, 1.6, 3.3] {
            let exact = (-(d * d) / (2.0 * 1.6 * 1.6)).exp();
            assert!((lut.at(d, false) - exact).abs() < 1e-3, "{d}");
            assert!((lut.at(d, true) - exact).abs() < 1e-3, "{d}");
        }
        assert_eq!(lut.at(100.0, true), 0.0);
        assert!((lut.reach() - 6.4).abs() < 1e-4);
    }

    #[test]
    fn a_shaped_lut_has_its_exponent_and_its_two_sides() {
        // Exponent 4, skew 0.25: σ 1.5 above, 2.5 below; at d = σ_side the value is e^-½ on each
        // side, at d = 2 (above) e^{-½ (2/1.5)^4}.
        let lut = StripeLut::shaped(2.0, 4.0, 0.25);
        let half = (-0.5f32).exp();
        assert!((lut.at(1.5, false) - half).abs() < 1e-3);
        assert!((lut.at(2.5, true) - half).abs() < 1e-3);
        assert!((lut.at(2.0, false) - (-0.5 * (2.0f32 / 1.5).powi(4)).exp()).abs() < 1e-3);
        // Flat-topped: e^{-½ 0.6⁴} = 0.937 at 0.6 σ, where a Gaussian is at e^{-½ 0.6²} = 0.835.
        assert!((lut.at(0.9, false) - 0.937).abs() < 2e-3);
        // Reach: 2.5 · 16^(1/4) = 5 px below, beyond which nothing is drawn.
        assert!((lut.reach() - 5.0).abs() < 1e-3);
        assert_eq!(lut.at(5.1, true), 0.0);
    }
}
