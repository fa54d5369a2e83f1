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
        }
    }
}

/// A conveyor's totals and their file.
#[derive(Debug)]
pub struct TotalsStore {
    path: PathBuf,
    pub totals: Totals,
    shifts: Vec<NaiveTime>,
}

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
                Ok(t)
                    if ![t.total_m3, t.total_t, t.shift_total_m3, t.shift_total_t]
                        .iter()
                        .all(|v| v.is_finite() && *v >= 0.0) =>
                {
                    aside(&path, conveyor, "a total that is not a number ≥ 0".into())?
                }
                Ok(t) => {
                    let when = t.updated.clone();
                    (t, Resumed::From(when))
                }
                Err(e) => aside(&path, conveyor, format!("not a totals file: {e}"))?,
            },
        };
        let mut store = TotalsStore {
            path,
            totals,
            shifts,
        };
        store.roll_shift(Utc::now());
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

    /// Starts a new shift when one began since the current one (the site's shift starts, local time).
    /// Returns whether it did.
    pub fn roll_shift(&mut self, now: DateTime<Utc>) -> bool {
        let Some(start) = last_shift_start(&self.shifts, now) else {
            return false;
        };
        let current = self
            .totals
            .shift_started
            .as_deref()
            .and_then(|s| DateTime::parse_from_rfc3339(s).ok())
            .map(|t| t.with_timezone(&Utc));
        if current.is_some_and(|c| c >= start) {
            return false;
        }
        let rolled = current.is_some();
        self.totals.shift_started = Some(rfc3339(start));
        if rolled || self.totals.shift_total_m3 > 0.0 {
            self.totals.shift_total_m3 = 0.0;
            self.totals.shift_total_t = 0.0;
        }
        rolled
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
    pub fn roll_shift(&self, now: DateTime<Utc>) -> bool {
        lock(&self.0.store).roll_shift(now)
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
        assert!(!s.roll_shift(Utc::now()));
        assert_eq!(s.totals.shift_total_m3, 2.0);
        // 12 h and a minute later another shift has begun.
        let later = Utc::now() + chrono::Duration::hours(12) + chrono::Duration::minutes(1);
        assert!(s.roll_shift(later));
        assert_eq!((s.totals.shift_total_m3, s.totals.total_m3), (0.0, 2.0));
        assert_ne!(s.totals.shift_started.as_deref(), Some(started.as_str()));
        assert!(!s.roll_shift(later));
    }
}
