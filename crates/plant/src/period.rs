//! A conveyor's frames summed up over one publish period: what a belt scale or volume scanner reports
//! (volume and mass flow, cross-section, load position, peak height, belt speed) and what the alarms
//! are judged on (how many frames had no line, were over-exposed, how much of the belt the line covered).

use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_io::export::FrameStatus;
use flowtwin_pipeline::FrameOutput;

/// Half-width (mm) of the neighbourhood a lump's height is measured against.
const LUMP_WINDOW_MM: f64 = 250.0;

/// Sums over the frames of the open period.
#[derive(Debug, Clone, Default)]
pub struct PeriodAccumulator {
    frames: usize,
    measured: usize,
    no_line: usize,
    saturated: usize,
    skipped: usize,
    stopped: usize,
    volume_m3: f64,
    area_sum: f64,
    offset_weighted: f64,
    peak_mm: f64,
    speed_sum: f64,
    coverage_sum: f64,
    coverage_n: usize,
    lump_mm: f64,
    /// The cumulative volume of the pipeline's previous frame (its run's own count).
    last_cumulative: Option<f64>,
    /// Volume not yet added to the totals ([`PeriodAccumulator::bank`]).
    unbanked_m3: f64,
}

/// One period's figures (the frames that reached the conveyor in it).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PeriodStats {
    pub frames: usize,
    /// Frames with a measured cross-section.
    pub measured: usize,
    pub no_line: usize,
    pub saturated: usize,
    pub skipped: usize,
    pub stopped: usize,
    /// Material that passed the scanner (m³).
    pub volume_m3: f64,
    /// Mean cross-section above the empty belt (mm²) over the measured frames.
    pub area_mm2: f64,
    /// Area-weighted mean offset of the load from the belt's centre line (mm; + towards +x).
    pub load_offset_mm: f64,
    /// Highest point above the empty belt (mm).
    pub peak_height_mm: f64,
    pub belt_speed_m_s: f64,
    /// Mean share of the belt's width the laser line covered (0–1), over frames with a line.
    pub line_coverage: Option<f64>,
    /// The highest lump over the material around it (mm).
    pub lump_height_mm: f64,
}

impl PeriodAccumulator {
    /// A new pipeline run starts (a reconnect, a replay from its start): its cumulative volume
    /// starts again from 0.
    pub fn restart(&mut self) {
        self.last_cumulative = None;
    }

    /// Adds a frame; `belt`: the empty belt, for the line's coverage and lumps.
    pub fn add(&mut self, out: &FrameOutput, belt: Option<&BeltProfile>) {
        self.frames += 1;
        let cum = out.metrics.cumulative_volume_m3;
        if !out.metrics.status.is_skipped() {
            let dv = match self.last_cumulative {
                Some(prev) if cum >= prev => cum - prev,
                Some(_) => 0.0,
                None => cum,
            };
            self.volume_m3 += dv;
            self.unbanked_m3 += dv;
            self.last_cumulative = Some(cum);
        }
        self.speed_sum += out.belt_speed_m_s;
        match out.metrics.status {
            FrameStatus::NoLine => self.no_line += 1,
            FrameStatus::Saturated => self.saturated += 1,
            FrameStatus::Skipped(_) => self.skipped += 1,
            FrameStatus::Stopped => self.stopped += 1,
            _ => {}
        }
        if let Some(cs) = &out.cross_section {
            self.measured += 1;
            self.area_sum += cs.area_mm2;
            self.offset_weighted += cs.area_mm2 * cs.centre_offset_mm;
            self.peak_mm = self.peak_mm.max(cs.peak_height_mm);
        }
        if let Some(belt) = belt
            && let (Some(first), Some(last)) = (belt.points().first(), belt.points().last())
            && !out.dense_profile.is_empty()
        {
            let width = (last.x - first.x).max(1.0);
            self.coverage_sum += (line_width_mm(out, first.x, last.x) / width).min(1.0);
            self.coverage_n += 1;
            self.lump_mm = self.lump_mm.max(lump_height_mm(out, belt));
        }
    }

    /// The volume that passed since the last call, for the totals (which are kept up to date within a
    /// long period).
    pub fn bank(&mut self) -> f64 {
        std::mem::take(&mut self.unbanked_m3)
    }

    /// The period's figures; the sums start again (the volume count goes on).
    pub fn take(&mut self) -> PeriodStats {
        let n = self.frames.max(1) as f64;
        let stats = PeriodStats {
            frames: self.frames,
            measured: self.measured,
            no_line: self.no_line,
            saturated: self.saturated,
            skipped: self.skipped,
            stopped: self.stopped,
            volume_m3: self.volume_m3,
            area_mm2: self.area_sum / self.measured.max(1) as f64,
            load_offset_mm: if self.area_sum > 0.0 {
                self.offset_weighted / self.area_sum
            } else {
                0.0
            },
            peak_height_mm: self.peak_mm,
            belt_speed_m_s: self.speed_sum / n,
            line_coverage: (self.coverage_n > 0)
                .then(|| self.coverage_sum / self.coverage_n as f64),
            lump_height_mm: self.lump_mm,
        };
        *self = PeriodAccumulator {
            last_cumulative: self.last_cumulative,
            unbanked_m3: self.unbanked_m3,
            ..PeriodAccumulator::default()
        };
        stats
    }
}

