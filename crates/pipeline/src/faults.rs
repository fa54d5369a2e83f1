//! How the faults of a plant's input become warnings: per-frame checks (timing, speed, image content)
//! and [`Episodes`], which tell a fault when it starts, keep quiet while it lasts and sum it up when it
//! ends, so that a long fault (a camera staring at a white wall for an hour) is a few lines, not a flood.

use std::collections::BTreeMap;

use flowtwin_core::image::preprocess::{RoiView, luma};
use flowtwin_core::image::prune::Skeleton;
use flowtwin_io::InputFault;
use flowtwin_io::export::FrameStatus;

/// The kinds of fault (and of notable state) a frame can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) enum Kind {
    /// The image could not be read or decoded (missing, zero-byte, truncated, garbage).
    Unreadable,
    /// The image has another size than the sequence's frames.
    OtherSize,
    /// Another pixel layout (gray among RGB) or file format than the sequence's frames; processed.
    OtherLayout,
    /// The calibration's ROI does not fit the frame.
    Roi,
    /// Most of the ROI is above the threshold (overexposed, a flash, the lens cap off in sunlight).
    Saturated,
    /// No laser line was found.
    NoLine,
    /// Bright specks above the line were taken for it.
    Dust,
    /// The image stage failed on the frame (a bug; the panic was caught).
    StageFailed,
    /// Timestamp or speed not a finite number.
    NonFinite,
    /// The timestamp is before the previous frame's.
    TimeBackwards,
    /// The timestamp equals the previous frame's.
    TimeRepeated,
    /// Much more time than one frame interval since the previous frame.
    Gap,
    /// The belt runs backwards.
    NegativeSpeed,
    /// The belt stands still (not a fault: told when it starts and ends).
    Stopped,
    /// The timestamps were taken on a new base after a jump of the clock.
    Resync,
}

impl Kind {
    /// What a run of frames with this kind had, for the summary line.
    fn summary(self) -> &'static str {
        match self {
            Kind::Unreadable => "could not be read and were skipped",
            Kind::OtherSize => "had another size than the sequence and were skipped",
            Kind::OtherLayout => "had another pixel layout or file format (processed)",
            Kind::Roi => "did not hold the ROI and were skipped",
            Kind::Saturated => "were saturated (no rows)",
            Kind::NoLine => "showed no laser line (no rows)",
            Kind::Dust => "had dust specks taken for the laser line",
            Kind::StageFailed => "failed in the image stage and were skipped",
            Kind::NonFinite => "had a timestamp or speed that is not a number (no rows)",
            Kind::TimeBackwards => "went back in time (no rows)",
            Kind::TimeRepeated => "repeated the previous timestamp (no rows)",
            Kind::Gap => "came after a gap in time",
            Kind::NegativeSpeed => "had a negative belt speed (no rows)",
            Kind::Stopped => "had the belt standing still (no rows, no volume)",
            Kind::Resync => "were timed on a new base after a jump of the clock",
        }
    }
}

impl From<InputFault> for Kind {
    fn from(f: InputFault) -> Kind {
        match f {
            InputFault::Unreadable => Kind::Unreadable,
            InputFault::OtherSize => Kind::OtherSize,
            InputFault::OtherLayout => Kind::OtherLayout,
        }
    }
}

/// What a frame's faults make of it (the `status` column of `--metrics`): skipped before refused, refused
/// before an image without a line; faults that leave the frame measured (a gap, dust, another layout)
/// leave it `ok`.
pub(crate) fn frame_status(faults: &[(Kind, String)]) -> FrameStatus {
    let status = |kind: Kind| match kind {
        Kind::Unreadable => Some((0, FrameStatus::Skipped("unreadable"))),
        Kind::OtherSize => Some((0, FrameStatus::Skipped("other size"))),
        Kind::Roi => Some((0, FrameStatus::Skipped("ROI outside the frame"))),
        Kind::StageFailed => Some((0, FrameStatus::Skipped("image stage failed"))),
        Kind::NonFinite => Some((1, FrameStatus::Rejected("not a number"))),
        Kind::TimeBackwards => Some((1, FrameStatus::Rejected("back in time"))),
        Kind::TimeRepeated => Some((1, FrameStatus::Rejected("repeated timestamp"))),
        Kind::NegativeSpeed => Some((1, FrameStatus::Rejected("negative speed"))),
        Kind::Saturated => Some((2, FrameStatus::Saturated)),
        Kind::NoLine => Some((3, FrameStatus::NoLine)),
        Kind::Stopped => Some((4, FrameStatus::Stopped)),
        Kind::OtherLayout | Kind::Dust | Kind::Gap | Kind::Resync => None,
    };
    faults
        .iter()
        .filter_map(|(kind, _)| status(*kind))
        .min_by_key(|(rank, _)| *rank)
        .map_or(FrameStatus::Ok, |(_, s)| s)
}

