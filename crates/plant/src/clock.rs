//! The service's clock: periods end on UTC multiples of `publish_every_s` (every plant sees the same
//! period boundaries whatever the start), the first one starts with the service and the last one ends
//! with it. A period is named by its end.
//!
//! Periods are timed on the monotonic clock; the wall clock only stamps them. A step of the wall
//! clock (NTP after a boot, an operator, a VM resumed) therefore never lengthens or shortens a
//! period: its flow and the totals stay true, the step is reported with the period it was seen in
//! ([`PeriodEnd::clock_step_s`]), and the boundaries follow the new wall clock from then on.

use std::sync::Arc;
use std::time::{Duration, Instant};

use chrono::{DateTime, TimeDelta, Utc};

/// The wall clock moved this far (s) from where the monotonic clock says it should be: a step (or
/// half a period, for periods shorter than 0.2 s). NTP steps at 128 ms and slews below; a slew moves
/// both clocks alike.
pub const STEP_S: f64 = 0.1;
/// Below a step, a drift this large (s) is taken up quietly by the next boundary.
const REALIGN_S: f64 = 0.002;

/// A closed period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodEnd {
    /// Its end on the wall clock.
    pub end: DateTime<Utc>,
    /// Its length (s) on the monotonic clock.
    pub len_s: f64,
    /// Its end on the service's monotonic clock (s since the start), for the alarms' durations.
    pub mono_s: f64,
    /// The wall clock stepped by this much (s; + forward) during the period.
    pub clock_step_s: Option<f64>,
}

/// Where the wall clock is read (the system's; a test's own).
pub type WallClock = Arc<dyn Fn() -> DateTime<Utc> + Send + Sync>;

/// The periods of one service.
pub struct Clock {
    wall: WallClock,
    period: Duration,
    started: Instant,
    /// The open period's start.
    opened: Instant,
    /// Its planned end, and that end on the wall clock.
    next: Instant,
    next_utc: DateTime<Utc>,
    /// A moment on both clocks: the wall clock expected at `t` is `anchor.1 + (t − anchor.0)`.
    anchor: (Instant, DateTime<Utc>),
    /// The last period's stamp: the next one is later.
    last_end: Option<DateTime<Utc>>,
    /// [`STEP_S`], or half the period when that is less.
    step_s: f64,
}

impl Clock {
    /// The first period opens now.
    pub fn start(period: Duration) -> Clock {
        Clock::with_wall(period, Arc::new(Utc::now))
    }

    /// The first period opens now, by `wall`.
    pub fn with_wall(period: Duration, wall: WallClock) -> Clock {
        let (mono, utc) = read_both(&wall);
        let next_utc = next_boundary(utc, period);
        Clock {
            last_end: None,
            step_s: STEP_S.min(period.as_secs_f64() / 2.0),
            wall,
            period,
            started: mono,
            opened: mono,
            next: mono + delta(next_utc - utc),
            next_utc,
            anchor: (mono, utc),
        }
    }

    /// Waits for the open period's end and closes it. Cancel-safe: a tick dropped before its end
    /// closes nothing.
    pub async fn tick(&mut self) -> PeriodEnd {
        tokio::time::sleep_until(tokio::time::Instant::from_std(self.next)).await;
        self.close_at(self.next)
    }

    /// Closes the open period now (the service stops); `None` when it has no length.
    pub fn stop(&mut self) -> Option<PeriodEnd> {
        let (mono, utc) = read_both(&self.wall);
        let at = mono.min(self.next);
        (at > self.opened).then(|| {
            let drift = self.drift(mono, utc);
            let mut end = (self.wall_at(at) + secs(drift)).min(utc);
            if let Some(last) = self.last_end {
                // A wall clock a little behind its boundary stamp: still after the last period.
                end = end.max(last + TimeDelta::microseconds(1));
            }
            self.finish(at, end, drift)
        })
    }

