//! The plant service (`flowtwin serve`): conveyors measured around the clock, their numbers handed
//! to the plant.
//!
//! Each conveyor runs its own pipeline thread ([`flowtwin_pipeline::run`] on a source that reconnects or
//! replays when it ends) whose frames go into the open period ([`period`]). The service's clock closes
//! a period every `publish_every_s`, aligned to UTC: the period's measurement, the totals
//! ([`totals`], persisted every few seconds) and the alarms ([`alarms`]) go to the conveyor's MQTT
//! link ([`mqtt`]), the log and its Rerun recording, and onto the [`board`] the OPC UA ([`opcua`]) and
//! Modbus TCP ([`modbus`]) servers read: one measurement record, three transports. Topics, nodes,
//! registers and payloads: docs/formats.md.

pub mod alarms;
pub mod board;
pub mod broker;
pub mod config;
pub mod modbus;
pub mod mqtt;
pub mod opcua;
pub mod period;
pub mod speed;
pub mod totals;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use chrono::{DateTime, Utc};
use serde::Serialize;

use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_io::FrameSource;
use flowtwin_pipeline::{Flow, PipelineConfig};
use flowtwin_viz::{Recorder, RecorderOptions, SceneInfo};

use alarms::{Alarm, AlarmBoard, state_of};
use board::{Board, Reading};
use config::{AlarmSettings, Limits};
use mqtt::{Message, MqttLink};
use period::{PeriodAccumulator, PeriodStats};
use totals::{Resumed, TotalsStore, rfc3339};

/// Totals are written at least this often (and on stop).
pub const SAVE_EVERY: Duration = Duration::from_secs(5);

/// An opened source with the pipeline settings that go with it.
pub struct OpenedSource {
    pub source: Arc<dyn FrameSource>,
    pub config: PipelineConfig,
    /// Remarks on the input (its index, the stream's rate).
    pub warnings: Vec<String>,
}

/// Opens a conveyor's source, again after each end or failure.
pub trait SourceOpener: Send + Sync {
    fn open(&self, stop: &AtomicBool) -> Result<OpenedSource, String>;
}

/// One conveyor as the service runs it.
pub struct ConveyorPlan {
    pub name: String,
    /// A live source (a stream, a camera): its end is a lost camera, reconnected with back-off. Not
    /// live: a replay, started again from the beginning.
    pub live: bool,
    pub density_t_m3: Option<f64>,
    pub limits: Limits,
    /// Stream or save its twin.
    pub recorder: Option<RecorderOptions>,
    pub opener: Box<dyn SourceOpener>,
    /// Its MQTT link (none without MQTT).
    pub mqtt: Option<MqttLink>,
    pub topic_measurements: String,
    pub topic_status: String,
    pub topic_events: String,
}

/// The whole service.
pub struct ServicePlan {
    pub conveyors: Vec<ConveyorPlan>,
    pub state_dir: std::path::PathBuf,
    pub shifts: Vec<(u32, u32)>,
    pub publish_every_s: f64,
    pub alarms: AlarmSettings,
    /// Stop after this long (`--duration`).
    pub duration: Option<Duration>,
    /// The OPC UA server (`[opcua]`).
    pub opcua: Option<opcua::OpcUaPlan>,
    /// The Modbus TCP server (`[modbus]`).
    pub modbus: Option<modbus::ModbusPlan>,
}

/// The measurement of one period (`P/measurements`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Measurement {
    /// The period's end.
    pub time: String,
    /// The period's length (s): `publish_every_s`, shorter for the first and the last.
    pub period_s: f64,
    pub frames: usize,
    pub volume_flow_m3_h: f64,
    pub mass_flow_t_h: Option<f64>,
    pub area_mm2: f64,
    pub load_offset_mm: f64,
    pub peak_height_mm: f64,
    pub belt_speed_m_s: f64,
    pub total_m3: f64,
    pub total_t: f64,
    pub shift_total_m3: f64,
    pub shift_total_t: f64,
    pub state: &'static str,
}

#[derive(Debug, Clone, Serialize)]
struct StatusPayload<'a> {
    time: String,
    state: &'a str,
    alarms: Vec<&'static str>,
}

