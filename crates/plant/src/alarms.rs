//! A conveyor's states and alarms, judged once a period: each with a minimum duration (a condition
//! must hold that long before it is raised, its opposite as long before it clears) and, for limits,
//! hysteresis (a high-flow alarm clears only below the limit by the hysteresis fraction).

use super::config::{AlarmSettings, Limits};
use super::period::PeriodStats;

/// Every alarm, by its name in `events` and `status`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Alarm {
    CameraLost,
    NoLaserLine,
    OverExposure,
    DustyOptics,
    BeltStopped,
    BeltEmpty,
    FlowHigh,
    FlowLow,
    PeakHeightHigh,
    LoadOffCentre,
    LumpOversize,
    /// The totals file could not be written (a read-only or full disk): the totals live on in
    /// memory only.
    TotalsNotSaved,
    /// The `speed_topic` gives no valid speed: the flow cannot be measured.
    SpeedMissing,
}

/// How bad an alarm is: a fault means the figures cannot be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// A state of the belt worth knowing (stopped, empty): the conveyor is still `ok`.
    Info,
    Warning,
    Fault,
}

impl Alarm {
    pub const ALL: [Alarm; 13] = [
        Alarm::CameraLost,
        Alarm::NoLaserLine,
        Alarm::OverExposure,
        Alarm::DustyOptics,
        Alarm::BeltStopped,
        Alarm::BeltEmpty,
        Alarm::FlowHigh,
        Alarm::FlowLow,
        Alarm::PeakHeightHigh,
        Alarm::LoadOffCentre,
        Alarm::LumpOversize,
        Alarm::TotalsNotSaved,
        Alarm::SpeedMissing,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Alarm::CameraLost => "camera_lost",
            Alarm::NoLaserLine => "no_laser_line",
            Alarm::OverExposure => "over_exposure",
            Alarm::DustyOptics => "dusty_optics",
            Alarm::BeltStopped => "belt_stopped",
            Alarm::BeltEmpty => "belt_empty",
            Alarm::FlowHigh => "flow_high",
            Alarm::FlowLow => "flow_low",
            Alarm::PeakHeightHigh => "peak_height_high",
            Alarm::LoadOffCentre => "load_off_centre",
            Alarm::LumpOversize => "lump_oversize",
            Alarm::TotalsNotSaved => "totals_not_saved",
            Alarm::SpeedMissing => "speed_missing",
        }
    }

    pub fn severity(self) -> Severity {
        match self {
            Alarm::CameraLost | Alarm::NoLaserLine | Alarm::OverExposure | Alarm::SpeedMissing => {
                Severity::Fault
            }
            Alarm::BeltStopped | Alarm::BeltEmpty => Severity::Info,
            _ => Severity::Warning,
        }
    }

    /// Its bit in the status word (docs/formats.md).
    pub fn bit(self) -> u16 {
        1 << (self as u16)
    }
}

/// The conveyor's state from its raised alarms (`ok`, `warning`, `fault`).
pub fn state_of(raised: &[Alarm]) -> &'static str {
    match raised.iter().map(|a| a.severity()).max() {
        Some(Severity::Fault) => "fault",
        Some(Severity::Warning) => "warning",
        _ => "ok",
    }
}

/// An alarm raised or cleared.
#[derive(Debug, Clone, PartialEq)]
pub struct AlarmEvent {
    pub alarm: Alarm,
    pub raised: bool,
    pub detail: String,
}

/// What a period says of one alarm's condition.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Verdict {
    /// The raise condition holds.
    Raise,
    /// The clear condition holds (inside the hysteresis band for limits).
    Clear,
    /// Neither (between the limit and its hysteresis band), or the period cannot tell: no change.
    Hold,
}

#[derive(Debug, Clone, Copy, Default)]
struct Debounce {
    raised: bool,
    /// Since when (s) the verdict that would flip the state has held.
    pending_since: Option<f64>,
}

/// The alarms of one conveyor.
#[derive(Debug, Clone)]
pub struct AlarmBoard {
    limits: Limits,
    settings: AlarmSettings,
    states: [Debounce; Alarm::ALL.len()],
}

/// What a conveyor's task knows of its own upkeep, judged each period beside the frames.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Upkeep<'a> {
    /// Why the last save of the totals failed (`None`: it worked, or none was tried yet).
    pub totals_error: Option<&'a str>,
    /// With a `speed_topic`: the time (s) since its last valid speed, or since the start before the
    /// first one.
    pub speed_age_s: Option<f64>,
}

impl AlarmBoard {
    pub fn new(limits: Limits, settings: AlarmSettings) -> AlarmBoard {
        AlarmBoard {
            limits,
            settings,
            states: [Debounce::default(); Alarm::ALL.len()],
        }
    }

