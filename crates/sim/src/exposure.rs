//! One frame's image: the precomputed background window, the stripe at every instant of the exposure
//! (motion blur, rolling shutter), the surface's reflectance along it, the glints, a secondary
//! reflection below it and dust specks; drawn with [`crate::render`]'s primitives.

use crate::Simulator;
use crate::config::SensorConfig;
use crate::noise::{self, MARGIN};
use crate::render::{self, Span, Target};
use crate::rng::{self, Rng};
use crate::truth::TrueProfile;

/// Stream identifiers for [`Rng::stream`].
const STREAM_FRAME: u64 = 0xF4A3E;
const STREAM_GLINT: u64 = 0x611A7;
/// Most instants one exposure is rendered at (motion blur and rolling shutter).
const MAX_EXPOSURE_STEPS: usize = 48;

/// A frame's secondary reflection: samples `s0..s0 + len` of the line, `offset` pixels below it,
/// tilting by `tilt` pixels a sample.
struct Reflection {
    s0: usize,
    len: usize,
    offset: f64,
    tilt: f64,
}

/// How one frame's stripe looks beyond the true profile: the reflectance's shift, the glints and
/// the reflection.
struct LineLook<'a> {
    rshift: usize,
    glints: &'a [(usize, usize)],
    reflection: Option<Reflection>,
}

/// A frame's draw of its background: which precomputed noise field, at which offset, where the
/// speckle pattern starts and how far the reflectance along the line is shifted.
struct Background {
    field: usize,
    ox: usize,
    oy: usize,
    speckle: (usize, usize),
    rshift: usize,
}

impl Background {
    fn draw(rng: &mut Rng, noise: &noise::NoiseFields, reflectance_len: usize) -> Background {
        let field = rng.below(noise.fields.len() as u64) as usize;
        let (ox, oy) = (
            rng.below(MARGIN as u64) as usize,
            rng.below(MARGIN as u64) as usize,
        );
        let speckle = (
            rng.below(noise::SPECKLE_W as u64) as usize,
            rng.below(noise::SPECKLE_H as u64) as usize,
        );
        let rshift = rng.below(reflectance_len as u64) as usize;
        Background {
            field,
            ox,
            oy,
            speckle,
            rshift,
        }
    }
}

/// The instants one window's exposure is rendered at: from the first row's exposure start to the last
/// row's end, in `count` equal steps (at most [`MAX_EXPOSURE_STEPS`]).
struct ExposureClock {
    exposure_s: f64,
    /// The frame's rows' exposure centres relative to the ROI's middle row: `(row - r_mid) * line_time`.
    r_mid: f64,
    line_time_s: f64,
    t_lo: f64,
    step: f64,
    count: usize,
}

impl ExposureClock {
    fn new(
        sensor: &SensorConfig,
        roi: flowtwin_core::frame::Roi,
        y0: i32,
        h: i32,
    ) -> ExposureClock {
        let (t_exp, lt) = (sensor.exposure_s, sensor.line_time_s);
        let r_mid = f64::from(roi.y) + 0.5 * f64::from(roi.height);
        let centre = |r: f64| (r - r_mid) * lt;
        let t_lo = centre(f64::from(y0)) - 0.5 * t_exp;
        let t_hi = centre(f64::from(y0 + h.max(1) - 1)) + 0.5 * t_exp;
        let extent = t_hi - t_lo;
        let wanted = if t_exp > 0.0 { t_exp / 4.0 } else { 4.0 * lt };
        let count = if extent > 0.0 && wanted > 0.0 {
            ((extent / wanted).ceil() as usize).clamp(1, MAX_EXPOSURE_STEPS)
        } else {
            1
        };
        let step = if extent > 0.0 {
            extent / count as f64
        } else {
            0.0
        };
        ExposureClock {
            exposure_s: t_exp,
            r_mid,
            line_time_s: lt,
            t_lo,
            step,
            count,
        }
    }

    /// The middle of step `j`, seconds from the frame's timestamp.
    fn instant(&self, j: usize) -> f64 {
        self.t_lo + (j as f64 + 0.5) * self.step
    }

    /// The share of row `r`'s exposure that step `j` stands for.
    fn weight(&self, j: usize, r: i32) -> f32 {
        if self.count == 1 {
            return 1.0;
        }
        let c = (f64::from(r) - self.r_mid) * self.line_time_s;
        let t = self.instant(j);
        if self.exposure_s > 0.0 {
            let lo = (t - 0.5 * self.step).max(c - 0.5 * self.exposure_s);
            let hi = (t + 0.5 * self.step).min(c + 0.5 * self.exposure_s);
            ((hi - lo).max(0.0) / self.exposure_s) as f32
        } else {
            // An instant per row: the step that holds its start.
            let i = (((c - self.t_lo) / self.step).floor().max(0.0) as usize).min(self.count - 1);
            if i == j { 1.0 } else { 0.0 }
        }
    }
}