/// Frames of an episode told in full before the rest are only counted.
const TOLD_PER_EPISODE: usize = 3;

#[derive(Debug, Clone)]
struct Episode {
    first: u64,
    last: u64,
    frames: u64,
}

/// Open episodes by kind. Feed every frame's faults, in frame order, to [`Episodes::frame`].
#[derive(Debug, Default)]
pub(crate) struct Episodes {
    open: BTreeMap<Kind, Episode>,
}

impl Episodes {
    /// Frame `k` had `faults` (kind, message). Returns the lines to show for it: the summaries of the
    /// episodes that ended before it, then the messages of the faults still being told in full.
    pub fn frame(&mut self, k: u64, faults: Vec<(Kind, String)>) -> Vec<String> {
        let mut out = Vec::new();
        let ended: Vec<Kind> = self
            .open
            .keys()
            .copied()
            .filter(|kind| !faults.iter().any(|(f, _)| f == kind))
            .collect();
        for kind in ended {
            if let Some(e) = self.open.remove(&kind) {
                out.extend(summary(kind, &e));
            }
        }
        for (kind, msg) in faults {
            let e = self.open.entry(kind).or_insert(Episode {
                first: k,
                last: k,
                frames: 0,
            });
            e.last = k;
            e.frames += 1;
            if e.frames as usize <= TOLD_PER_EPISODE {
                out.push(msg);
            } else if e.frames as usize == TOLD_PER_EPISODE + 1 {
                out.push(format!(
                    "frame {k}: the same again; further frames that {} are counted and summed up when it ends",
                    kind.summary()
                ));
            }
        }
        out
    }

    /// The summaries of the episodes still open at the end of the stream.
    pub fn finish(&mut self) -> Vec<String> {
        std::mem::take(&mut self.open)
            .into_iter()
            .filter_map(|(kind, e)| summary(kind, &e))
            .collect()
    }
}

/// `frames 10–99: 90 frames showed no laser line`, for episodes longer than one frame (or any
/// `Stopped` one: the belt moving again is worth a line).
fn summary(kind: Kind, e: &Episode) -> Option<String> {
    (e.frames > 1 || kind == Kind::Stopped).then(|| {
        if e.first == e.last {
            format!("frame {}: 1 frame {}", e.first, kind.summary())
        } else {
            format!(
                "frames {}–{}: {} frames {}",
                e.first,
                e.last,
                e.frames,
                kind.summary()
            )
        }
    })
}

/// Checks each frame's timestamp and speed against the last frame the belt travel accepted, and keeps
/// the time going over a jump of the clock: a lone absurd timestamp is refused and forgotten, and when
/// the timestamps start over (a video's presentation time reset, a camera's clock set) the frames
/// after the jump are taken on the new base once [`RESYNC_FRAMES`] of them agree (warned once).
#[derive(Debug, Clone, Default)]
pub(crate) struct TimeCheck {
    /// The last timestamp the belt travel accepted (on the corrected base).
    last_t: Option<f64>,
    /// The last finite timestamp of any frame on the corrected base (gaps are judged from it: a frame
    /// refused for its speed still took its place in time).
    last_seen_t: Option<f64>,
    /// The nominal frame interval, when the input states it (a frame rate).
    nominal_s: Option<f64>,
    /// Recent positive intervals, for the nominal interval when it is not stated.
    recent: Vec<f64>,
    /// Frames refused for their time since the last accepted one: they took their place in time, so
    /// the next interval may be that much longer without being a gap.
    refused: usize,
    /// Added to every raw timestamp: the correction of the clock jumps so far.
    offset: f64,
    /// A run of frames after a jump that agree with each other: (first frame, its raw time, the last
    /// raw time, how many).
    candidate: Option<(usize, f64, f64, usize)>,
}

