//! The measurement record every transport reads: each conveyor's last closed period, its alarms and
//! its totaliser. A conveyor's task posts a [`Reading`] when it closes a period (the same
//! [`Measurement`] it publishes over MQTT); the OPC UA and Modbus servers read it from here, so the
//! three transports carry one set of numbers.

use chrono::{DateTime, Utc};
use tokio::sync::{mpsc, watch};

use crate::Measurement;
use crate::alarms::Alarm;
use crate::totals::{Totaliser, Totals, TotalsError};

/// One conveyor's last closed period.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    pub measurement: Measurement,
    /// The period's end (the values' source timestamp).
    pub end: DateTime<Utc>,
    /// The alarms raised after it.
    pub alarms: Vec<Alarm>,
    /// Periods this conveyor has closed since the start (1 for the first).
    pub period: u64,
}

/// A totaliser reset that could not be done.
#[derive(Debug, thiserror::Error)]
pub enum ResetError {
    #[error("no conveyor {0}")]
    NoConveyor(usize),
    #[error(transparent)]
    Totals(#[from] TotalsError),
}

#[derive(Debug)]
struct Slot {
    name: String,
    latest: watch::Sender<Option<Reading>>,
    totaliser: Totaliser,
    /// Who reset the totaliser, for the conveyor's task (its log line and event).
    resets: mpsc::UnboundedSender<String>,
}

/// The record of every conveyor of the service, in the site file's order.
#[derive(Debug, Default)]
pub struct Board {
    slots: Vec<Slot>,
}

impl Board {
    pub fn new() -> Board {
        Board::default()
    }

    /// Adds a conveyor; returns its index and where the resets of its totaliser are told (who asked
    /// for each).
    pub fn add(
        &mut self,
        name: &str,
        totaliser: Totaliser,
    ) -> (usize, mpsc::UnboundedReceiver<String>) {
        let (resets, told) = mpsc::unbounded_channel();
        self.slots.push(Slot {
            name: name.to_owned(),
            latest: watch::Sender::new(None),
            totaliser,
            resets,
        });
        (self.slots.len() - 1, told)
    }

    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    pub fn name(&self, conveyor: usize) -> &str {
        self.slots.get(conveyor).map_or("", |s| s.name.as_str())
    }

    /// The conveyor's last closed period (none before the first).
    pub fn latest(&self, conveyor: usize) -> Option<Reading> {
        self.slots
            .get(conveyor)
            .and_then(|s| s.latest.borrow().clone())
    }

    /// Posts a closed period.
    pub fn post(&self, conveyor: usize, reading: Reading) {
        if let Some(s) = self.slots.get(conveyor) {
            s.latest.send_replace(Some(reading));
        }
    }

    /// The conveyor's periods as they are posted (none for a conveyor the board does not hold).
    pub fn watch(&self, conveyor: usize) -> Option<watch::Receiver<Option<Reading>>> {
        self.slots.get(conveyor).map(|s| s.latest.subscribe())
    }

    /// Resets the conveyor's shift totaliser and writes the totals file before returning, so a
    /// reset that was acknowledged survives a restart. `by` says who asked (for the log).
    pub fn reset_totalizer(&self, conveyor: usize, by: &str) -> Result<Totals, ResetError> {
        let s = self
            .slots
            .get(conveyor)
            .ok_or(ResetError::NoConveyor(conveyor))?;
        let totals = s.totaliser.reset_shift()?;
        // A conveyor whose task has ended (the service stops) has no one left to tell.
        let _ = s.resets.send(by.to_owned());
        Ok(totals)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::totals::TotalsStore;

    #[test]
    fn a_reset_is_written_and_told_to_the_conveyor() {
        let dir = tempfile::tempdir().expect("tmp");
        let (store, _) = TotalsStore::open(dir.path(), "c1", &[]).expect("totals");
        let totaliser = Totaliser::new(store);
        totaliser.add(3.0, 4.8);
        let mut board = Board::new();
        let (i, mut told) = board.add("c1", totaliser.clone());
        let after = board.reset_totalizer(i, "an OPC UA user").expect("reset");
        assert_eq!((after.shift_total_t, after.total_t), (0.0, 4.8));
        assert_eq!(told.try_recv().ok().as_deref(), Some("an OPC UA user"));
        assert!(matches!(
            board.reset_totalizer(7, "x"),
            Err(ResetError::NoConveyor(7))
        ));
        assert_eq!(board.latest(i), None);
        let watched = board.watch(i).expect("c1");
        assert!(!watched.has_changed().expect("open"));
    }
}