impl Simulator {
    /// Renders frame `k` into the window `(x0, y0, w, h)` of the full frame (inside the ROI). The
    /// frame's random draws come in a fixed order from its own stream, so any window of a frame
    /// renders the same pixels.
    pub(crate) fn render_into(
        &self,
        k: usize,
        x0: u32,
        y0: u32,
        w: u32,
        h: u32,
        buf: &mut Vec<u8>,
    ) {
        let mut rng = Rng::stream(self.seed, STREAM_FRAME, k as u64);
        let background = Background::draw(&mut rng, &self.noise, self.reflectance.len());
        // Field coordinates are relative to the ROI's corner.
        let roi = self.calibration.roi;
        self.noise.copy_window(
            background.field,
            background.ox,
            background.oy,
            (x0 - roi.x) as usize,
            (y0 - roi.y) as usize,
            w as usize,
            h as usize,
            buf,
        );
        let reflection = self.draw_reflection(&mut rng);
        let glints = self.glints(k);
        let line = LineLook {
            rshift: background.rshift,
            glints: &glints,
            reflection,
        };
        let mut target = Target {
            x0: x0 as i32,
            y0: y0 as i32,
            w: w as i32,
            h: h as i32,
            buf: buf.as_mut_slice(),
        };
        if self.config.sensor.any() {
            self.paint_exposure(k, &line, background.speckle, &mut target);
        } else {
            self.paint_instant(k, &line, background.speckle, &mut target);
        }
        self.paint_dust(&mut rng, &mut target);
    }

    fn colour(&self) -> [f32; 3] {
        self.config.laser.colour.map(|c| c as f32)
    }

    /// The secondary reflection's draw (a fainter, wider copy of part of the line, below it), made
    /// once for every instant of the exposure.
    fn draw_reflection(&self, rng: &mut Rng) -> Option<Reflection> {
        let im = &self.config.image;
        let n = self.n_samples;
        (im.reflection_probability > 0.0 && rng.f64() < im.reflection_probability).then(|| {
            let len = ((0.2 + 0.5 * rng.f64()) * n as f64) as usize;
            let s0 = rng.below((n - len.min(n) + 1) as u64) as usize;
            let offset = im.reflection_offset_px * rng.range(0.8, 1.2);
            let tilt = rng.range(-0.02, 0.02);
            Reflection {
                s0,
                len,
                offset,
                tilt,
            }
        })
    }

    /// The stripe of an ideal sensor: the frame's true profile at one instant.
    fn paint_instant(
        &self,
        k: usize,
        line: &LineLook<'_>,
        speckle: (usize, usize),
        target: &mut Target<'_>,
    ) {
        let mut spans = Vec::with_capacity(self.n_samples + 64);
        self.line_spans(&self.truth_profile(k), line, &mut spans);
        spans.sort_by_key(|s| s.col);
        let mut scratch = Vec::with_capacity(64);
        render::paint_spans(
            &spans,
            &self.luts,
            self.colour(),
            &self.noise,
            speckle,
            target,
            &mut scratch,
        );
    }

    /// The stripe of a real sensor: instants across every window row's integration time (rolling
    /// shutter: each row's starts `line_time_s` after the one above), each the profile at the belt's
    /// place then, weighted by the share of each row's exposure it stands for; then blooming and
    /// shot noise.
    fn paint_exposure(
        &self,
        k: usize,
        line: &LineLook<'_>,
        speckle: (usize, usize),
        target: &mut Target<'_>,
    ) {
        let sensor = &self.config.sensor;
        let (x0, y0, w, h) = (target.x0, target.y0, target.w, target.h);
        let clock = ExposureClock::new(sensor, self.calibration.roi, y0, h);
        let mut acc = vec![0f32; w as usize * h as usize];
        let mut spans: Vec<Span> = Vec::with_capacity(self.n_samples + 64);
        let mut scratch = Vec::with_capacity(64);
        let speed_mm_s = self.speeds[k] * 1000.0;
        for j in 0..clock.count {
            let t = clock.instant(j);
            spans.clear();
            self.line_spans(
                &self.profile_at(k, self.z[k] + speed_mm_s * t),
                line,
                &mut spans,
            );
            spans.sort_by_key(|s| s.col);
            render::accumulate_spans(
                &spans,
                &self.luts,
                (x0, y0, w, h),
                &|r| clock.weight(j, r),
                &mut acc,
                &mut scratch,
            );
        }
        render::expose(
            &mut acc,
            self.colour(),
            &self.noise,
            speckle,
            sensor.blooming as f32,
            sensor.shot_noise as f32,
            rng::mix64(self.seed ^ rng::mix64(k as u64 ^ 0x5407)),
            target,
        );
    }

    /// Dust specks lit by the laser: a Poisson number of small bright blobs anywhere in the ROI.
    fn paint_dust(&self, rng: &mut Rng, target: &mut Target<'_>) {
        let im = &self.config.image;
        if im.dust_per_frame <= 0.0 {
            return;
        }
        let colour = self.colour();
        let count = rng.poisson(im.dust_per_frame, 10_000);
        let roi = self.calibration.roi;
        for _ in 0..count {
            let u = roi.x as f64 + rng.f64() * roi.width as f64;
            let v = roi.y as f64 + rng.f64() * roi.height as f64;
            let radius = rng.range(0.6, 2.2) as f32;
            let peak = rng.range(60.0, 320.0) as f32;
            render::paint_blob(u as f32, v as f32, radius, peak, colour, target);
        }
    }

