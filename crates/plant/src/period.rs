//! A conveyor's frames summed up over one publish period: what a belt scale or volume scanner reports
//! (volume and mass flow, cross-section, load position, peak height, belt speed) and what the alarms
//! are judged on (how many frames had no line, were over-exposed, how much of the belt the line covered).
//!
//! Two stages: on the pipeline's thread each frame is reduced to its [`FrameFigures`] ([`FrameReducer`]),
//! which the conveyor's task sums into the open period ([`PeriodAccumulator`]) until the clock takes
//! its [`PeriodStats`].

use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_io::export::FrameStatus;
use flowtwin_pipeline::FrameOutput;

/// Half-width (mm) of the neighbourhood a lump's height is measured against.
const LUMP_WINDOW_MM: f64 = 250.0;
/// Gaps in the line wider than this (mm) do not count as covered.
const COVERAGE_GAP_MM: f64 = 20.0;

/// What a frame's status counts towards.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum FrameKind {
    #[default]
    Measured,
    NoLine,
    Saturated,
    Skipped,
    Stopped,
    /// Its time or speed was refused.
    Rejected,
}

impl From<&FrameStatus> for FrameKind {
    fn from(s: &FrameStatus) -> FrameKind {
        match s {
            FrameStatus::Ok => FrameKind::Measured,
            FrameStatus::NoLine => FrameKind::NoLine,
            FrameStatus::Saturated => FrameKind::Saturated,
            FrameStatus::Skipped(_) => FrameKind::Skipped,
            FrameStatus::Stopped => FrameKind::Stopped,
            FrameStatus::Rejected(_) => FrameKind::Rejected,
        }
    }
}

/// A frame's cross-section above the empty belt.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Section {
    pub area_mm2: f64,
    pub centre_offset_mm: f64,
    pub peak_height_mm: f64,
}

/// One frame, reduced to what its period sums.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameFigures {
    pub kind: FrameKind,
    /// Material that passed the scanner since the run's previous frame (m³).
    pub volume_m3: f64,
    pub belt_speed_m_s: f64,
    pub section: Option<Section>,
    /// The share of the belt's width the line covers (0–1), with a belt profile and a line.
    pub line_coverage: Option<f64>,
    /// The highest lump over the material around it (mm), with a belt profile and a line.
    pub lump_height_mm: Option<f64>,
}

/// Reduces one pipeline run's frames to their figures. A run counts its volume from its own start: a
/// new run (a reconnect, a replay from its beginning) takes a new reducer.
#[derive(Debug, Clone, Default)]
pub struct FrameReducer {
    belt: Option<BeltProfile>,
    /// The cumulative volume of the run's previous frame.
    last_cumulative: Option<f64>,
}

impl FrameReducer {
    /// `belt`: the empty belt, for the line's coverage and lumps.
    pub fn new(belt: Option<BeltProfile>) -> FrameReducer {
        FrameReducer {
            belt,
            last_cumulative: None,
        }
    }