#[derive(Debug, Clone, Serialize)]
struct EventPayload<'a> {
    time: String,
    alarm: &'a str,
    raised: bool,
    detail: &'a str,
}

/// The `offline` status (the last will, and the last message of a clean stop).
pub fn offline_status(time: DateTime<Utc>) -> String {
    serde_json::to_string(&StatusPayload {
        time: rfc3339(time),
        state: "offline",
        alarms: Vec::new(),
    })
    .unwrap_or_default()
}

/// What a conveyor's pipeline thread and the service's clock share.
#[derive(Default)]
struct Shared {
    acc: Mutex<PeriodAccumulator>,
    last_frame: Mutex<Option<Instant>>,
    belt: Mutex<Option<BeltProfile>>,
    /// Why the source cannot be opened now.
    source_error: Mutex<Option<String>>,
    /// Lines for the recording's log (alarms), taken by the pipeline thread.
    to_record: Mutex<Vec<String>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// What a stopped service did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ServiceSummary {
    pub periods: u64,
    pub conveyors: Vec<ConveyorSummary>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct ConveyorSummary {
    pub name: String,
    pub frames: u64,
    pub total_m3: f64,
    pub total_t: f64,
    /// Messages the broker never acknowledged (the queue at the stop).
    pub unsent: u64,
}

/// Runs the service until `stop` is set or the duration has passed. `log` gets every line for the
/// console (already prefixed with the conveyor).
pub fn run(
    plan: ServicePlan,
    stop: &AtomicBool,
    log: &(dyn Fn(&str) + Sync),
) -> Result<ServiceSummary, String> {
    let started = Instant::now();
    let period = Duration::from_secs_f64(plan.publish_every_s);
    let mut states = Vec::new();
    for c in &plan.conveyors {
        let (store, resumed) =
            TotalsStore::open(&plan.state_dir, &c.name, &plan.shifts).map_err(|e| e.to_string())?;
        match &resumed {
            Resumed::New => log(&format!(
                "{}: new totals in {}",
                c.name,
                store.path().display()
            )),
            Resumed::From(when) => log(&format!(
                "{}: totals resumed from {} (written {when}): {:.3} m³, {:.3} t",
                c.name,
                store.path().display(),
                store.totals.total_m3,
                store.totals.total_t
            )),
            Resumed::SetAside { path, reason } => log(&format!(
                "{}: warning: {}: {reason}; kept as {} and the totals start again from 0",
                c.name,
                store.path().display(),
                path.display()
            )),
        }
        states.push(ConveyorState {
            board: AlarmBoard::new(c.limits, plan.alarms),
            totals: Arc::new(Mutex::new(store)),
            periods: 0,
            last_saved: Instant::now(),
            last_status: None,
            frames: Arc::new(std::sync::atomic::AtomicU64::new(0)),
            shared: Arc::new(Shared {
                // The camera is judged lost only a timeout after the start, like after any frame.
                last_frame: Mutex::new(Some(Instant::now())),
                ..Shared::default()
            }),
            set_aside: matches!(resumed, Resumed::SetAside { .. }),
        });
    }
    let board = Arc::new(Board::new(
        plan.conveyors
            .iter()
            .zip(&states)
            .map(|(c, st)| (c.name.clone(), st.totals.clone()))
            .collect(),
    ));
    // OPC UA and Modbus listen before the first frame: a port in use stops the start.
    let transports = Transports::start(plan.opcua.as_ref(), plan.modbus.as_ref(), &board, log)?;
    let mut periods = 0u64;
    // The pipelines' own stop: set when the user's is, or when the duration has passed (which is
    // not an interruption).
    let halt = AtomicBool::new(false);
    let halt = &halt;
    let result = std::thread::scope(|scope| {
        for (c, st) in plan.conveyors.iter().zip(&states) {
            let shared = st.shared.clone();
            let frames = st.frames.clone();
            std::thread::Builder::new()
                .name(format!("conveyor-{}", c.name))
                .spawn_scoped(scope, move || {
                    conveyor_thread(c, &shared, &frames, halt, log)
                })
                .map_err(|e| {
                    // The threads already started end before the scope does.
                    halt.store(true, Ordering::Relaxed);
                    format!("{}: cannot start its thread: {e}", c.name)
                })?;
        }
        for (c, st) in plan.conveyors.iter().zip(states.iter_mut()) {
            if st.set_aside {
                // A corrupt state file is an event of its own: the plant sees its totals restart.
                publish_event(
                    c,
                    "totals_reset",
                    true,
                    "the totals file could not be read and was set aside",
                );
            }
        }
        // The clock: periods aligned to UTC multiples of the period.
        // A period is named by its end; the first one starts with the service, the last one ends
        // with it.
        let mut opened = Utc::now();
        let mut next = next_boundary(opened, period);
        let mono0 = Instant::now();
        loop {
            let done = stop.load(Ordering::Relaxed)
                || plan.duration.is_some_and(|d| started.elapsed() >= d);
            let now = Utc::now();
            if now >= next || done {
                let end = if done { now.min(next) } else { next };
                let len = (end - opened).num_microseconds().unwrap_or(0) as f64 * 1e-6;
                if len > 0.0 {
                    for (i, (c, st)) in plan.conveyors.iter().zip(states.iter_mut()).enumerate() {
                        let reading =
                            close_period(c, st, end, len, mono0.elapsed().as_secs_f64(), log);
                        board.post(i, reading);
                    }
                    periods += 1;
                }
                opened = end;
                next = next_boundary(now, period);
            }
            // The totals follow the material within a period, and are written every SAVE_EVERY.
            for line in board.take_notes() {
                log(&line);
            }
            for (i, (c, st)) in plan.conveyors.iter().zip(states.iter_mut()).enumerate() {
                for by in board.take_resets(i) {
                    let detail = format!("the shift totaliser was reset by {by}");
                    log(&format!("{}: {detail}", c.name));
                    lock(&st.shared.to_record).push(format!("{}: {detail}", c.name));
                    publish_event(c, "totalizer_reset", true, &detail);
                }
                bank(c, st);
                if st.last_saved.elapsed() >= SAVE_EVERY {
                    if let Err(e) = lock(&st.totals).save() {
                        log(&format!(
                            "{}: warning: the totals were not saved: {e}",
                            c.name
                        ));
                    }
                    st.last_saved = Instant::now();
                }
            }
            if done {
                break;
            }
            let wait = (next - Utc::now())
                .to_std()
                .unwrap_or(Duration::ZERO)
                .min(Duration::from_millis(50));
            std::thread::sleep(wait);
        }
        halt.store(true, Ordering::Relaxed);
        Ok::<(), String>(())
    });
    result?;
    // The OPC UA and Modbus servers stop before the totals are written for the last time.
    drop(transports);
    let mut summary = ServiceSummary {
        periods,
        conveyors: Vec::new(),
    };
    for (c, st) in plan.conveyors.into_iter().zip(states) {
        let mut totals = lock(&st.totals);
        if let Err(e) = totals.save() {
            log(&format!(
                "{}: error: the totals were not saved: {e}",
                c.name
            ));
        }
        let unsent = c.mqtt.map_or(0, |m| {
            m.close(
                vec![Message {
                    topic: c.topic_status.clone(),
                    payload: offline_status(Utc::now()),
                    retain: true,
                }],
                Duration::from_secs(3),
            )
        });
        summary.conveyors.push(ConveyorSummary {
            name: c.name,
            frames: st.frames.load(Ordering::Relaxed),
            total_m3: totals.totals.total_m3,
            total_t: totals.totals.total_t,
            unsent,
        });
    }
    Ok(summary)
}

struct ConveyorState {
    board: AlarmBoard,
    /// Shared with the board: a `ResetTotalizer` call resets and writes them from its own thread.
    totals: Arc<Mutex<TotalsStore>>,
    /// Periods closed.
    periods: u64,
    last_saved: Instant,
    last_status: Option<(String, Vec<Alarm>)>,
    frames: Arc<std::sync::atomic::AtomicU64>,
    shared: Arc<Shared>,
    set_aside: bool,
}

/// The first multiple of `period` (since the Unix epoch) after `now`.
fn next_boundary(now: DateTime<Utc>, period: Duration) -> DateTime<Utc> {
    let p = period.as_nanos().max(1) as i128;
    let t = now.timestamp_nanos_opt().unwrap_or(0) as i128;
    let next = (t / p + 1) * p;
    DateTime::from_timestamp_nanos(next as i64)
}

/// Builds a period's measurement from its figures and the totals after it.
pub fn measurement(
    time: DateTime<Utc>,
    stats: &PeriodStats,
    period_s: f64,
    density_t_m3: Option<f64>,
    totals: &totals::Totals,
    state: &'static str,
) -> Measurement {
    let flow = stats.volume_m3 / period_s.max(1e-9) * 3600.0;
    Measurement {
        time: rfc3339(time),
        period_s: (period_s * 1e6).round() / 1e6,
        frames: stats.frames,
        volume_flow_m3_h: flow,
        mass_flow_t_h: density_t_m3.map(|d| flow * d),
        area_mm2: stats.area_mm2,
        load_offset_mm: stats.load_offset_mm,
        peak_height_mm: stats.peak_height_mm,
        belt_speed_m_s: stats.belt_speed_m_s,
        total_m3: totals.total_m3,
        total_t: totals.total_t,
        shift_total_m3: totals.shift_total_m3,
        shift_total_t: totals.shift_total_t,
        state,
    }
}

fn close_period(
    c: &ConveyorPlan,
    st: &mut ConveyorState,
    now: DateTime<Utc>,
    period_s: f64,
    mono_s: f64,
    log: &(dyn Fn(&str) + Sync),
) -> Reading {
    // The period and the totals from one look at the frames (none slips between them).
    let (stats, m3) = {
        let mut acc = lock(&st.shared.acc);
        (acc.take(), acc.bank())
    };
    add_to_totals(c, st, m3);
    let age = lock(&st.shared.last_frame).map(|t| t.elapsed().as_secs_f64());
    if lock(&st.totals).roll_shift(now) {
        log(&format!(
            "{}: a new shift began: the shift totaliser starts from 0",
            c.name
        ));
    }
    let flow = stats.volume_m3 / period_s.max(1e-9) * 3600.0;
    let mut events = st.board.update(mono_s, &stats, age, flow);
    if let Some(why) = lock(&st.shared.source_error).as_ref() {
        for e in events.iter_mut() {
            if e.alarm == Alarm::CameraLost && e.raised {
                e.detail = why.clone();
            }
        }
    }
    let raised = st.board.raised();
    let state = state_of(&raised);
    let m = measurement(
        now,
        &stats,
        period_s,
        c.density_t_m3,
        &lock(&st.totals).totals,
        state,
    );
    if let Some(link) = &c.mqtt {
        link.publish(
            c.topic_measurements.clone(),
            serde_json::to_string(&m).unwrap_or_default(),
            false,
        );
    }
    for e in &events {
        let line = format!(
            "{}: alarm {} {}: {}",
            c.name,
            e.alarm.name(),
            if e.raised { "raised" } else { "cleared" },
            e.detail
        );
        log(&line);
        lock(&st.shared.to_record).push(line);
        publish_event(c, e.alarm.name(), e.raised, &e.detail);
    }
    let status = (state.to_owned(), raised.clone());
    if st.last_status.as_ref() != Some(&status) {
        if let Some(link) = &c.mqtt {
            let payload = StatusPayload {
                time: rfc3339(now),
                state,
                alarms: raised.iter().map(|a| a.name()).collect(),
            };
            link.publish(
                c.topic_status.clone(),
                serde_json::to_string(&payload).unwrap_or_default(),
                true,
            );
        }
        st.last_status = Some(status);
    }
    st.periods += 1;
    Reading {
        measurement: m,
        end: now,
        alarms: raised,
        period: st.periods,
    }
}

/// The OPC UA and Modbus servers, on a runtime of their own beside the pipelines; stopped when dropped.
struct Transports {
    runtime: Option<tokio::runtime::Runtime>,
    cancel: tokio_util::sync::CancellationToken,
}

impl Transports {
    fn start(
        opcua_plan: Option<&opcua::OpcUaPlan>,
        modbus_plan: Option<&modbus::ModbusPlan>,
        board: &Arc<Board>,
        log: &(dyn Fn(&str) + Sync),
    ) -> Result<Transports, String> {
        let cancel = tokio_util::sync::CancellationToken::new();
        if opcua_plan.is_none() && modbus_plan.is_none() {
            return Ok(Transports {
                runtime: None,
                cancel,
            });
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("flowtwin-scada")
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the OPC UA / Modbus runtime: {e}"))?;
        if let Some(p) = opcua_plan {
            let url = runtime.block_on(opcua::start(p, board.clone(), cancel.clone(), log))?;
            log(&format!("OPC UA server at {url}"));
        }
        if let Some(p) = modbus_plan {
            let addr = runtime.block_on(modbus::start(p, board.clone(), cancel.clone()))?;
            log(&format!("Modbus TCP server on {addr}"));
        }
        Ok(Transports {
            runtime: Some(runtime),
            cancel,
        })
    }
}

impl Drop for Transports {
    fn drop(&mut self) {
        self.cancel.cancel();
        if let Some(rt) = self.runtime.take() {
            // Sessions get a moment to close; a client that does not answer is left behind.
            rt.shutdown_timeout(Duration::from_secs(2));
        }
    }
}

/// Adds the material that passed since the last call to the totals.
fn bank(c: &ConveyorPlan, st: &mut ConveyorState) {
    let m3 = lock(&st.shared.acc).bank();
    add_to_totals(c, st, m3);
}

fn add_to_totals(c: &ConveyorPlan, st: &mut ConveyorState, m3: f64) {
    lock(&st.totals).add(m3, c.density_t_m3.map_or(0.0, |d| m3 * d));
}

fn publish_event(c: &ConveyorPlan, name: &str, raised: bool, detail: &str) {
    if let Some(link) = &c.mqtt {
        let payload = EventPayload {
            time: rfc3339(Utc::now()),
            alarm: name,
            raised,
            detail,
        };
        link.publish(
            c.topic_events.clone(),
            serde_json::to_string(&payload).unwrap_or_default(),
            false,
        );
    }
}

/// Sleeps up to `d`, waking early when `stop` is set.
fn nap(d: Duration, stop: &AtomicBool) {
    let until = Instant::now() + d;
    while Instant::now() < until && !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50).min(until - Instant::now()));
    }
}