    /// The alarms raised now, in [`Alarm::ALL`] order.
    pub fn raised(&self) -> Vec<Alarm> {
        Alarm::ALL
            .into_iter()
            .filter(|a| self.states[*a as usize].raised)
            .collect()
    }

    /// Judges a period ending at `now_s` (any monotonic clock, s): `stats` of its frames, `frame_age_s`
    /// the time since the conveyor's last frame (`None`: never had one). Returns what was raised or
    /// cleared.
    pub fn update(
        &mut self,
        now_s: f64,
        stats: &PeriodStats,
        frame_age_s: Option<f64>,
        volume_flow_m3_h: f64,
    ) -> Vec<AlarmEvent> {
        let mut verdicts = vec![camera_verdict(frame_age_s, self.settings.camera_timeout_s)];
        // The frame-based alarms keep their state while no frames come.
        if stats.frames > 0 {
            let h = self.settings.hysteresis;
            verdicts.extend(frame_verdicts(stats, &self.limits, h));
            if stats.measured > 0 {
                verdicts.extend(load_verdicts(stats, &self.limits, h, volume_flow_m3_h));
            }
        }
        verdicts
            .into_iter()
            .filter_map(|(alarm, verdict, detail)| self.debounce(now_s, alarm, verdict, detail))
            .collect()
    }

    /// Judges the conveyor's upkeep at `now_s`: the totals' file and the speed topic. A failed save
    /// is raised at once (no debounce: the next failure may be hours away) and cleared by the next
    /// save that works.
    pub fn update_upkeep(&mut self, now_s: f64, upkeep: &Upkeep<'_>) -> Vec<AlarmEvent> {
        let mut events = Vec::new();
        let d = &mut self.states[Alarm::TotalsNotSaved as usize];
        if upkeep.totals_error.is_some() != d.raised {
            d.raised = !d.raised;
            events.push(AlarmEvent {
                alarm: Alarm::TotalsNotSaved,
                raised: d.raised,
                detail: match upkeep.totals_error {
                    Some(e) => format!("the totals were not saved: {e}"),
                    None => "the totals are saved again".into(),
                },
            });
        }
        if let Some(age) = upkeep.speed_age_s {
            let timeout = self.settings.speed_timeout_s;
            let verdict = if age > timeout {
                Verdict::Raise
            } else {
                Verdict::Clear
            };
            let detail = format!("no valid belt speed on the speed topic for {age:.1} s");
            events.extend(self.debounce(now_s, Alarm::SpeedMissing, verdict, detail));
        }
        events
    }

    /// Flips an alarm once its verdict has held for the minimum duration.
    fn debounce(
        &mut self,
        now_s: f64,
        alarm: Alarm,
        verdict: Verdict,
        detail: String,
    ) -> Option<AlarmEvent> {
        let d = &mut self.states[alarm as usize];
        let flips = match verdict {
            Verdict::Raise => !d.raised,
            Verdict::Clear => d.raised,
            Verdict::Hold => false,
        };
        if !flips {
            d.pending_since = None;
            return None;
        }
        let since = *d.pending_since.get_or_insert(now_s);
        if now_s - since < self.settings.min_duration_s - 1e-9 {
            return None;
        }
        d.raised = !d.raised;
        d.pending_since = None;
        Some(AlarmEvent {
            alarm,
            raised: d.raised,
            detail,
        })
    }

    /// The status word: one bit per raised alarm ([`Alarm::bit`]).
    pub fn status_word(&self) -> u16 {
        self.raised().iter().fold(0, |w, a| w | a.bit())
    }
}

/// One alarm's verdict on a period, with the figure it was judged on.
type Judged = (Alarm, Verdict, String);

/// `Raise` when `raise` holds, `Clear` when `clear` does, else `Hold`.
fn verdict(raise: bool, clear: bool) -> Verdict {
    if raise {
        Verdict::Raise
    } else if clear {
        Verdict::Clear
    } else {
        Verdict::Hold
    }
}

/// No frame for longer than the timeout: the camera is lost.
fn camera_verdict(frame_age_s: Option<f64>, timeout_s: f64) -> Judged {
    let lost = frame_age_s.is_none_or(|a| a > timeout_s);
    (
        Alarm::CameraLost,
        if lost { Verdict::Raise } else { Verdict::Clear },
        match frame_age_s {
            Some(a) => format!("no frame for {a:.1} s"),
            None => "no frame yet".into(),
        },
    )
}