/// A gap: more than this many nominal frame intervals between two frames.
const GAP_FACTOR: f64 = 1.5;
/// Intervals needed before a gap can be judged when no frame rate is stated.
const MIN_INTERVALS: usize = 4;
const RECENT: usize = 15;
/// A timestamp this far (s) past the previous one is a jump of the clock, not a pause of the camera.
const MAX_FORWARD_S: f64 = 600.0;
/// Frames on a new time base that must agree before the time goes on from them.
const RESYNC_FRAMES: usize = 3;

/// What the time check found.
#[derive(Debug, Clone, Default)]
pub(crate) struct TimeVerdict {
    pub faults: Vec<(Kind, String)>,
    /// The frame gets no rows: the belt travel must not see it.
    pub rejected: bool,
    /// The frame's time on the corrected base (its timestamp, unless the clock jumped before).
    pub t: f64,
}

impl TimeCheck {
    /// `fps`: the input's frame rate when it states one.
    pub fn new(fps: Option<f64>) -> TimeCheck {
        TimeCheck {
            nominal_s: fps.filter(|f| f.is_finite() && *f > 0.0).map(|f| 1.0 / f),
            ..Default::default()
        }
    }

    fn nominal(&self) -> Option<f64> {
        if self.nominal_s.is_some() {
            return self.nominal_s;
        }
        if self.recent.len() < MIN_INTERVALS {
            return None;
        }
        let mut v = self.recent.clone();
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    }

    /// The longest interval between two frames that continue one another.
    fn continuing_s(&self) -> f64 {
        self.nominal().map_or(1.0, |n| (10.0 * n).max(0.5))
    }

    /// Frame `k` with raw timestamp `raw_t` s, belt at `v` m/s.
    pub fn check(&mut self, k: usize, raw_t: f64, v: f64) -> TimeVerdict {
        let mut out = TimeVerdict {
            t: raw_t + self.offset,
            ..Default::default()
        };
        if !raw_t.is_finite() || !v.is_finite() {
            self.refused += 1;
            out.faults.push((
                Kind::NonFinite,
                format!(
                    "frame {k}: timestamp {raw_t} s or belt speed {v} m/s is not a number: no rows"
                ),
            ));
            out.rejected = true;
            return out;
        }
        if let Some(jump) = self.after_jump(k, raw_t, &mut out) {
            return jump;
        }
        let t = out.t;
        let seen_dt = self.last_seen_t.map(|p| t - p);
        if self.last_seen_t.is_none_or(|p| t > p) {
            self.last_seen_t = Some(t);
        }
        if v < 0.0 {
            out.faults.push((
                Kind::NegativeSpeed,
                format!(
                    "frame {k}: negative belt speed {v} m/s (the belt runs backwards): no rows added"
                ),
            ));
            out.rejected = true;
            return out;
        }
        if let Some(prev) = self.last_t {
            let dt = t - prev;
            if self.refuse_interval(k, raw_t, prev, dt, &mut out) {
                return out;
            }
            self.note_gap(k, v, seen_dt.filter(|d| *d > 0.0).unwrap_or(dt), &mut out);
            self.learn_interval(dt);
        }
        self.refused = 0;
        if v == 0.0 {
            out.faults.push((
                Kind::Stopped,
                format!(
                    "frame {k}: the belt stands still (speed 0 m/s): no rows and no volume until it moves"
                ),
            ));
        }
        self.last_t = Some(t);
        out
    }

    /// Refuses an interval `dt` from the previous frame's time `prev` that goes back, jumps far ahead
    /// (perhaps the clock: the next frames tell) or is 0 (`true`, the fault in `out`).
    fn refuse_interval(
        &mut self,
        k: usize,
        raw_t: f64,
        prev: f64,
        dt: f64,
        out: &mut TimeVerdict,
    ) -> bool {
        if !(0.0..=MAX_FORWARD_S).contains(&dt) {
            self.candidate = Some((k, raw_t, raw_t, 1));
            self.refused += 1;
            let what = if dt < 0.0 {
                format!("is {:.6} s before the previous frame's {prev} s", -dt)
            } else {
                format!("is {dt:.0} s after the previous frame's {prev} s (a jump of the clock?)")
            };
            out.faults.push((
                Kind::TimeBackwards,
                format!("frame {k}: timestamp {raw_t} s {what}: no rows added"),
            ));
            out.rejected = true;
            return true;
        }
        if dt == 0.0 {
            out.faults.push((
                Kind::TimeRepeated,
                format!(
                    "frame {k}: timestamp {raw_t} s repeats the previous frame's: no belt travel, no row"
                ),
            ));
            // Its true time is unknown: the next interval may hold it.
            self.refused += 1;
            out.rejected = true;
            return true;
        }
        false
    }

