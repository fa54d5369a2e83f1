//! The service's clock: periods end on UTC multiples of `publish_every_s` (every plant sees the same
//! period boundaries whatever the start), the first one starts with the service and the last one ends
//! with it. A period is named by its end.

use std::time::{Duration, Instant};

use chrono::{DateTime, Utc};

/// The longest single wait: the wall clock may be stepped (NTP) while the service waits on the
/// monotonic one, so a long wait is judged again this often.
const LONGEST_WAIT: Duration = Duration::from_secs(1);

/// A closed period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodEnd {
    pub end: DateTime<Utc>,
    /// Its length (s).
    pub len_s: f64,
    /// Its end on the service's monotonic clock (s since the start), for the alarms' durations.
    pub mono_s: f64,
}

/// The periods of one service.
#[derive(Debug)]
pub struct Clock {
    period: Duration,
    opened: DateTime<Utc>,
    next: DateTime<Utc>,
    started: Instant,
}

impl Clock {
    /// The first period opens now.
    pub fn start(period: Duration) -> Clock {
        let now = Utc::now();
        Clock {
            period,
            opened: now,
            next: next_boundary(now, period),
            started: Instant::now(),
        }
    }

    /// Waits for the open period's end and closes it. Cancel-safe: a tick dropped before its end
    /// closes nothing.
    pub async fn tick(&mut self) -> PeriodEnd {
        loop {
            let now = Utc::now();
            if now >= self.next {
                // A late wake-up (a stepped clock, a stalled machine) closes the period at its
                // boundary; the next one runs to the boundary after now.
                let end = self.next;
                return self.close(end, now);
            }
            let wait = (self.next - now).to_std().unwrap_or(Duration::ZERO);
            tokio::time::sleep(wait.min(LONGEST_WAIT)).await;
        }
    }

    /// Closes the open period now (the service stops); `None` when it has no length.
    pub fn stop(&mut self) -> Option<PeriodEnd> {
        let now = Utc::now();
        let end = now.min(self.next);
        (end > self.opened).then(|| self.close(end, now))
    }

    fn close(&mut self, end: DateTime<Utc>, now: DateTime<Utc>) -> PeriodEnd {
        let len_s = (end - self.opened).num_microseconds().unwrap_or(0) as f64 * 1e-6;
        self.opened = end;
        self.next = next_boundary(now, self.period);
        PeriodEnd {
            end,
            len_s,
            mono_s: self.started.elapsed().as_secs_f64(),
        }
    }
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
    async fn the_first_and_last_periods_are_cut_by_the_start_and_the_stop() {
        let period = Duration::from_millis(100);
        let mut clock = Clock::start(period);
        let opened = clock.opened;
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