/// A conveyor's pipeline, forever: open the source, run it, and when it ends or fails open it again
/// (a live source after a back-off of 1 s doubling to 30 s, saying so; a replay at once).
fn conveyor_thread(
    c: &ConveyorPlan,
    shared: &Shared,
    frames: &std::sync::atomic::AtomicU64,
    stop: &AtomicBool,
    log: &(dyn Fn(&str) + Sync),
) {
    let mut backoff = Duration::from_secs(1);
    let mut recorder: Option<Recorder> = None;
    let mut recorder_failed = false;
    let mut frame_base = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let opened = match c.opener.open(stop) {
            Ok(o) => o,
            Err(e) => {
                let mut err = lock(&shared.source_error);
                if err.as_deref() != Some(e.as_str()) {
                    log(&format!(
                        "{}: warning: cannot open the source: {e}; retrying every {} s at most",
                        c.name, 30
                    ));
                }
                *err = Some(e);
                drop(err);
                nap(backoff, stop);
                backoff = (backoff * 2).min(Duration::from_secs(30));
                continue;
            }
        };
        if lock(&shared.source_error).take().is_some() {
            log(&format!("{}: the source is open again", c.name));
        }
        for w in &opened.warnings {
            log(&format!("{}: {w}", c.name));
        }
        *lock(&shared.belt) = opened.config.belt.clone();
        lock(&shared.acc).restart();
        if recorder.is_none()
            && !recorder_failed
            && let Some(opts) = &c.recorder
        {
            match Recorder::new(
                opts,
                &SceneInfo::from_calibration(&opened.config.calibration)
                    .with_colors(&opened.config.geometry.surface),
            ) {
                Ok(r) => {
                    for url in r.live_urls() {
                        log(&format!("{}: twin live at {url}", c.name));
                    }
                    recorder = Some(r);
                }
                Err(e) => {
                    recorder_failed = true;
                    log(&format!("{}: warning: no twin: {e}", c.name));
                }
            }
        }
        let belt = opened.config.belt.clone();
        let base = frame_base;
        let mut last_index = 0u64;
        let ran =
            flowtwin_pipeline::run(opened.source.as_ref(), &opened.config, stop, |mut out| {
                *lock(&shared.last_frame) = Some(Instant::now());
                lock(&shared.acc).add(&out, belt.as_ref());
                frames.fetch_add(1, Ordering::Relaxed);
                last_index = out.index;
                if let Some(rec) = recorder.as_mut() {
                    // One frame timeline across reconnects and replays.
                    out.index += base;
                    out.metrics.frame = out.index;
                    let lines: Vec<String> = std::mem::take(&mut *lock(&shared.to_record));
                    let mut failed = rec.log_frame(&out).err();
                    for l in &lines {
                        if failed.is_none() {
                            failed = rec.log_warning(out.index, l).err();
                        }
                    }
                    if let Some(e) = failed {
                        log(&format!("{}: warning: the twin stops: {e}", c.name));
                        recorder = None;
                    }
                }
                Flow::Continue
            });
        frame_base += last_index + 1;
        match ran {
            Ok(_) if stop.load(Ordering::Relaxed) => break,
            Ok((summary, _)) => {
                backoff = if c.live {
                    log(&format!(
                        "{}: warning: the stream ended after {} frames; reconnecting in {} s",
                        c.name,
                        summary.frames,
                        backoff.as_secs()
                    ));
                    nap(backoff, stop);
                    (backoff * 2).min(Duration::from_secs(30))
                } else {
                    log(&format!(
                        "{}: the replay ended after {} frames; again from the start",
                        c.name, summary.frames
                    ));
                    Duration::from_secs(1)
                };
            }
            Err(e) => {
                *lock(&shared.source_error) = Some(e.to_string());
                log(&format!(
                    "{}: warning: {e}; retrying in {} s",
                    c.name,
                    backoff.as_secs()
                ));
                nap(backoff, stop);
                backoff = (backoff * 2).min(Duration::from_secs(30));
            }
        }
    }
    if let Some(rec) = recorder
        && let Err(e) = rec.finish()
    {
        log(&format!("{}: warning: the twin's recording: {e}", c.name));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn a_measurement_is_flow_per_hour_and_mass_by_density() {
        let stats = PeriodStats {
            frames: 60,
            volume_m3: 0.25,
            ..PeriodStats::default()
        };
        let totals = totals::Totals {
            format: totals::TOTALS_FORMAT.into(),
            conveyor: "c1".into(),
            total_m3: 10.0,
            total_t: 16.0,
            shift_total_m3: 1.0,
            shift_total_t: 1.6,
            shift_started: None,
            updated: String::new(),
        };
        let m = measurement(Utc::now(), &stats, 0.5, Some(1.6), &totals, "ok");
        assert!((m.volume_flow_m3_h - 1800.0).abs() < 1e-9);
        assert!((m.mass_flow_t_h.expect("density") - 2880.0).abs() < 1e-9);
        let json: serde_json::Value =
            serde_json::from_str(&serde_json::to_string(&m).expect("json")).expect("parse");
        for key in [
            "time",
            "frames",
            "volume_flow_m3_h",
            "mass_flow_t_h",
            "area_mm2",
            "load_offset_mm",
            "peak_height_mm",
            "belt_speed_m_s",
            "total_m3",
            "total_t",
            "shift_total_m3",
            "shift_total_t",
            "state",
        ] {
            assert!(json.get(key).is_some(), "{key} missing");
        }
        let off: serde_json::Value =
            serde_json::from_str(&offline_status(Utc::now())).expect("status");
        assert_eq!(off["state"], "offline");
    }
}