    /// A gap of `dt` s since the previous frame seen, longer than the nominal interval allows (the
    /// refused frames since the last accepted one each allow one more interval), as a fault in `out`.
    fn note_gap(&self, k: usize, v: f64, dt: f64, out: &mut TimeVerdict) {
        let allowed = (1 + self.refused) as f64;
        let Some(nom) = self.nominal() else {
            return;
        };
        if dt <= GAP_FACTOR * nom * allowed {
            return;
        }
        let missing = ((dt / nom).round() as i64 - 1).max(1);
        out.faults.push((
            Kind::Gap,
            format!(
                "frame {k}: a gap of {dt:.4} s since the previous frame ({:.1} frame intervals, about {missing} frame{} missing): \
                 the belt moved {:.0} mm",
                dt / nom,
                if missing == 1 { "" } else { "s" },
                1000.0 * v * dt
            ),
        ));
    }

    /// Learns the frame interval from `dt` while no interval is given: gaps do not teach it, only
    /// intervals near the current estimate do.
    fn learn_interval(&mut self, dt: f64) {
        if self.nominal_s.is_some() {
            return;
        }
        let typical = self.nominal().is_none_or(|n| dt <= GAP_FACTOR * n);
        if typical {
            if self.recent.len() == RECENT {
                self.recent.remove(0);
            }
            self.recent.push(dt);
        }
    }

    /// After a jump: a frame that continues the old base ends the suspicion (the jump was one odd
    /// timestamp), one that continues the frames after the jump counts towards taking their base. Returns
    /// the verdict when the frame is refused.
    fn after_jump(&mut self, k: usize, raw_t: f64, out: &mut TimeVerdict) -> Option<TimeVerdict> {
        let (first_k, first_raw, last_raw, n) = self.candidate?;
        let limit = self.continuing_s();
        let on_old = self
            .last_t
            .is_some_and(|p| out.t > p && out.t - p <= limit * (2 + self.refused) as f64);
        if on_old {
            self.candidate = None;
            return None;
        }
        let on_new = raw_t > last_raw && raw_t - last_raw <= limit;
        if !on_new {
            // Another jump: the run starts again here.
            self.candidate = Some((k, raw_t, raw_t, 1));
        } else if n + 1 >= RESYNC_FRAMES {
            // The clock was set: time goes on from the last accepted frame, one interval later.
            let prev = self.last_t.unwrap_or(first_raw);
            let step = self.nominal().unwrap_or(raw_t - last_raw);
            let old_offset = self.offset;
            self.offset = prev + step - first_raw;
            self.candidate = None;
            self.refused = 0;
            self.last_seen_t = Some(prev);
            out.t = raw_t + self.offset;
            out.faults.push((
                Kind::Resync,
                format!(
                    "frame {k}: the timestamps jumped by {:.3} s at frame {first_k} and went on from there: \
                     taken as a reset of the clock, time goes on from the last good frame (frames {first_k}–{} had no rows)",
                    first_raw + old_offset - prev,
                    k - 1
                ),
            ));
            return None;
        } else {
            self.candidate = Some((first_k, first_raw, raw_t, n + 1));
        }
        self.refused += 1;
        out.faults.push((
            Kind::TimeBackwards,
            format!(
                "frame {k}: timestamp {raw_t} s does not follow the last good frame's: no rows added"
            ),
        ));
        out.rejected = true;
        Some(std::mem::take(out))
    }
}

/// Rows and columns between the samples of [`bright_share`].
const SAMPLE_STEP: usize = 4;
/// A frame with more than this share of its ROI above the threshold is saturated: far more than a
/// laser stripe with dust and reflections lights (docs/method.md, "Preprocessing").
pub(crate) const SATURATED_SHARE: f64 = 0.25;