    /// Closes the open period at its planned end `at` and plans the next one.
    fn close_at(&mut self, at: Instant) -> PeriodEnd {
        let (mono, utc) = read_both(&self.wall);
        let drift = self.drift(mono, utc);
        // The planned end as the wall clock reads it now.
        let real_at = self.wall_at(at) + secs(drift);
        let end = if drift.abs() < self.step_s {
            self.next_utc
        } else {
            real_at
        };
        if drift.abs() >= REALIGN_S {
            // Both clocks agree again from here.
            self.anchor = (at, real_at);
        }
        let p = self.finish(at, end, drift);
        let planned = self.next_utc + delta_of(self.period);
        // A late wake-up (a stalled machine) or a drift runs the next period to the first boundary
        // after now (and after the stamp just given: no two periods share one).
        self.next_utc = if drift.abs() < REALIGN_S && planned > utc {
            planned
        } else {
            next_boundary(utc.max(end), self.period)
        };
        self.next = (at + delta(self.next_utc - self.wall_at(at))).max(mono);
        p
    }

    fn finish(&mut self, at: Instant, end: DateTime<Utc>, drift: f64) -> PeriodEnd {
        let len_s = (at - self.opened).as_secs_f64();
        self.opened = at;
        self.last_end = Some(end);
        PeriodEnd {
            end,
            len_s: (len_s * 1e6).round() / 1e6,
            mono_s: (at - self.started).as_secs_f64(),
            clock_step_s: (drift.abs() >= self.step_s).then_some(drift),
        }
    }

    /// The wall clock expected at `t` (by the anchor).
    fn wall_at(&self, t: Instant) -> DateTime<Utc> {
        self.anchor.1
            + TimeDelta::from_std(t.saturating_duration_since(self.anchor.0)).unwrap_or_default()
    }

    /// How far (s) the wall clock `utc` read at `mono` is from where it should be.
    fn drift(&self, mono: Instant, utc: DateTime<Utc>) -> f64 {
        (utc - self.wall_at(mono))
            .num_microseconds()
            .unwrap_or(i64::MAX) as f64
            * 1e-6
    }
}

/// Both clocks at one moment: the wall clock read between two monotonic readings at most 1 ms apart
/// (a thread preempted between them would otherwise look like a step), the best of three tries.
fn read_both(wall: &WallClock) -> (Instant, DateTime<Utc>) {
    let mut best: Option<(Duration, Instant, DateTime<Utc>)> = None;
    for _ in 0..3 {
        let before = Instant::now();
        let utc = wall();
        let after = Instant::now();
        let gap = after - before;
        let mid = before + gap / 2;
        if best.is_none_or(|(g, _, _)| gap < g) {
            best = Some((gap, mid, utc));
        }
        if gap <= Duration::from_millis(1) {
            break;
        }
    }
    best.map_or_else(|| (Instant::now(), wall()), |(_, mono, utc)| (mono, utc))
}

fn secs(s: f64) -> TimeDelta {
    TimeDelta::microseconds((s * 1e6) as i64)
}

fn delta_of(d: Duration) -> TimeDelta {
    TimeDelta::from_std(d).unwrap_or_default()
}

/// A non-negative wall-clock span as a duration (negative: zero).
fn delta(d: TimeDelta) -> Duration {
    d.to_std().unwrap_or(Duration::ZERO)
}