    pub fn reduce(&mut self, out: &FrameOutput) -> FrameFigures {
        let cum = out.metrics.cumulative_volume_m3;
        let mut volume_m3 = 0.0;
        if !out.metrics.status.is_skipped() {
            volume_m3 = match self.last_cumulative {
                Some(prev) if cum >= prev => cum - prev,
                Some(_) => 0.0,
                None => cum,
            };
            self.last_cumulative = Some(cum);
        }
        let mut figures = FrameFigures {
            kind: FrameKind::from(&out.metrics.status),
            volume_m3,
            belt_speed_m_s: out.belt_speed_m_s,
            section: out.cross_section.as_ref().map(|cs| Section {
                area_mm2: cs.area_mm2,
                centre_offset_mm: cs.centre_offset_mm,
                peak_height_mm: cs.peak_height_mm,
            }),
            ..FrameFigures::default()
        };
        if let Some(belt) = &self.belt
            && let (Some(first), Some(last)) = (belt.points().first(), belt.points().last())
            && !out.dense_profile.is_empty()
        {
            let width = (last.x - first.x).max(1.0);
            figures.line_coverage = Some((line_width_mm(out, first.x, last.x) / width).min(1.0));
            figures.lump_height_mm = Some(lump_height_mm(out, belt));
        }
        figures
    }
}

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
    pub fn add(&mut self, f: &FrameFigures) {
        self.frames += 1;
        self.volume_m3 += f.volume_m3;
        self.speed_sum += f.belt_speed_m_s;
        match f.kind {
            FrameKind::NoLine => self.no_line += 1,
            FrameKind::Saturated => self.saturated += 1,
            FrameKind::Skipped => self.skipped += 1,
            FrameKind::Stopped => self.stopped += 1,
            FrameKind::Measured | FrameKind::Rejected => {}
        }
        if let Some(cs) = &f.section {
            self.measured += 1;
            self.area_sum += cs.area_mm2;
            self.offset_weighted += cs.area_mm2 * cs.centre_offset_mm;
            self.peak_mm = self.peak_mm.max(cs.peak_height_mm);
        }
        if let Some(c) = f.line_coverage {
            self.coverage_sum += c;
            self.coverage_n += 1;
        }
        if let Some(l) = f.lump_height_mm {
            self.lump_mm = self.lump_mm.max(l);
        }
    }

    /// The period's figures; the sums start again.
    pub fn take(&mut self) -> PeriodStats {
        let acc = std::mem::take(self);
        let n = acc.frames.max(1) as f64;
        PeriodStats {
            frames: acc.frames,
            measured: acc.measured,
            no_line: acc.no_line,
            saturated: acc.saturated,
            skipped: acc.skipped,
            stopped: acc.stopped,
            volume_m3: acc.volume_m3,
            area_mm2: acc.area_sum / acc.measured.max(1) as f64,
            load_offset_mm: if acc.area_sum > 0.0 {
                acc.offset_weighted / acc.area_sum
            } else {
                0.0
            },
            peak_height_mm: acc.peak_mm,
            belt_speed_m_s: acc.speed_sum / n,
            line_coverage: (acc.coverage_n > 0).then(|| acc.coverage_sum / acc.coverage_n as f64),
            lump_height_mm: acc.lump_mm,
        }
    }
}

/// The width (mm) of the belt's span `[x0, x1]` the line covers: its points, gaps wider than
/// [`COVERAGE_GAP_MM`] left out.
fn line_width_mm(out: &FrameOutput, x0: f64, x1: f64) -> f64 {
    let mut covered = 0.0;
    for w in out.dense_profile.windows(2) {
        let (a, b) = (w[0].x.clamp(x0, x1), w[1].x.clamp(x0, x1));
        let dx = b - a;
        if dx > 0.0 && dx <= COVERAGE_GAP_MM {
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
        let mut run = FrameReducer::new(None);
        let mut acc = PeriodAccumulator::default();
        for f in [
            frame(0.0, 100.0, 10.0, 50.0, FrameStatus::Ok),
            frame(0.5, 300.0, -10.0, 80.0, FrameStatus::Ok),
            frame(0.5, 0.0, 0.0, 0.0, FrameStatus::NoLine),
        ] {
            acc.add(&run.reduce(&f));
        }
        let s = acc.take();
        assert_eq!((s.frames, s.measured, s.no_line), (3, 2, 1));
        assert!((s.volume_m3 - 0.5).abs() < 1e-12);
        assert!((s.area_mm2 - 200.0).abs() < 1e-9);
        // (100·10 + 300·(−10)) / 400 = −5
        assert!((s.load_offset_mm + 5.0).abs() < 1e-9);
        assert_eq!(s.peak_height_mm, 80.0);
        assert!((s.belt_speed_m_s - 2.0).abs() < 1e-12);
        // The count goes on in the next period; a skipped frame's volume is unknown, not 0.
        acc.add(&run.reduce(&frame(9.0, 0.0, 0.0, 0.0, FrameStatus::Skipped("x"))));
        acc.add(&run.reduce(&frame(0.75, 100.0, 0.0, 10.0, FrameStatus::Ok)));
        let s = acc.take();
        assert!((s.volume_m3 - 0.25).abs() < 1e-12, "{s:?}");
        assert_eq!(s.skipped, 1);
        // A new run counts from its own 0.
        let mut rerun = FrameReducer::new(None);
        acc.add(&rerun.reduce(&frame(0.1, 100.0, 0.0, 10.0, FrameStatus::Ok)));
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
        acc.add(&FrameReducer::new(Some(belt)).reduce(&out));
        let s = acc.take();
        assert!((s.line_coverage.expect("line") - 0.8).abs() < 0.01);
        assert!((s.lump_height_mm - expected).abs() < 0.5);
        // Without a belt profile neither can be judged.
        let mut acc = PeriodAccumulator::default();
        acc.add(&FrameReducer::new(None).reduce(&out));
        assert_eq!(acc.take().line_coverage, None);
    }
}