/// A frame whose background level ([`flowtwin_core::image::threshold::FrameThreshold::background`])
/// is this bright is overexposed: the threshold above it leaves no room for a line.
pub(crate) const SATURATED_BACKGROUND: u8 = 240;

/// The share of the ROI's pixels whose gray value is above `threshold`, on a sparse grid.
pub(crate) fn bright_share(view: &RoiView, threshold: u8) -> f64 {
    let (w, h, c) = (view.width(), view.height(), view.channels());
    let (mut bright, mut total) = (0usize, 0usize);
    for y in (0..h).step_by(SAMPLE_STEP) {
        let row = view.row(y);
        for x in (0..w).step_by(SAMPLE_STEP) {
            let g = if c == 1 {
                row[x]
            } else {
                luma(row[3 * x], row[3 * x + 1], row[3 * x + 2])
            };
            bright += usize::from(g > threshold);
            total += 1;
        }
    }
    if total == 0 {
        0.0
    } else {
        bright as f64 / total as f64
    }
}

/// Widest run of skeleton columns that counts as a speck.
const SPECK_MAX_WIDTH: usize = 16;
/// How far (px) a speck lies above the line on both sides of it.
const SPECK_MIN_RISE: i32 = 8;
/// Rows between neighbouring columns of one continuous piece of line.
const CONTINUOUS_PX: i32 = 2;
/// Specks in one frame from which the frame is called dusty: above what a few motes a frame leave on
/// most frames, below what a dusty optic leaves (docs/method.md, "The small-piece filter").
pub(crate) const DUSTY_SPECKS: usize = 8;