/// The alarms on the frames themselves: the line, the exposure, the optics, the belt's speed and load.
fn frame_verdicts(stats: &PeriodStats, l: &Limits, h: f64) -> Vec<Judged> {
    let share = |k: usize| k as f64 / stats.frames as f64;
    let (no_line, saturated) = (share(stats.no_line), share(stats.saturated));
    let v = stats.belt_speed_m_s;
    let mut out = vec![
        (
            Alarm::NoLaserLine,
            verdict(no_line > 0.5, no_line < 0.2),
            format!("{:.0} % of the frames without a line", 100.0 * no_line),
        ),
        (
            Alarm::OverExposure,
            verdict(saturated > 0.2, saturated < 0.05),
            format!("{:.0} % of the frames over-exposed", 100.0 * saturated),
        ),
    ];
    if let Some(c) = stats.line_coverage {
        out.push((
            Alarm::DustyOptics,
            verdict(c < l.line_coverage_low, c > l.line_coverage_low + h),
            format!(
                "the line covers {:.0} % of the belt (limit {:.0} %)",
                100.0 * c,
                100.0 * l.line_coverage_low
            ),
        ));
    }
    out.push((
        Alarm::BeltStopped,
        verdict(v < l.stopped_speed_m_s, v > l.stopped_speed_m_s * (1.0 + h)),
        format!("belt speed {v:.3} m/s"),
    ));
    if stats.measured > 0 {
        let a = stats.area_mm2;
        out.push((
            Alarm::BeltEmpty,
            verdict(
                v >= l.stopped_speed_m_s && a < l.empty_area_mm2,
                a > l.empty_area_mm2 * (1.0 + h),
            ),
            format!("cross-section {a:.0} mm²"),
        ));
    }
    out
}

/// The limits on the load (flow, peak height, offset, lumps), on periods with measured frames.
fn load_verdicts(stats: &PeriodStats, l: &Limits, h: f64, flow: f64) -> Vec<Judged> {
    let running = stats.belt_speed_m_s >= l.stopped_speed_m_s;
    // An empty belt has no load to be off centre.
    let offset = if stats.area_mm2 >= l.empty_area_mm2 {
        stats.load_offset_mm.abs()
    } else {
        0.0
    };
    let high = |alarm: Alarm, value: f64, limit: Option<f64>, what: &str, unit: &str| {
        limit.map(|lim| {
            (
                alarm,
                verdict(value > lim, value < lim * (1.0 - h)),
                format!("{what} {value:.1} {unit}, limit {lim:.1} {unit}"),
            )
        })
    };
    let mut out: Vec<Judged> = [
        high(
            Alarm::FlowHigh,
            flow,
            l.volume_flow_high_m3_h,
            "volume flow",
            "m³/h",
        ),
        high(
            Alarm::PeakHeightHigh,
            stats.peak_height_mm,
            l.peak_height_high_mm,
            "peak height",
            "mm",
        ),
        high(
            Alarm::LoadOffCentre,
            offset,
            l.load_offset_abs_mm,
            "load offset",
            "mm",
        ),
        high(
            Alarm::LumpOversize,
            stats.lump_height_mm,
            l.lump_height_mm,
            "lump",
            "mm",
        ),
    ]
    .into_iter()
    .flatten()
    .collect();
    if let Some(lim) = l.volume_flow_low_m3_h {
        out.push((
            Alarm::FlowLow,
            // A stopped belt is its own alarm, not a low flow.
            if running {
                verdict(flow < lim, flow > lim * (1.0 + h))
            } else {
                Verdict::Clear
            },
            format!("volume flow {flow:.1} m³/h, limit {lim:.1} m³/h"),
        ));
    }
    out
}

#[cfg(test)]
mod tests {

    use super::*;

    fn running(area: f64) -> PeriodStats {
        PeriodStats {
            frames: 60,
            measured: 60,
            area_mm2: area,
            belt_speed_m_s: 2.0,
            line_coverage: Some(0.95),
            ..PeriodStats::default()
        }
    }

