//! Precomputed noise: a few background fields (ambient light, sensor noise, salt-and-pepper) that
//! frames copy from at a per-frame offset, and a speckle field. Rendering a frame's background is
//! then a row-by-row `memcpy`, not a per-pixel random draw.

use super::config::{ImageConfig, LaserConfig};
use super::rng::Rng;

/// Extra rows and columns of each field: the range of the per-frame offsets.
pub const MARGIN: usize = 64;
/// Width of the speckle tile (a power of two).
pub const SPECKLE_W: usize = 512;
/// Height of the speckle tile (a power of two).
pub const SPECKLE_H: usize = 32;

/// Background fields covering the ROI plus [`MARGIN`], RGB interleaved.
#[derive(Clone)]
pub struct NoiseFields {
    pub width: usize,
    pub height: usize,
    /// Each `width * height * 3` bytes.
    pub fields: Vec<Vec<u8>>,
    /// Multiplicative speckle, mean ≈ 1: a `SPECKLE_W × SPECKLE_H` tile (small enough to stay in
    /// cache), wrapped around.
    pub speckle: Vec<f32>,
}

impl std::fmt::Debug for NoiseFields {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NoiseFields")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("fields", &self.fields.len())
            .finish_non_exhaustive()
    }
}

/// An approximately standard normal value from one 64-bit draw (sum of four 16-bit uniforms).
fn quick_normal(rng: &mut Rng) -> f64 {
    let r = rng.next_u64();
    let s = (r & 0xFFFF) + ((r >> 16) & 0xFFFF) + ((r >> 32) & 0xFFFF) + (r >> 48);
    // Sum of 4 U(0,1): mean 2, variance 1/3.
    (s as f64 / 65536.0 - 2.0) * 3f64.sqrt()
}

/// Gives the white noise tile `n` (`SPECKLE_W × SPECKLE_H`, wrapping) a grain of `grain` pixels:
/// three passes of a box filter of that radius each way (close to a Gaussian), then unit variance
/// again, so the speckle contrast stays what the scene says.
fn correlate(n: &mut [f64], grain: f64) {
    let r = grain.round().max(1.0) as usize;
    let mut tmp = vec![0.0; n.len()];
    let norm = 1.0 / (2 * r + 1) as f64;
    for _ in 0..3 {
        for y in 0..SPECKLE_H {
            for x in 0..SPECKLE_W {
                let mut acc = 0.0;
                for d in 0..=2 * r {
                    let xx = (x + SPECKLE_W + d - r) & (SPECKLE_W - 1);
                    acc += n[y * SPECKLE_W + xx];
                }
                tmp[y * SPECKLE_W + x] = acc * norm;
            }
        }
        for y in 0..SPECKLE_H {
            for x in 0..SPECKLE_W {
                let mut acc = 0.0;
                for d in 0..=2 * r {
                    let yy = (y + SPECKLE_H + d - r) & (SPECKLE_H - 1);
                    acc += tmp[yy * SPECKLE_W + x];
                }
                n[y * SPECKLE_W + x] = acc * norm;
            }
        }
    }
    let mean = n.iter().sum::<f64>() / n.len() as f64;
    let sd = (n.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n.len() as f64).sqrt();
    if sd > 0.0 {
        for v in n.iter_mut() {
            *v = (*v - mean) / sd;
        }
    }
}