/// The width (mm) of the belt's span `[x0, x1]` the line covers: its points, gaps wider than 20 mm
/// left out.
fn line_width_mm(out: &FrameOutput, x0: f64, x1: f64) -> f64 {
    let mut covered = 0.0;
    for w in out.dense_profile.windows(2) {
        let (a, b) = (w[0].x.clamp(x0, x1), w[1].x.clamp(x0, x1));
        let dx = b - a;
        if dx > 0.0 && dx <= 20.0 {
            covered += dx;
        }
    }
    covered
}

/// How far (mm) the profile's highest point stands above the mean height of the material within
/// ±[`LUMP_WINDOW_MM`] of it: a single lump, not a high but even load.
fn lump_height_mm(out: &FrameOutput, belt: &BeltProfile) -> f64 {
    let p = &out.dense_profile;
    let h: Vec<f64> = p.iter().map(|q| (q.y - belt.y_at(q.x)).max(0.0)).collect();
    // Prefix sums for the window means.
    let mut sum = Vec::with_capacity(h.len() + 1);
    sum.push(0.0);
    for v in &h {
        sum.push(sum[sum.len() - 1] + v);
    }
    let (mut lo, mut hi) = (0usize, 0usize);
    let mut best: f64 = 0.0;
    for i in 0..p.len() {
        while p[lo].x < p[i].x - LUMP_WINDOW_MM {
            lo += 1;
        }
        while hi < p.len() && p[hi].x <= p[i].x + LUMP_WINDOW_MM {
            hi += 1;
        }
        let mean = (sum[hi] - sum[lo]) / (hi - lo).max(1) as f64;
        best = best.max(h[i] - mean);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowtwin_core::geometry::cloud::PlanePoint;
    use flowtwin_core::geometry::measure::CrossSection;

    fn frame(cum: f64, area: f64, offset: f64, peak: f64, status: FrameStatus) -> FrameOutput {
        let mut out = FrameOutput::default();
        out.metrics.cumulative_volume_m3 = cum;
        out.metrics.status = status.clone();
        out.belt_speed_m_s = 2.0;
        if status == FrameStatus::Ok {
            out.cross_section = Some(CrossSection {
                area_mm2: area,
                centre_offset_mm: offset,
                peak_height_mm: peak,
                ..CrossSection::default()
            });
        }
        out
    }

    #[test]
    fn a_period_sums_volume_and_weighs_the_offset_by_area() {
        let mut acc = PeriodAccumulator::default();
        acc.add(&frame(0.0, 100.0, 10.0, 50.0, FrameStatus::Ok), None);
        acc.add(&frame(0.5, 300.0, -10.0, 80.0, FrameStatus::Ok), None);
        acc.add(&frame(0.5, 0.0, 0.0, 0.0, FrameStatus::NoLine), None);
        let s = acc.take();
        assert_eq!((s.frames, s.measured, s.no_line), (3, 2, 1));
        assert!((s.volume_m3 - 0.5).abs() < 1e-12);
        assert!((s.area_mm2 - 200.0).abs() < 1e-9);
        // (100·10 + 300·(−10)) / 400 = −5
        assert!((s.load_offset_mm + 5.0).abs() < 1e-9);
        assert_eq!(s.peak_height_mm, 80.0);
        assert!((acc.bank() - 0.5).abs() < 1e-12);
        assert_eq!(acc.bank(), 0.0);
        assert!((s.belt_speed_m_s - 2.0).abs() < 1e-12);
        // The count goes on in the next period; a restarted pipeline counts from its own 0.
        acc.add(&frame(0.75, 100.0, 0.0, 10.0, FrameStatus::Ok), None);
        assert!((acc.take().volume_m3 - 0.25).abs() < 1e-12);
        acc.restart();
        acc.add(&frame(0.1, 100.0, 0.0, 10.0, FrameStatus::Ok), None);
        assert!((acc.take().volume_m3 - 0.1).abs() < 1e-12);
        assert_eq!(acc.take().frames, 0);
    }

    #[test]
    fn a_lump_stands_out_of_an_even_load_and_gaps_lower_the_coverage() {
        let belt = BeltProfile::flat(0.0, -500.0, 500.0).expect("belt");
        // An even 100 mm load with a 60 mm lump 20 mm wide at x = 0; the line missing −500…−300.
        let out = FrameOutput {
            dense_profile: (-150..=250)
                .map(|i| {
                    let x = i as f64 * 2.0;
                    let lump = if x.abs() <= 10.0 { 60.0 } else { 0.0 };
                    PlanePoint::new(x, 100.0 + lump)
                })
                .collect(),
            ..FrameOutput::default()
        };
        let lump = lump_height_mm(&out, &belt);
        // The window ±250 mm holds 11 lump points (x = −10 … 10 every 2 mm) of 251: its mean is
        // 100 + 60·11/251.
        let expected = 60.0 - 60.0 * 11.0 / 251.0;
        assert!((lump - expected).abs() < 0.5, "{lump} vs {expected}");
        let mut acc = PeriodAccumulator::default();
        acc.add(&out, Some(&belt));
        let s = acc.take();
        assert!((s.line_coverage.expect("line") - 0.8).abs() < 0.01);
    }
}
