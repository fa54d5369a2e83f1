//! Totals that are never lost: a conveyor's master totaliser (never reset) and its shift totaliser,
//! in `STATE_DIR/<conveyor>.totals.json`, written beside and renamed into place (fsynced) every few
//! seconds and on stop, resumed on start. A file that cannot be read is moved aside
//! (`….corrupt-<time>`) and reported, never silently taken as zero.
//!
//! [`TotalsStore`] is the file and its figures; [`Totaliser`] shares one between the conveyor's task
//! (which adds the material), the clock's periods (which read it) and the OPC UA server (whose
//! `ResetTotalizer` resets it).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use chrono::{DateTime, Local, NaiveTime, TimeZone, Utc};
use serde::{Deserialize, Serialize};

use flowtwin_io::output::{OutputError, write_atomic};

/// The format tag of a totals file.
pub const TOTALS_FORMAT: &str = "flowtwin-totals/1";

#[derive(Debug, thiserror::Error)]
pub enum TotalsError {
    #[error("{}: cannot create the state directory: {source}", path.display())]
    Dir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot move the unreadable totals aside: {source}", path.display())]
    Aside {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The totals could not be written as JSON: the file on disk is left as it was.
    #[error("{}: cannot write the totals as JSON: {source}", path.display())]
    Serialise {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error(transparent)]
    Write(#[from] OutputError),
}

/// What a totals file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Totals {
    pub format: String,
    pub conveyor: String,
    pub total_m3: f64,
    pub total_t: f64,
    pub shift_total_m3: f64,
    pub shift_total_t: f64,
    /// When the current shift began (RFC 3339 UTC); `None` without shifts.
    pub shift_started: Option<String>,
    /// When the file was written (RFC 3339 UTC).
    pub updated: String,
    /// The last shifts closed, oldest first (at most [`SHIFTS_KEPT`]). Left out while empty, so a
    /// site without shifts writes what an older flowtwin reads.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub closed_shifts: Vec<ClosedShift>,
}

/// Shifts kept in the totals file after they closed.
pub const SHIFTS_KEPT: usize = 10;

/// A shift's totaliser as it stood when the shift closed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedShift {
    /// When it began and ended (RFC 3339 UTC).
    pub started: String,
    pub ended: String,
    pub total_m3: f64,
    pub total_t: f64,
}

impl Totals {
    fn zero(conveyor: &str) -> Totals {
        Totals {
            format: TOTALS_FORMAT.into(),
            conveyor: conveyor.into(),
            total_m3: 0.0,
            total_t: 0.0,
            shift_total_m3: 0.0,
            shift_total_t: 0.0,
            shift_started: None,
            updated: rfc3339(Utc::now()),
            closed_shifts: Vec::new(),
        }
    }
}

/// A conveyor's totals and their file.
#[derive(Debug)]
pub struct TotalsStore {
    path: PathBuf,
    pub totals: Totals,
    shifts: Vec<NaiveTime>,
    /// A shift that opening the file closed (the service was stopped across its end, or the file's
    /// shift began in the future), not yet told.
    closed_at_open: Option<(ClosedShift, ShiftEnd)>,
    /// Why the clock reading the file is doubted (it reads long before the file was written), not
    /// yet told.
    clock_doubt: Option<String>,
}

/// Why a shift closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShiftEnd {
    /// The next shift of the site began.
    NextShift,
    /// The file said it began later than now: the clock was ahead when it was written.
    BeganInTheFuture,
}

/// How far ahead (s) a shift's start may be of the clock reading the file before it is judged to
/// have begun in the future (clocks of one plant differ by less).
const FUTURE_SHIFT_S: i64 = 60;
/// A file written more than this (s) after the clock reading it: the clock is the likelier one to be
/// wrong (a box booted without its real-time clock, before NTP), not the file's.
const CLOCK_BEHIND_S: i64 = 24 * 3600;

/// What opening the totals found, besides them.
#[derive(Debug, Clone, PartialEq)]
pub enum Resumed {
    /// No file yet: totals start at 0.
    New,
    /// Resumed from the file, last written at this time.
    From(String),
    /// The file could not be used: moved to this path, totals start at 0.
    SetAside { path: PathBuf, reason: String },
}