impl NoiseFields {
    /// Fields for a `frame_w × frame_h` window (the ROI).
    pub fn new(
        frame_w: u32,
        frame_h: u32,
        image: &ImageConfig,
        laser: &LaserConfig,
        seed: u64,
    ) -> NoiseFields {
        let width = frame_w as usize + MARGIN;
        let height = frame_h as usize + MARGIN;
        let (cx, cy) = (0.5 * width as f64, 0.5 * height as f64);
        let rmax2 = cx * cx + cy * cy;
        let noisy = image.noise_sigma > 0.0 || image.salt_pepper > 0.0;
        let count = if noisy { image.noise_fields } else { 1 };
        // The ambient light per row/column is separable enough to precompute per pixel once.
        let mut ambient = vec![0f32; width * height];
        // The sunlit patch lies somewhere in the ROI's middle half, the same for every frame.
        let sun = (image.sunlight > 0.0).then(|| {
            let mut r = Rng::stream(seed, 0x50_1A2, 0);
            let sx = width as f64 * r.range(0.25, 0.75);
            let sy = height as f64 * r.range(0.25, 0.75);
            (
                sx,
                sy,
                0.5 / (image.sunlight_radius_px * image.sunlight_radius_px),
            )
        });
        for y in 0..height {
            let dy = y as f64 - cy;
            for x in 0..width {
                let dx = x as f64 - cx;
                let rho2 = (dx * dx + dy * dy) / rmax2;
                let mut a = image.ambient * (1.0 - image.ambient_gradient * rho2);
                if let Some((sx, sy, k)) = sun {
                    let d2 = (x as f64 - sx).powi(2) + (y as f64 - sy).powi(2);
                    a += image.sunlight * (-d2 * k).exp();
                }
                ambient[y * width + x] = a as f32;
            }
        }
        let fields = (0..count)
            .map(|f| {
                let mut rng = Rng::stream(seed, 0xF1E1D, f as u64);
                let mut buf = vec![0u8; width * height * 3];
                for (p, px) in buf.chunks_exact_mut(3).enumerate() {
                    let base = f64::from(ambient[p]);
                    if image.salt_pepper > 0.0 {
                        let u = rng.f64();
                        if u < image.salt_pepper {
                            let v = if u < 0.5 * image.salt_pepper { 0 } else { 255 };
                            px.copy_from_slice(&[v, v, v]);
                            continue;
                        }
                    }
                    for ch in px.iter_mut() {
                        let n = if image.noise_sigma > 0.0 {
                            image.noise_sigma * quick_normal(&mut rng)
                        } else {
                            0.0
                        };
                        *ch = (base + n).round().clamp(0.0, 255.0) as u8;
                    }
                }
                buf
            })
            .collect();
        let mut rng = Rng::stream(seed, 0x5BEC, 0);
        let speckle = if laser.speckle > 0.0 {
            let mut n: Vec<f64> = (0..SPECKLE_W * SPECKLE_H)
                .map(|_| quick_normal(&mut rng))
                .collect();
            if laser.speckle_grain_px > 0.0 {
                correlate(&mut n, laser.speckle_grain_px);
            }
            n.iter()
                .map(|&z| (1.0 + laser.speckle * z).clamp(0.1, 3.0) as f32)
                .collect()
        } else {
            Vec::new()
        };
        NoiseFields {
            width,
            height,
            fields,
            speckle,
        }
    }

    /// Copies the window at `(x0 + ox, y0 + oy)` of field `f` into `out` (`w * h * 3` bytes).
    #[allow(clippy::too_many_arguments)]
    pub fn copy_window(
        &self,
        f: usize,
        ox: usize,
        oy: usize,
        x0: usize,
        y0: usize,
        w: usize,
        h: usize,
        out: &mut Vec<u8>,
    ) {
        out.clear();
        out.reserve(w * h * 3);
        let field = &self.fields[f % self.fields.len()];
        for r in 0..h {
            let start = ((y0 + oy + r) * self.width + x0 + ox) * 3;
            out.extend_from_slice(&field[start..start + w * 3]);
        }
    }

    /// The speckle factor at full-frame pixel `(c, r)` shifted by `(ox, oy)`; 1 without speckle.
    #[inline]
    pub fn speckle_at(&self, c: usize, r: usize, ox: usize, oy: usize) -> f32 {
        if self.speckle.is_empty() {
            1.0
        } else {
            self.speckle[((r + oy) & (SPECKLE_H - 1)) * SPECKLE_W + ((c + ox) & (SPECKLE_W - 1))]
        }
    }
}