    #[test]
    fn a_failed_save_is_raised_at_once_and_a_silent_speed_topic_after_its_timeout() {
        let mut b = AlarmBoard::new(
            Limits::default(),
            AlarmSettings {
                min_duration_s: 1.0,
                speed_timeout_s: 5.0,
                ..AlarmSettings::default()
            },
        );
        let ok = Upkeep::default();
        assert!(b.update_upkeep(0.0, &ok).is_empty());
        let full = Upkeep {
            totals_error: Some("No space left on device"),
            ..Upkeep::default()
        };
        let e = b.update_upkeep(1.0, &full);
        assert_eq!(e.len(), 1);
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::TotalsNotSaved, true));
        assert!(e[0].detail.contains("No space left"), "{e:?}");
        assert!(b.update_upkeep(2.0, &full).is_empty(), "raised once");
        assert_eq!(state_of(&b.raised()), "warning");
        let e = b.update_upkeep(3.0, &ok);
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::TotalsNotSaved, false));
        // A speed topic: quiet for 4 s is within its timeout, for 6 s not (held 1 s, then raised).
        let quiet = |age| Upkeep {
            speed_age_s: Some(age),
            ..Upkeep::default()
        };
        assert!(b.update_upkeep(4.0, &quiet(4.0)).is_empty());
        assert!(b.update_upkeep(6.0, &quiet(6.0)).is_empty(), "debounced");
        let e = b.update_upkeep(7.0, &quiet(7.0));
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::SpeedMissing, true));
        assert!(e[0].detail.contains("7.0 s"), "{e:?}");
        assert_eq!(state_of(&b.raised()), "fault");
        assert_eq!(b.status_word(), 1 << 12);
        b.update_upkeep(8.0, &quiet(0.1));
        let e = b.update_upkeep(9.0, &quiet(0.2));
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::SpeedMissing, false));
    }

    fn board(limits: Limits) -> AlarmBoard {
        AlarmBoard::new(
            Limits {
                empty_area_mm2: 1000.0,
                stopped_speed_m_s: 0.05,
                line_coverage_low: 0.6,
                ..limits
            },
            AlarmSettings::default(),
        )
    }

    #[test]
    fn a_limit_needs_its_minimum_duration_and_clears_below_its_band() {
        let mut b = board(Limits {
            volume_flow_high_m3_h: Some(900.0),
            ..Limits::default()
        });
        let s = running(50_000.0);
        // Above the limit for 1 s: nothing; for 2 s: raised.
        assert!(b.update(0.0, &s, Some(0.0), 950.0).is_empty());
        assert!(b.update(1.0, &s, Some(0.0), 950.0).is_empty());
        let e = b.update(2.0, &s, Some(0.0), 950.0);
        assert_eq!(e.len(), 1);
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::FlowHigh, true));
        assert!(e[0].detail.contains("950.0"), "{}", e[0].detail);
        assert_eq!(state_of(&b.raised()), "warning");
        // Inside the band (900 · 0.95 = 855 … 900): held, however long.
        for t in 3..10 {
            assert!(b.update(t as f64, &s, Some(0.0), 880.0).is_empty());
        }
        // A blip below the band shorter than the minimum duration does not clear it.
        assert!(b.update(10.0, &s, Some(0.0), 800.0).is_empty());
        assert!(b.update(11.0, &s, Some(0.0), 880.0).is_empty());
        assert!(b.update(12.0, &s, Some(0.0), 800.0).is_empty());
        assert!(b.update(13.0, &s, Some(0.0), 800.0).is_empty());
        let e = b.update(14.0, &s, Some(0.0), 800.0);
        assert_eq!((e[0].alarm, e[0].raised), (Alarm::FlowHigh, false));
        assert_eq!(b.raised(), Vec::<Alarm>::new());
    }

    #[test]
    fn a_lost_camera_is_a_fault_and_freezes_the_frame_alarms() {
        let mut b = board(Limits::default());
        let empty = running(10.0);
        for t in 0..3 {
            b.update(t as f64, &empty, Some(0.0), 0.0);
        }
        assert_eq!(b.raised(), vec![Alarm::BeltEmpty]);
        assert_eq!(state_of(&b.raised()), "ok");
        let none = PeriodStats::default();
        // The last frame at t = 2: lost from t = 4 on (2 s without one), raised 2 s later.
        for t in 3..6 {
            b.update(t as f64, &none, Some(t as f64 - 2.0), 0.0);
        }
        assert_eq!(b.raised(), vec![Alarm::BeltEmpty]);
        b.update(7.0, &none, Some(5.0), 0.0);
        assert_eq!(b.raised(), vec![Alarm::CameraLost, Alarm::BeltEmpty]);
        assert_eq!(state_of(&b.raised()), "fault");
        assert_eq!(
            b.status_word(),
            Alarm::CameraLost.bit() | Alarm::BeltEmpty.bit()
        );
    }

    #[test]
    fn line_troubles_and_a_stopped_belt() {
        let mut b = board(Limits::default());
        let dark = PeriodStats {
            frames: 60,
            no_line: 50,
            belt_speed_m_s: 0.0,
            ..PeriodStats::default()
        };
        for t in 0..3 {
            b.update(t as f64, &dark, Some(0.0), 0.0);
        }
        assert_eq!(b.raised(), vec![Alarm::NoLaserLine, Alarm::BeltStopped]);
        let dusty = PeriodStats {
            line_coverage: Some(0.4),
            ..running(50_000.0)
        };
        let mut events = Vec::new();
        for t in 3..6 {
            events.extend(b.update(t as f64, &dusty, Some(0.0), 100.0));
        }
        assert_eq!(b.raised(), vec![Alarm::DustyOptics]);
        assert_eq!(events.iter().filter(|e| !e.raised).count(), 2);
    }
}