/// RFC 3339 with milliseconds, UTC (`2026-12-16T17:44:44.123Z`).
pub fn rfc3339(t: DateTime<Utc>) -> String {
    t.to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

impl TotalsStore {
    /// The totals of `conveyor` in `state_dir`, created if missing; `shifts`: the local shift starts.
    pub fn open(
        state_dir: &Path,
        conveyor: &str,
        shifts: &[(u32, u32)],
    ) -> Result<(TotalsStore, Resumed), TotalsError> {
        std::fs::create_dir_all(state_dir).map_err(|source| TotalsError::Dir {
            path: state_dir.to_owned(),
            source,
        })?;
        let path = state_dir.join(format!("{conveyor}.totals.json"));
        let shifts = shifts
            .iter()
            .filter_map(|&(h, m)| NaiveTime::from_hms_opt(h, m, 0))
            .collect();
        let (totals, resumed) = match std::fs::read(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                (Totals::zero(conveyor), Resumed::New)
            }
            Err(e) => aside(&path, conveyor, format!("cannot read: {e}"))?,
            Ok(bytes) => match serde_json::from_slice::<Totals>(&bytes) {
                Ok(t) if t.format != TOTALS_FORMAT => aside(
                    &path,
                    conveyor,
                    format!("format `{}`, not {TOTALS_FORMAT}", t.format),
                )?,
                Ok(t) if t.conveyor != conveyor => aside(
                    &path,
                    conveyor,
                    format!("the totals of conveyor `{}`", t.conveyor),
                )?,
                Ok(t) => match implausible(&t) {
                    Some(why) => aside(&path, conveyor, why)?,
                    None => {
                        let when = t.updated.clone();
                        (t, Resumed::From(when))
                    }
                },
                Err(e) => aside(&path, conveyor, format!("not a totals file: {e}"))?,
            },
        };
        let mut store = TotalsStore {
            path,
            totals,
            shifts,
            closed_at_open: None,
            clock_doubt: None,
        };
        let now = Utc::now();
        store.closed_at_open = match store.close_future_shift(now) {
            Some(c) => Some((c, ShiftEnd::BeganInTheFuture)),
            None => store.roll_shift(now).map(|c| (c, ShiftEnd::NextShift)),
        };
        Ok((store, resumed))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Adds a period's material.
    pub fn add(&mut self, m3: f64, t: f64) {
        if m3.is_finite() && m3 > 0.0 {
            self.totals.total_m3 += m3;
            self.totals.shift_total_m3 += m3;
        }
        if t.is_finite() && t > 0.0 {
            self.totals.total_t += t;
            self.totals.shift_total_t += t;
        }
    }

    /// When the current shift began, as the file says.
    fn shift_started(&self) -> Option<DateTime<Utc>> {
        self.totals
            .shift_started
            .as_deref()
            .and_then(|s| DateTime::parse_from_rfc3339(s).ok())
            .map(|t| t.with_timezone(&Utc))
    }

    /// Starts a new shift when one began since the current one (the site's shift starts, local time).
    /// Returns the shift it closed (none for the first shift of a new file).
    pub fn roll_shift(&mut self, now: DateTime<Utc>) -> Option<ClosedShift> {
        let start = last_shift_start(&self.shifts, now)?;
        let current = self.shift_started();
        if current.is_some_and(|c| c >= start) {
            return None;
        }
        let closed = current.map(|c| self.close_shift(c, start));
        self.totals.shift_started = Some(rfc3339(start));
        if closed.is_none() && self.totals.shift_total_m3 > 0.0 {
            self.totals.shift_total_m3 = 0.0;
            self.totals.shift_total_t = 0.0;
        }
        closed
    }

    /// A shift the file says began after `now` (a clock that was ahead): closed now, and the shift
    /// of `now` begun (the site's last shift start, or now without shifts).
    fn close_future_shift(&mut self, now: DateTime<Utc>) -> Option<ClosedShift> {
        let began = self.shift_started()?;
        if (began - now).num_seconds() <= FUTURE_SHIFT_S {
            return None;
        }
        let written = DateTime::parse_from_rfc3339(&self.totals.updated)
            .ok()
            .map(|t| t.with_timezone(&Utc));
        if let Some(w) = written
            && (w - now).num_seconds() > CLOCK_BEHIND_S
        {
            self.clock_doubt = Some(format!(
                "the clock reads {}, {} h before the totals file was written ({}): it is likely \
                 wrong (no real-time clock, no NTP yet); the shift is kept",
                rfc3339(now),
                (w - now).num_hours(),
                self.totals.updated
            ));
            return None;
        }
        let closed = self.close_shift(began, now);
        let start = last_shift_start(&self.shifts, now).unwrap_or(now);
        self.totals.shift_started = Some(rfc3339(start));
        Some(closed)
    }

    /// Closes the shift that began at `began` at `ended`: kept in the file, its totaliser from 0.
    fn close_shift(&mut self, began: DateTime<Utc>, ended: DateTime<Utc>) -> ClosedShift {
        let closed = ClosedShift {
            started: rfc3339(began),
            ended: rfc3339(ended),
            total_m3: self.totals.shift_total_m3,
            total_t: self.totals.shift_total_t,
        };
        let kept = &mut self.totals.closed_shifts;
        kept.push(closed.clone());
        if kept.len() > SHIFTS_KEPT {
            kept.drain(..kept.len() - SHIFTS_KEPT);
        }
        self.totals.shift_total_m3 = 0.0;
        self.totals.shift_total_t = 0.0;
        closed
    }

    /// Resets the shift (job) totaliser now.
    pub fn reset_shift(&mut self) {
        self.totals.shift_total_m3 = 0.0;
        self.totals.shift_total_t = 0.0;
        self.totals.shift_started = Some(rfc3339(Utc::now()));
    }

    /// Writes the file (beside, fsynced, renamed into place).
    pub fn save(&mut self) -> Result<(), TotalsError> {
        let text = self.stamp()?;
        write_atomic(&self.path, text.as_bytes())?;
        Ok(())
    }

    /// The file's text now, stamped with the time. A failure leaves the file as it is: the totals are
    /// never replaced by less than themselves.
    fn stamp(&mut self) -> Result<String, TotalsError> {
        self.totals.updated = rfc3339(Utc::now());
        let mut text = serde_json::to_string_pretty(&self.totals).map_err(|source| {
            TotalsError::Serialise {
                path: self.path.clone(),
                source,
            }
        })?;
        text.push('\n');
        Ok(text)
    }
}

/// One conveyor's [`TotalsStore`], shared. Each write of the file is whole and the files land in the
/// order their figures were taken, so a reset that was acknowledged is never overwritten by older
/// figures.
#[derive(Debug, Clone)]
pub struct Totaliser(Arc<Shared>);

#[derive(Debug)]
struct Shared {
    store: Mutex<TotalsStore>,
    /// Held from taking the figures to the file's rename: one writer at a time.
    file: Mutex<()>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic elsewhere while holding it leaves figures that are still whole numbers.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Totaliser {
    pub fn new(store: TotalsStore) -> Totaliser {
        Totaliser(Arc::new(Shared {
            store: Mutex::new(store),
            file: Mutex::new(()),
        }))
    }

    /// Adds material (m³, t).
    pub fn add(&self, m3: f64, t: f64) {
        lock(&self.0.store).add(m3, t);
    }

    /// The figures now.
    pub fn totals(&self) -> Totals {
        lock(&self.0.store).totals.clone()
    }

    pub fn path(&self) -> PathBuf {
        lock(&self.0.store).path.clone()
    }

    /// [`TotalsStore::roll_shift`].
    pub fn roll_shift(&self, now: DateTime<Utc>) -> Option<ClosedShift> {
        lock(&self.0.store).roll_shift(now)
    }

    /// The shift opening the file closed, once.
    pub fn take_closed_at_open(&self) -> Option<(ClosedShift, ShiftEnd)> {
        lock(&self.0.store).closed_at_open.take()
    }

    /// Why opening the file doubted the clock, once.
    pub fn take_clock_doubt(&self) -> Option<String> {
        lock(&self.0.store).clock_doubt.take()
    }

    /// Writes the file; the figures may go on changing while it is written.
    pub fn save(&self) -> Result<(), TotalsError> {
        self.write(|_| {}).map(|_| ())
    }

    /// Resets the shift totaliser and writes the file before returning: a reset that was
    /// acknowledged survives a restart.
    pub fn reset_shift(&self) -> Result<Totals, TotalsError> {
        self.write(TotalsStore::reset_shift)
    }

    fn write(&self, change: impl FnOnce(&mut TotalsStore)) -> Result<Totals, TotalsError> {
        let _file = lock(&self.0.file);
        let (path, text, totals) = {
            let mut store = lock(&self.0.store);
            change(&mut store);
            let text = store.stamp()?;
            (store.path.clone(), text, store.totals.clone())
        };
        write_atomic(&path, text.as_bytes())?;
        Ok(totals)
    }
}

/// The most a total may hold (m³ or t): a thousand years of the largest conveyors (100 000 t/h) stay
/// below it; more is a corrupt file, not material.
pub const MAX_TOTAL: f64 = 1e12;

/// Why figures read from a file cannot be totals: one that is not a number from 0 to
/// [`MAX_TOTAL`], or a shift's that is more than the total it is part of.
fn implausible(t: &Totals) -> Option<String> {
    let figures = [
        ("total_m3", t.total_m3),
        ("total_t", t.total_t),
        ("shift_total_m3", t.shift_total_m3),
        ("shift_total_t", t.shift_total_t),
    ];
    if let Some((k, v)) = figures
        .iter()
        .find(|(_, v)| !(v.is_finite() && (0.0..=MAX_TOTAL).contains(v)))
    {
        return Some(format!(
            "{k} = {v:?}: not a total (a number from 0 to {MAX_TOTAL:e})"
        ));
    }
    for (unit, shift, total) in [
        ("m3", t.shift_total_m3, t.total_m3),
        ("t", t.shift_total_t, t.total_t),
    ] {
        // Both grow by the same amounts and the shift's restarts at 0: never above the total.
        if shift > total {
            return Some(format!(
                "shift_total_{unit} = {shift:?} is more than total_{unit} = {total:?}, which it is part of"
            ));
        }
    }
    None
}

/// Moves an unusable totals file aside and starts from zero.
fn aside(path: &Path, conveyor: &str, reason: String) -> Result<(Totals, Resumed), TotalsError> {
    let stamp = Utc::now().format("%Y%m%dT%H%M%SZ");
    let to = path.with_file_name(format!(
        "{}.corrupt-{stamp}",
        path.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    ));
    std::fs::rename(path, &to).map_err(|source| TotalsError::Aside {
        path: path.to_owned(),
        source,
    })?;
    Ok((
        Totals::zero(conveyor),
        Resumed::SetAside { path: to, reason },
    ))
}

/// The latest shift start at or before `now` (local time of day), as UTC.
fn last_shift_start(shifts: &[NaiveTime], now: DateTime<Utc>) -> Option<DateTime<Utc>> {
    let local = now.with_timezone(&Local);
    let mut best: Option<DateTime<Utc>> = None;
    for day in [
        local.date_naive(),
        local.date_naive() - chrono::Days::new(1),
    ] {
        for s in shifts {
            if let Some(t) = Local.from_local_datetime(&day.and_time(*s)).earliest() {
                let t = t.with_timezone(&Utc);
                if t <= now && best.is_none_or(|b| t > b) {
                    best = Some(t);
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn totals_survive_a_restart_and_a_corrupt_file_is_kept_aside() {
        let dir = tempfile::tempdir().expect("tmp");
        let (mut s, r) = TotalsStore::open(dir.path(), "c1", &[]).expect("open");
        assert_eq!(r, Resumed::New);
        s.add(1.5, 2.4);
        s.add(f64::NAN, -1.0);
        s.save().expect("save");
        let (s2, r2) = TotalsStore::open(dir.path(), "c1", &[]).expect("reopen");
        assert!(matches!(r2, Resumed::From(_)));
        assert_eq!((s2.totals.total_m3, s2.totals.total_t), (1.5, 2.4));
        assert_eq!(s2.totals.shift_total_m3, 1.5);
        // No temporary file is left beside it.
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .expect("dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["c1.totals.json".to_string()]);

        std::fs::write(s2.path(), b"{\"format\": \"flowtwin-tot").expect("corrupt");
        let (s3, r3) = TotalsStore::open(dir.path(), "c1", &[]).expect("aside");
        let Resumed::SetAside { path, reason } = r3 else {
            panic!("not set aside: {r3:?}");
        };
        assert!(reason.contains("not a totals file"), "{reason}");
        assert_eq!(
            std::fs::read(&path).expect("kept"),
            b"{\"format\": \"flowtwin-tot"
        );
        assert_eq!(s3.totals.total_m3, 0.0);
        // Another conveyor's file is not taken either.
        let (mut other, _) = TotalsStore::open(dir.path(), "c2", &[]).expect("c2");
        other.add(1.0, 1.0);
        other.save().expect("save");
        std::fs::copy(other.path(), dir.path().join("c3.totals.json")).expect("copy");
        let (_, r4) = TotalsStore::open(dir.path(), "c3", &[]).expect("c3");
        assert!(matches!(r4, Resumed::SetAside { .. }), "{r4:?}");
    }

    #[test]
    fn absurd_totals_are_set_aside_as_corrupt() {
        let dir = tempfile::tempdir().expect("tmp");
        let (mut s, _) = TotalsStore::open(dir.path(), "c1", &[]).expect("open");
        s.add(2.0, 3.2);
        s.save().expect("save");
        let good = std::fs::read_to_string(s.path()).expect("file");
        for (from, to, why) in [
            (
                "\"total_m3\": 2.0",
                "\"total_m3\": 1e308",
                "total_m3 = 1e308: not a total",
            ),
            (
                "\"total_t\": 3.2",
                "\"total_t\": -3.2",
                "total_t = -3.2: not a total",
            ),
            (
                "\"shift_total_m3\": 2.0",
                "\"shift_total_m3\": 2.5",
                "shift_total_m3 = 2.5 is more than total_m3 = 2.0",
            ),
            (
                "\"shift_total_t\": 3.2",
                "\"shift_total_t\": 4.0",
                "shift_total_t = 4.0 is more than total_t = 3.2",
            ),
        ] {
            let bad = good.replacen(from, to, 1);
            assert_ne!(bad, good, "{from}");
            std::fs::write(s.path(), &bad).expect("write");
            let (opened, r) = TotalsStore::open(dir.path(), "c1", &[]).expect("aside");
            let Resumed::SetAside { path, reason } = r else {
                panic!("{to}: not set aside: {r:?}");
            };
            assert!(reason.contains(why), "{reason}");
            assert_eq!(std::fs::read_to_string(&path).expect("kept"), bad);
            assert_eq!(opened.totals.total_m3, 0.0);
            std::fs::remove_file(&path).expect("rm");
        }
        // The file as written is taken.
        std::fs::write(s.path(), &good).expect("write");
        let (opened, r) = TotalsStore::open(dir.path(), "c1", &[]).expect("good");
        assert!(matches!(r, Resumed::From(_)), "{r:?}");
        assert_eq!(
            (opened.totals.total_m3, opened.totals.shift_total_t),
            (2.0, 3.2)
        );
    }

    #[test]
    fn a_shared_reset_is_on_disk_when_it_returns_and_later_material_follows() {
        let dir = tempfile::tempdir().expect("tmp");
        let (store, _) = TotalsStore::open(dir.path(), "c1", &[]).expect("open");
        let shared = Totaliser::new(store);
        let other = shared.clone();
        shared.add(2.0, 3.2);
        let after = other.reset_shift().expect("reset");
        assert_eq!((after.shift_total_m3, after.total_m3), (0.0, 2.0));
        let on_disk: Totals =
            serde_json::from_slice(&std::fs::read(shared.path()).expect("file")).expect("json");
        assert_eq!((on_disk.shift_total_m3, on_disk.total_m3), (0.0, 2.0));
        shared.add(0.5, 0.8);
        shared.save().expect("save");
        let (resumed, _) = TotalsStore::open(dir.path(), "c1", &[]).expect("reopen");
        assert_eq!(
            (resumed.totals.shift_total_m3, resumed.totals.total_m3),
            (0.5, 2.5)
        );
    }

    #[test]
    fn a_shift_start_resets_the_shift_totaliser_once() {
        let dir = tempfile::tempdir().expect("tmp");
        let (mut s, _) = TotalsStore::open(dir.path(), "c1", &[(6, 0), (18, 0)]).expect("open");
        let started = s.totals.shift_started.clone().expect("a shift");
        s.add(2.0, 3.2);
        // The same shift: nothing happens.
        assert_eq!(s.roll_shift(Utc::now()), None);
        assert_eq!(s.totals.shift_total_m3, 2.0);
        // 12 h and a minute later another shift has begun.
        let later = Utc::now() + chrono::Duration::hours(12) + chrono::Duration::minutes(1);
        let closed = s.roll_shift(later).expect("the shift closed");
        assert_eq!((closed.total_m3, closed.total_t), (2.0, 3.2));
        assert_eq!(closed.started, started);
        assert_eq!(Some(&closed.ended), s.totals.shift_started.as_ref());
        assert_eq!((s.totals.shift_total_m3, s.totals.total_m3), (0.0, 2.0));
        assert_ne!(s.totals.shift_started.as_deref(), Some(started.as_str()));
        assert_eq!(s.roll_shift(later), None);
        // The closed shifts are kept, the last ten of them.
        for k in 1..=12 {
            s.add(k as f64, 0.0);
            s.roll_shift(later + chrono::Duration::hours(12 * k))
                .expect("closed");
        }
        let kept = s.totals.closed_shifts.clone();
        assert_eq!(kept.len(), SHIFTS_KEPT);
        assert_eq!(kept.last().map(|c| c.total_m3), Some(12.0));
        assert_eq!(kept.first().map(|c| c.total_m3), Some(3.0));
        s.save().expect("save");
        // Read back today, the file's shift (days ahead) is closed as one that began in the future.
        let (again, _) = TotalsStore::open(dir.path(), "c1", &[(6, 0), (18, 0)]).expect("reopen");
        let read = &again.totals.closed_shifts;
        assert_eq!(&read[..SHIFTS_KEPT - 1], &kept[1..]);
        assert_eq!(read.len(), SHIFTS_KEPT);
    }

    #[test]
    fn a_shift_that_began_in_the_future_is_closed_at_the_start() {
        let dir = tempfile::tempdir().expect("tmp");
        let (mut s, _) = TotalsStore::open(dir.path(), "c1", &[(6, 0), (18, 0)]).expect("open");
        s.add(2.0, 3.2);
        // Written by a box whose clock was two hours ahead.
        let ahead = Utc::now() + chrono::Duration::hours(2);
        s.totals.shift_started = Some(rfc3339(ahead));
        s.save().expect("save");
        let (opened, _) = TotalsStore::open(dir.path(), "c1", &[(6, 0), (18, 0)]).expect("reopen");
        let shared = Totaliser::new(opened);
        let (closed, why) = shared.take_closed_at_open().expect("closed at the start");
        assert_eq!(why, ShiftEnd::BeganInTheFuture);
        assert_eq!(
            (closed.started.as_str(), closed.total_m3),
            (rfc3339(ahead).as_str(), 2.0)
        );
        let t = shared.totals();
        assert_eq!((t.shift_total_m3, t.total_m3), (0.0, 2.0));
        let began = DateTime::parse_from_rfc3339(t.shift_started.as_deref().expect("a shift"))
            .expect("time");
        assert!(began.with_timezone(&Utc) <= Utc::now(), "{began}");
        assert_eq!(shared.take_closed_at_open(), None, "told once");
        // The next shift start is not skipped.
        let later = Utc::now() + chrono::Duration::hours(12) + chrono::Duration::minutes(1);
        assert!(shared.roll_shift(later).is_some());
    }

    #[test]
    fn a_clock_far_behind_the_file_is_doubted_and_the_shift_kept() {
        let dir = tempfile::tempdir().expect("tmp");
        let (mut s, _) = TotalsStore::open(dir.path(), "c1", &[(6, 0), (18, 0)]).expect("open");
        s.add(2.0, 3.2);
        s.save().expect("save");
        // The same file read by a box that booted in 2020 (no real-time clock, no NTP yet): its
        // shift and its write both lie years ahead of that clock.
        let mut store = TotalsStore {
            path: s.path().to_owned(),
            totals: s.totals.clone(),
            shifts: Vec::new(),
            closed_at_open: None,
            clock_doubt: None,
        };
        let boot = DateTime::parse_from_rfc3339("2020-01-01T00:00:00Z")
            .expect("time")
            .with_timezone(&Utc);
        assert_eq!(store.close_future_shift(boot), None);
        assert_eq!(store.totals.shift_total_m3, 2.0, "the shift is kept");
        assert!(
            store
                .clock_doubt
                .as_deref()
                .is_some_and(|d| d.contains("likely wrong")),
            "{:?}",
            store.clock_doubt
        );
        // Without shifts and with none closed the file is what an older flowtwin reads.
        assert!(
            !serde_json::to_string(&Totals::zero("c1"))
                .expect("json")
                .contains("closed_shifts")
        );
    }
}