/// Counts the bright specks pruning took for the laser line: short pieces of the pruned skeleton that
/// lie well above the line on both sides (pruning keeps the topmost pixel of each column, so a dust
/// mote above the stripe replaces the stripe in the columns it covers).
pub(crate) fn dust_specks(skeleton: &Skeleton) -> usize {
    // Pieces: maximal runs of columns, each row within CONTINUOUS_PX of the previous column's.
    let mut pieces: Vec<(usize, usize)> = Vec::new(); // [start, end) columns
    let rows = skeleton.rows();
    let mut start: Option<usize> = None;
    for u in 0..=rows.len() {
        let cur = rows.get(u).copied().filter(|&r| r != Skeleton::NONE);
        let prev = u
            .checked_sub(1)
            .and_then(|p| rows.get(p).copied())
            .filter(|&r| r != Skeleton::NONE);
        let joins = matches!((prev, cur), (Some(a), Some(b)) if (a as i32 - b as i32).abs() <= CONTINUOUS_PX);
        if !joins {
            if let Some(s) = start.take() {
                pieces.push((s, u));
            }
            if cur.is_some() {
                start = Some(u);
            }
        }
    }
    let row = |u: usize| rows[u] as i32;
    let mut specks = 0;
    for i in 1..pieces.len().saturating_sub(1) {
        let (s, e) = pieces[i];
        if e - s > SPECK_MAX_WIDTH {
            continue;
        }
        let (left, right) = (pieces[i - 1], pieces[i + 1]);
        // Neighbours close by on both sides, and the piece well above both (smaller v).
        if s - left.1 > SPECK_MAX_WIDTH || right.0 - e > SPECK_MAX_WIDTH {
            continue;
        }
        let top = (s..e).map(row).min().unwrap_or(0);
        let bottom = (s..e).map(row).max().unwrap_or(0);
        let (l, r) = (row(left.1 - 1), row(right.0));
        if bottom + SPECK_MIN_RISE <= l && bottom + SPECK_MIN_RISE <= r && top < bottom + 64 {
            specks += 1;
        }
    }
    specks
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msgs(v: &[(Kind, &str)]) -> Vec<(Kind, String)> {
        v.iter().map(|(k, m)| (*k, m.to_string())).collect()
    }

    #[test]
    fn an_episode_is_told_three_times_then_summed_up() {
        let mut e = Episodes::default();
        assert!(e.frame(0, vec![]).is_empty());
        let mut lines = Vec::new();
        for k in 1..=10 {
            lines.push(e.frame(k, msgs(&[(Kind::NoLine, "no line")])));
        }
        assert_eq!(lines[0], ["no line"]);
        assert_eq!(lines[2], ["no line"]);
        assert!(lines[3][0].contains("the same again"), "{:?}", lines[3]);
        assert!(lines[4..].iter().all(|l| l.is_empty()));
        let end = e.frame(11, vec![]);
        assert_eq!(
            end,
            ["frames 1–10: 10 frames showed no laser line (no rows)"]
        );
        // A one-frame fault is told once, without a summary.
        assert_eq!(e.frame(12, msgs(&[(Kind::Gap, "gap")])), ["gap"]);
        assert!(e.frame(13, vec![]).is_empty());
        // Still open at the end.
        e.frame(14, msgs(&[(Kind::Stopped, "stopped")]));
        e.frame(15, msgs(&[(Kind::Stopped, "stopped")]));
        assert_eq!(
            e.finish(),
            ["frames 14–15: 2 frames had the belt standing still (no rows, no volume)"]
        );
    }

    #[test]
    fn timing_faults_are_named() {
        let mut c = TimeCheck::new(None);
        for k in 0..6 {
            assert!(c.check(k, k as f64 * 0.1, 1.0).faults.is_empty(), "{k}");
        }
        // A repeat (no rows; its true time unknown: the next double interval is no gap), a step back
        // (rejected, the last good time is kept), a gap of 3 intervals.
        let v = c.check(6, 0.5, 1.0);
        assert_eq!(v.faults[0].0, Kind::TimeRepeated);
        assert!(v.rejected);
        assert!(c.check(7, 0.6, 1.0).faults.is_empty());
        let v = c.check(8, 0.3, 1.0);
        assert!(v.rejected && v.faults[0].0 == Kind::TimeBackwards, "{v:?}");
        assert!(v.faults[0].1.contains("0.300000 s before"), "{v:?}");
        assert!(c.check(9, 0.7, 1.0).faults.is_empty());
        let v = c.check(10, 1.0, 1.0);
        assert_eq!(v.faults[0].0, Kind::Gap);
        assert!(
            v.faults[0].1.contains("3.0 frame intervals")
                && v.faults[0].1.contains("about 2 frames missing")
        );
        assert!(v.faults[0].1.contains("moved 300 mm"), "{}", v.faults[0].1);
        // The gap did not stretch the interval: one more interval is normal again.
        assert!(c.check(11, 1.1, 1.0).faults.is_empty());
        // A frame refused for its time held its place: two intervals after it are no gap.
        assert!(c.check(12, 0.2, 1.0).rejected);
        assert!(c.check(13, 1.3, 1.0).faults.is_empty());
        let v = c.check(14, 1.4, -0.5);
        assert!(v.rejected && v.faults[0].0 == Kind::NegativeSpeed);
        let v = c.check(15, 1.5, 0.0);
        assert!(
            !v.rejected && v.faults.len() == 1 && v.faults[0].0 == Kind::Stopped,
            "{v:?}"
        );
        assert!(c.check(16, f64::NAN, 1.0).rejected);
    }

    #[test]
    fn one_absurd_timestamp_is_refused_and_forgotten() {
        let mut c = TimeCheck::new(Some(10.0));
        for k in 0..5 {
            assert!(c.check(k, k as f64 * 0.1, 1.0).faults.is_empty(), "{k}");
        }
        let v = c.check(5, 1e300, 1.0);
        assert!(v.rejected, "{v:?}");
        assert!(v.faults[0].1.contains("a jump of the clock"), "{v:?}");
        // The next frame continues the old clock: no gap (the refused frame held its place), on time.
        let v = c.check(6, 0.6, 1.0);
        assert!(!v.rejected && v.faults.is_empty(), "{v:?}");
        assert!((v.t - 0.6).abs() < 1e-12);
    }

    #[test]
    fn timestamps_that_start_over_are_taken_on_a_new_base() {
        let mut c = TimeCheck::new(Some(10.0));
        for k in 0..5 {
            c.check(k, 100.0 + k as f64 * 0.1, 1.0);
        }
        // The clock starts over at 0 (a video's timestamps reset): two frames are refused, the
        // third agrees with them and the time goes on from the last good frame (100.4 s).
        assert!(c.check(5, 0.0, 1.0).rejected);
        assert!(c.check(6, 0.1, 1.0).rejected);
        let v = c.check(7, 0.2, 1.0);
        assert!(!v.rejected, "{v:?}");
        assert_eq!(v.faults[0].0, Kind::Resync, "{v:?}");
        assert!(v.faults[0].1.contains("frames 5–6 had no rows"), "{v:?}");
        // Frame 5 sits one interval after frame 4, frame 7 two after that.
        assert!((v.t - 100.7).abs() < 1e-9, "{}", v.t);
        let v = c.check(8, 0.3, 1.0);
        assert!(v.faults.is_empty() && (v.t - 100.8).abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn the_worst_fault_names_the_status() {
        assert_eq!(frame_status(&[]), FrameStatus::Ok);
        let gap_and_dust = msgs(&[(Kind::Gap, "g"), (Kind::Dust, "d")]);
        assert_eq!(frame_status(&gap_and_dust), FrameStatus::Ok);
        let stopped_no_line = msgs(&[(Kind::Stopped, "s"), (Kind::NoLine, "n")]);
        assert_eq!(frame_status(&stopped_no_line), FrameStatus::NoLine);
        let unreadable_backwards = msgs(&[(Kind::TimeBackwards, "b"), (Kind::Unreadable, "u")]);
        assert_eq!(
            frame_status(&unreadable_backwards).to_string(),
            "skipped: unreadable"
        );
        let backwards = msgs(&[(Kind::Saturated, "s"), (Kind::TimeBackwards, "b")]);
        assert_eq!(
            frame_status(&backwards).to_string(),
            "rejected: back in time"
        );
    }

    #[test]
    fn a_stated_rate_judges_gaps_from_the_first_frames() {
        let mut c = TimeCheck::new(Some(10.0));
        assert!(c.check(0, 0.0, 1.0).faults.is_empty());
        assert_eq!(c.check(1, 0.2, 1.0).faults[0].0, Kind::Gap);
        assert!(c.check(2, 0.3, 1.0).faults.is_empty());
    }

    #[test]
    fn jittered_timestamps_are_not_gaps() {
        // The harsh preset's jitter: σ = 0.8 ms at 60 fps, kept within ±3σ.
        let mut c = TimeCheck::new(None);
        let mut rng = flowtwin_core::rng::Rng::new(5);
        for k in 0..2000 {
            let t = k as f64 / 60.0 + (rng.f64() - 0.5) * 2.0 * 0.0024;
            assert!(c.check(k, t, 1.5).faults.is_empty(), "frame {k}");
        }
    }

    #[test]
    fn specks_above_the_line_are_counted() {
        // A flat line at row 50 over 200 columns, a 6-column speck at row 20, a 40-column raised
        // piece (material, not a speck) and a short dip below the line (not a speck either).
        let mut rows: Vec<Option<u16>> = vec![Some(50); 200];
        for r in rows.iter_mut().take(36).skip(30) {
            *r = Some(20);
        }
        for r in rows.iter_mut().take(120).skip(80) {
            *r = Some(30);
        }
        for r in rows.iter_mut().take(165).skip(160) {
            *r = Some(70);
        }
        let sk = Skeleton::from_rows(100, &rows);
        assert_eq!(dust_specks(&sk), 1);
        // A speck next to a gap in the line still has line close by on both sides.
        rows[36] = None;
        rows[37] = None;
        rows[45] = Some(10);
        let sk = Skeleton::from_rows(100, &rows);
        assert_eq!(dust_specks(&sk), 2);
        assert_eq!(dust_specks(&Skeleton::from_rows(100, &[])), 0);
    }

    #[test]
    fn bright_share_of_a_white_and_a_dark_frame() {
        use flowtwin_core::frame::Frame;
        let white = Frame::Gray(::image::GrayImage::from_pixel(40, 30, ::image::Luma([250])));
        let dark = Frame::Rgb(::image::RgbImage::from_pixel(
            40,
            30,
            ::image::Rgb([10, 200, 10]),
        ));
        assert_eq!(bright_share(&RoiView::full(&white).unwrap(), 60), 1.0);
        // Green 200 alone: luma (9617·200 + 4899·10 + 1868·10 + 8192) >> 14 = 121 > 60.
        assert_eq!(bright_share(&RoiView::full(&dark).unwrap(), 60), 1.0);
        assert_eq!(bright_share(&RoiView::full(&dark).unwrap(), 130), 0.0);
    }
}
