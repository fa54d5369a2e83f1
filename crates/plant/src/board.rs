//! The measurement record every transport reads: each conveyor's last closed period, its alarms and
//! its totaliser. The service's clock posts a [`Reading`] when it closes a period (the same
//! [`Measurement`] it publishes over MQTT); the OPC UA and Modbus servers read it from here, so the
//! three transports carry one set of numbers.

use std::sync::{Arc, Mutex};

use chrono::{DateTime, Utc};

use super::Measurement;
use super::alarms::Alarm;
use super::totals::{Totals, TotalsStore};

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

struct Slot {
    name: String,
    latest: Mutex<Option<Reading>>,
    totals: Arc<Mutex<TotalsStore>>,
    /// Who reset the totaliser since the clock last looked (for its log and event).
    resets: Mutex<Vec<String>>,
}

/// The record of every conveyor of the service, in the site file's order.
pub struct Board {
    slots: Vec<Slot>,
    /// Bumped on every post: the OPC UA server waits on it.
    changed: tokio::sync::watch::Sender<u64>,
    /// Lines for the service's log from the servers' tasks (the clock writes them out).
    notes: Mutex<Vec<String>>,
}

/// Lines held for the log at most; beyond it they are counted, not kept.
const NOTES_HELD: usize = 256;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Board {
    /// A board for these conveyors (name, totals).
    pub fn new(conveyors: Vec<(String, Arc<Mutex<TotalsStore>>)>) -> Board {
        Board {
            slots: conveyors
                .into_iter()
                .map(|(name, totals)| Slot {
                    name,
                    latest: Mutex::new(None),
                    totals,
                    resets: Mutex::new(Vec::new()),
                })
                .collect(),
            changed: tokio::sync::watch::channel(0).0,
            notes: Mutex::new(Vec::new()),
        }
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
            .and_then(|s| lock(&s.latest).clone())
    }

    /// Posts a closed period.
    pub fn post(&self, conveyor: usize, reading: Reading) {
        if let Some(s) = self.slots.get(conveyor) {
            *lock(&s.latest) = Some(reading);
            self.changed.send_modify(|n| *n = n.wrapping_add(1));
        }
    }

    /// Wakes on every post.
    pub fn subscribe(&self) -> tokio::sync::watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// Resets the conveyor's shift totaliser and writes the totals file before returning, so a
    /// reset that was acknowledged survives a restart. `by` says who asked (for the log).
    pub fn reset_totalizer(&self, conveyor: usize, by: &str) -> Result<Totals, String> {
        let s = self
            .slots
            .get(conveyor)
            .ok_or_else(|| format!("no conveyor {conveyor}"))?;
        let mut totals = lock(&s.totals);
        totals.reset_shift();
        totals.save().map_err(|e| e.to_string())?;
        lock(&s.resets).push(by.to_owned());
        Ok(totals.totals.clone())
    }

    /// A line for the service's log (a refused client, a server error).
    pub fn tell(&self, line: String) {
        let mut notes = lock(&self.notes);
        if notes.len() < NOTES_HELD {
            notes.push(line);
        } else if notes.len() == NOTES_HELD {
            notes.push("… more lines like these were left out".into());
        }
    }

    /// The log lines since the last call.
    pub fn take_notes(&self) -> Vec<String> {
        std::mem::take(&mut *lock(&self.notes))
    }

    /// The resets since the last call (who asked for each).
    pub fn take_resets(&self, conveyor: usize) -> Vec<String> {
        self.slots
            .get(conveyor)
            .map(|s| std::mem::take(&mut *lock(&s.resets)))
            .unwrap_or_default()
    }
}