    /// Frame `k`'s glints: `(first sample, samples)` pieces of the line `laser.glint_gain` times as
    /// bright (a Poisson number of them, `laser.glints_per_frame` on average).
    fn glints(&self, k: usize) -> Vec<(usize, usize)> {
        let laser = &self.config.laser;
        if laser.glints_per_frame <= 0.0 {
            return Vec::new();
        }
        let mut rng = Rng::stream(self.seed, STREAM_GLINT, k as u64);
        let count = rng.poisson(laser.glints_per_frame, 1000);
        (0..count)
            .map(|_| {
                let len = 2 + rng.below(7) as usize;
                (rng.below(self.n_samples as u64) as usize, len)
            })
            .collect()
    }

    /// The stripe's spans for one true profile: the visible runs of the line (with the surface's
    /// reflectance and the glints), and the reflection below it when the frame has one.
    fn line_spans(&self, profile: &TrueProfile, look: &LineLook<'_>, spans: &mut Vec<Span>) {
        let laser = &self.config.laser;
        let n = profile.len();
        let gain_of = |i: usize| -> f32 {
            let r = self.reflectance[(i + look.rshift) % self.reflectance.len()];
            (laser.peak * (1.0 + laser.reflectance_variation * f64::from(r))) as f32
        };
        let mut points: Vec<(f64, f64, f32)> = Vec::with_capacity(n);
        for i in 0..n {
            let p = self
                .camera
                .project_plane(profile.x_mm(i), profile.y_mm[i])
                .unwrap_or((f64::NAN, f64::NAN));
            points.push((p.0, p.1, gain_of(i)));
        }
        let glint = laser.glint_gain as f32;
        for &(s0, len) in look.glints {
            for p in points.iter_mut().skip(s0).take(len) {
                p.2 *= glint;
            }
        }
        let sigma = self.luts[0].sigma;
        let mut run: Vec<(f64, f64, f32)> = Vec::with_capacity(n);
        let mut start = None;
        for i in 0..=n {
            let vis = i < n && profile.visible[i];
            match (vis, start) {
                (true, None) => start = Some(i),
                (false, Some(s)) => {
                    run.clear();
                    run.extend(points[s..i].iter().filter(|p| p.0.is_finite()));
                    render::spans_from_polyline(&run, sigma, spans);
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(r) = &look.reflection {
            // A copy of the line's visible runs: where the line is hidden, so is its reflection (one
            // polyline across the gap would draw a straight bridge of light no surface reflects).
            let strength = self.config.image.reflection_strength as f32;
            run.clear();
            for (j, p) in points[r.s0..(r.s0 + r.len).min(n)].iter().enumerate() {
                if p.0.is_finite() && profile.visible[r.s0 + j] {
                    let dv = r.offset + r.tilt * j as f64;
                    run.push((p.0, p.1 + dv, p.2 * strength));
                } else if !run.is_empty() {
                    render::spans_from_polyline(&run, self.luts[1].sigma, spans);
                    run.clear();
                }
            }
            render::spans_from_polyline(&run, self.luts[1].sigma, spans);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where the line is hidden, its reflection is too: no light is drawn in the columns of a gap.
    #[test]
    fn a_reflection_does_not_bridge_a_hidden_stretch_of_the_line() {
        let sim = Simulator::from_preset("high-speed", 5).expect("preset");
        let mut profile = sim.truth_profile(0);
        let n = profile.len();
        let (a, b) = (n / 2 - 60, n / 2 + 60);
        for v in &mut profile.visible[a..b] {
            *v = false;
        }
        let look = LineLook {
            rshift: 0,
            glints: &[],
            reflection: Some(Reflection {
                s0: 0,
                len: n,
                offset: 26.0,
                tilt: 0.0,
            }),
        };
        let mut spans = Vec::new();
        sim.line_spans(&profile, &look, &mut spans);
        let mut line_only = Vec::new();
        let plain = LineLook {
            reflection: None,
            ..look
        };
        sim.line_spans(&profile, &plain, &mut line_only);
        // The reflection is drawn: about as many spans again as the line's.
        assert!(
            spans.len() > line_only.len() * 3 / 2,
            "{} spans",
            spans.len()
        );
        let column = |i: usize| {
            sim.project_plane(profile.x_mm(i), profile.y_mm[i])
                .expect("seen")
                .0
        };
        let (lo, hi) = (
            column(a - 1).ceil() as i32 + 1,
            column(b).floor() as i32 - 1,
        );
        assert!(hi - lo > 50, "a gap of {} columns", hi - lo);
        assert!(spans.iter().any(|s| s.col < lo) && spans.iter().any(|s| s.col > hi));
        let inside: Vec<i32> = spans
            .iter()
            .filter(|s| (lo..=hi).contains(&s.col))
            .map(|s| s.col)
            .collect();
        assert!(inside.is_empty(), "light in the gap's columns {inside:?}");
    }
}
