//! How long to wait before something lost (the broker, a camera) is tried again: a first wait,
//! doubled after each failure up to a ceiling, and the first again once it is back. A link that
//! retries at once floods a broker that is restarting; one that waits long misses minutes of flow.

use std::time::Duration;

/// The waits between attempts: `first`, `2·first`, `4·first`, … up to `ceiling`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Backoff {
    first: Duration,
    ceiling: Duration,
    next: Duration,
}

impl Backoff {
    /// Waits from `first` up to `ceiling` (a `ceiling` below `first` is `first`).
    pub const fn new(first: Duration, ceiling: Duration) -> Backoff {
        let ceiling = if ceiling.as_nanos() < first.as_nanos() {
            first
        } else {
            ceiling
        };
        Backoff {
            first,
            ceiling,
            next: first,
        }
    }

    /// The wait before the next attempt, without taking it.
    pub fn peek(&self) -> Duration {
        self.next
    }

    /// The longest wait.
    pub fn ceiling(&self) -> Duration {
        self.ceiling
    }

    /// Takes the wait before the next attempt; the one after is twice as long, up to the ceiling.
    pub fn next_wait(&mut self) -> Duration {
        let wait = self.next;
        self.next = wait.saturating_mul(2).min(self.ceiling);
        wait
    }

    /// It is back: the next wait is the first again.
    pub fn reset(&mut self) {
        self.next = self.first;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn secs(b: &mut Backoff, n: usize) -> Vec<u64> {
        (0..n).map(|_| b.next_wait().as_secs()).collect()
    }

    #[test]
    fn waits_double_up_to_the_ceiling_and_start_over_once_back() {
        let mut b = Backoff::new(Duration::from_secs(1), Duration::from_secs(30));
        assert_eq!(secs(&mut b, 7), [1, 2, 4, 8, 16, 30, 30]);
        assert_eq!(b.peek(), Duration::from_secs(30));
        b.reset();
        assert_eq!(secs(&mut b, 3), [1, 2, 4]);
    }

    #[test]
    fn a_ceiling_below_the_first_wait_is_the_first_wait() {
        let mut b = Backoff::new(Duration::from_secs(5), Duration::from_secs(2));
        assert_eq!(secs(&mut b, 3), [5, 5, 5]);
        assert_eq!(b.ceiling(), Duration::from_secs(5));
    }
}