/// The first multiple of `period` (since the Unix epoch) after `now`.
pub fn next_boundary(now: DateTime<Utc>, period: Duration) -> DateTime<Utc> {
    let p = period.as_nanos().max(1) as i128;
    let t = now.timestamp_nanos_opt().unwrap_or(0) as i128;
    let next = (t / p + 1) * p;
    DateTime::from_timestamp_nanos(next as i64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::totals::rfc3339;

    #[test]
    fn periods_end_on_utc_multiples() {
        let t = DateTime::parse_from_rfc3339("2026-12-16T10:00:00.400Z")
            .expect("time")
            .with_timezone(&Utc);
        assert_eq!(
            rfc3339(next_boundary(t, Duration::from_secs(1))),
            "2026-12-16T10:00:01.000Z"
        );
        assert_eq!(
            rfc3339(next_boundary(t, Duration::from_millis(250))),
            "2026-12-16T10:00:00.500Z"
        );
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_stepped_wall_clock_only_restamps_the_periods() {
        use std::sync::atomic::{AtomicI64, Ordering};
        let offset_ms = Arc::new(AtomicI64::new(0));
        let o = offset_ms.clone();
        let wall: WallClock =
            Arc::new(move || Utc::now() + TimeDelta::milliseconds(o.load(Ordering::Relaxed)));
        let period = Duration::from_millis(100);
        let mut clock = Clock::with_wall(period, wall);
        let first = clock.tick().await;
        assert_eq!(first.clock_step_s, None);
        let second = clock.tick().await;
        assert_eq!((second.len_s, second.clock_step_s), (0.1, None));
        for (step_ms, label) in [(-3_600_000, "back an hour"), (3_600_000, "forward an hour")] {
            offset_ms.fetch_add(step_ms, Ordering::Relaxed);
            let before = clock.next_utc;
            let stepped = clock.tick().await;
            // The period keeps its true length; the step is reported once, with its size.
            assert_eq!(stepped.len_s, 0.1, "{label}: {stepped:?}");
            let step = stepped.clock_step_s.expect("a step");
            assert!(
                (step * 1e3 - step_ms as f64).abs() < 50.0,
                "{label}: {step}"
            );
            // Stamped by the new wall clock.
            let moved = (stepped.end - before).num_milliseconds();
            assert!((moved - step_ms).abs() < 50, "{label}: moved {moved} ms");
            // Then periods go on, on the new clock's multiples, with no step reported.
            let mut prev = stepped;
            for _ in 0..3 {
                let next = clock.tick().await;
                assert_eq!(next.clock_step_s, None, "{label}: {next:?}");
                assert!(
                    next.len_s > 0.0 && next.len_s <= 0.1 + 1e-4,
                    "{label}: {next:?}"
                );
                assert!(next.end > prev.end, "{label}: {prev:?} then {next:?}");
                assert_eq!(
                    next.end,
                    next_boundary(next.end - TimeDelta::microseconds(1), period)
                );
                prev = next;
            }
            assert_eq!(prev.len_s, 0.1, "{label}: whole periods again");
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_small_drift_is_taken_up_without_a_step_or_a_repeated_stamp() {
        use std::sync::atomic::{AtomicI64, Ordering};
        let offset_us = Arc::new(AtomicI64::new(0));
        let o = offset_us.clone();
        let wall: WallClock =
            Arc::new(move || Utc::now() + TimeDelta::microseconds(o.load(Ordering::Relaxed)));
        let period = Duration::from_millis(100);
        let mut clock = Clock::with_wall(period, wall);
        let mut prev = clock.tick().await;
        for drift_us in [-40_000, 30_000] {
            offset_us.fetch_add(drift_us, Ordering::Relaxed);
            for _ in 0..3 {
                let p = clock.tick().await;
                assert_eq!(p.clock_step_s, None, "{drift_us} µs is no step: {p:?}");
                assert!(p.end > prev.end, "{prev:?} then {p:?}");
                prev = p;
            }
        }
        // The stamps follow the wall clock again: within a few ms of it at the boundary.
        let p = clock.tick().await;
        let off = ((Utc::now() + TimeDelta::microseconds(offset_us.load(Ordering::Relaxed)))
            - p.end)
            .num_milliseconds();
        assert!((0..30).contains(&off), "{off} ms");
    }

    #[tokio::test(flavor = "current_thread")]
    async fn the_first_and_last_periods_are_cut_by_the_start_and_the_stop() {
        let period = Duration::from_millis(100);
        let mut clock = Clock::start(period);
        let opened = clock.anchor.1;
        let first = clock.tick().await;
        assert_eq!(first.end, next_boundary(opened, period));
        assert!(first.len_s > 0.0 && first.len_s <= 0.1 + 1e-9, "{first:?}");
        let second = clock.tick().await;
        assert_eq!((second.end - first.end).num_milliseconds(), 100);
        assert!((second.len_s - 0.1).abs() < 1e-9, "{second:?}");
        assert!(second.mono_s > first.mono_s);
        let last = clock.stop().expect("a last period");
        assert!(last.end > second.end && last.len_s < 0.1, "{last:?}");
        assert!(
            last.end <= Utc::now(),
            "the last period ends at the stop, not at its boundary"
        );
    }
}
