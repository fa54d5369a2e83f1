//! One conveyor's task: it owns the open period, the alarms and the link, and answers to four
//! inboxes: the clock's commands, its pipeline's frames, its totaliser's resets and the speed topic.
//! Closing a period turns the summed frames into the measurement, judges the alarms, publishes both
//! and posts them on the [`Board`] the OPC UA and Modbus servers read.

use std::sync::Arc;
use std::sync::mpsc as std_mpsc;
use std::time::{Duration, Instant};

use chrono::Utc;
use tokio::sync::mpsc;

use crate::alarms::{Alarm, AlarmBoard, Upkeep, state_of};
use crate::board::{Board, Reading};
use crate::clock::PeriodEnd;
use crate::log::Log;
use crate::measurement::{self, volume_flow_m3_h};
use crate::mqtt::{Incoming, MqttLink};
use crate::period::PeriodAccumulator;
use crate::pipeline::PipelineEvent;
use crate::plan::Topics;
use crate::speed::SpeedCell;
use crate::totals::{ShiftEnd, Totaliser};

/// Totals are written at least this often (and on stop).
pub const SAVE_EVERY: Duration = Duration::from_secs(5);

/// What the service's clock tells a conveyor.
#[derive(Debug)]
pub(crate) enum Command {
    Close(PeriodEnd),
    /// The service stops: take the pipeline's last frames and hand back what the stop needs.
    Stop,
}

/// Where a conveyor's task hears from.
pub(crate) struct Inbox {
    pub commands: mpsc::UnboundedReceiver<Command>,
    pub pipeline: mpsc::Receiver<PipelineEvent>,
    /// Who reset the totaliser.
    pub resets: mpsc::UnboundedReceiver<String>,
    /// The speed topic's messages.
    pub incoming: mpsc::Receiver<Incoming>,
}

/// A stopped conveyor: what the service's stop finishes.
pub(crate) struct Stopped {
    pub name: String,
    pub log: Log,
    pub frames: u64,
    pub totaliser: Totaliser,
    pub link: Option<(MqttLink, Topics)>,
}

pub(crate) struct Conveyor {
    pub name: String,
    /// Its place on the board.
    pub index: usize,
    pub log: Log,
    pub density_t_m3: Option<f64>,
    pub alarms: AlarmBoard,
    pub totaliser: Totaliser,
    pub board: Arc<Board>,
    pub link: Option<(MqttLink, Topics)>,
    pub speed: Option<SpeedCell>,
    /// Lines for the twin's log, to the pipeline's thread (none without a twin).
    pub to_record: Option<std_mpsc::Sender<String>>,
    /// The totals file could not be read and was set aside at the start.
    pub set_aside: bool,
    pub state: State,
}

/// What a conveyor's task keeps between periods.
#[derive(Debug)]
pub(crate) struct State {
    acc: PeriodAccumulator,
    /// The camera is judged lost only a timeout after the start, like after any frame.
    last_frame: Instant,
    /// Why the source is down, while it is.
    source_error: Option<String>,
    last_status: Option<(&'static str, Vec<Alarm>)>,
    periods: u64,
    frames: u64,
    /// The speed topic's last bad payload was told.
    speed_told: bool,
    /// The last valid speed from the topic (or the start).
    last_speed: Instant,
    /// Why the last save of the totals failed; written by the saving task.
    save_error: Arc<std::sync::Mutex<Option<String>>>,
}

impl Default for State {
    fn default() -> State {
        State {
            acc: PeriodAccumulator::default(),
            last_frame: Instant::now(),
            source_error: None,
            last_status: None,
            periods: 0,
            frames: 0,
            speed_told: false,
            last_speed: Instant::now(),
            save_error: Arc::default(),
        }
    }
}

impl Conveyor {
    pub async fn run(mut self, mut inbox: Inbox) -> Stopped {
        if self.set_aside {
            // A corrupt state file is an event of its own: the plant sees its totals restart.
            self.publish_event(
                "totals_reset",
                true,
                "the totals file could not be read and was set aside",
            );
        }
        if let Some(doubt) = self.totaliser.take_clock_doubt() {
            self.log.warn(&doubt);
        }
        if let Some((closed, why)) = self.totaliser.take_closed_at_open() {
            match why {
                ShiftEnd::NextShift => self.shift_closed(
                    &closed,
                    "a shift began while the service was stopped: the shift totaliser starts from 0",
                ),
                ShiftEnd::BeganInTheFuture => {
                    self.log.warn(format_args!(
                        "the totals file's shift began at {}, later than now (the clock was ahead when it was written): that shift is closed and a new one begun",
                        closed.started
                    ));
                    self.shift_closed(
                        &closed,
                        "the shift had begun in the future (a clock that was ahead): closed at the start",
                    );
                }
            }
        }
        let mut save =
            tokio::time::interval_at(tokio::time::Instant::now() + SAVE_EVERY, SAVE_EVERY);
        save.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                command = inbox.commands.recv() => match command {
                    Some(Command::Close(p)) => {
                        // The frames that reached the service before the period's end count in it.
                        while let Ok(e) = inbox.pipeline.try_recv() {
                            self.on_pipeline(e);
                        }
                        self.close_period(p);
                    }
                    Some(Command::Stop) | None => break,
                },
                Some(e) = inbox.pipeline.recv() => self.on_pipeline(e),
                Some(by) = inbox.resets.recv() => self.on_reset(&by),
                Some((topic, payload)) = inbox.incoming.recv() => self.on_speed(&topic, &payload),
                _ = save.tick() => self.save_in_background(),
            }
        }
        // The pipeline was told to halt: its last frames still count, until its thread lets go.
        while let Some(e) = inbox.pipeline.recv().await {
            self.on_pipeline(e);
        }
        Stopped {
            name: self.name,
            log: self.log,
            frames: self.state.frames,
            totaliser: self.totaliser,
            link: self.link,
        }
    }

    fn on_pipeline(&mut self, event: PipelineEvent) {
        match event {
            PipelineEvent::Frame(f) => {
                let st = &mut self.state;
                st.last_frame = Instant::now();
                st.acc.add(&f);
                st.frames += 1;
                // The totals follow the material within a period.
                let m3 = f.volume_m3;
                self.totaliser
                    .add(m3, self.density_t_m3.map_or(0.0, |d| m3 * d));
            }
            PipelineEvent::Down(why) => self.state.source_error = Some(why),
            PipelineEvent::Up => self.state.source_error = None,
        }
    }

    fn close_period(&mut self, p: PeriodEnd) {
        if let Some(step) = p.clock_step_s {
            let detail = format!(
                "the wall clock stepped by {step:+.3} s; periods are timed on the monotonic clock: \
                 flows and totals are unchanged, times follow the new clock"
            );
            self.record(&detail);
            self.publish_event("clock_step", true, &detail);
        }
        let stats = self.state.acc.take();
        let age = self.state.last_frame.elapsed().as_secs_f64();
        if let Some(closed) = self.totaliser.roll_shift(p.end) {
            self.shift_closed(
                &closed,
                "a new shift began: the shift totaliser starts from 0",
            );
        }
        let flow = volume_flow_m3_h(&stats, p.len_s);
        let mut events = self.alarms.update(p.mono_s, &stats, Some(age), flow);
        let save_error = self
            .state
            .save_error
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        events.extend(
            self.alarms.update_upkeep(
                p.mono_s,
                &Upkeep {
                    totals_error: save_error.as_deref(),
                    speed_age_s: self
                        .speed
                        .as_ref()
                        .map(|_| self.state.last_speed.elapsed().as_secs_f64()),
                },
            ),
        );
        if let Some(why) = &self.state.source_error {
            for e in events.iter_mut() {
                if e.alarm == Alarm::CameraLost && e.raised {
                    e.detail = why.clone();
                }
            }
        }
        let raised = self.alarms.raised();
        let state = state_of(&raised);
        let m = measurement::measurement(
            p.end,
            &stats,
            p.len_s,
            self.density_t_m3,
            &self.totaliser.totals(),
            state,
        );
        self.publish(
            |t| &t.measurements,
            measurement::measurement_payload(&m),
            false,
        );
        for e in &events {
            let line = format!(
                "alarm {} {}: {}",
                e.alarm.name(),
                if e.raised { "raised" } else { "cleared" },
                e.detail
            );
            self.log.info(&line);
            self.record(&line);
            self.publish_event(e.alarm.name(), e.raised, &e.detail);
        }
        if self.state.last_status.as_ref() != Some(&(state, raised.clone())) {
            self.publish(
                |t| &t.status,
                measurement::status(p.end, state, &raised),
                true,
            );
            self.state.last_status = Some((state, raised.clone()));
        }
        self.state.periods += 1;
        self.board.post(
            self.index,
            Reading {
                measurement: m,
                end: p.end,
                alarms: raised,
                period: self.state.periods,
            },
        );
    }

    /// Tells a closed shift: the log, the twin and the `shift_closed` event with its totals.
    fn shift_closed(&self, closed: &crate::totals::ClosedShift, why: &str) {
        let line = format!(
            "shift {} – {} closed: {:.3} m³, {:.3} t; {why}",
            closed.started, closed.ended, closed.total_m3, closed.total_t
        );
        self.log.info(&line);
        self.record(&line);
        self.publish(
            |t| &t.events,
            measurement::shift_closed_event(Utc::now(), closed, why),
            false,
        );
    }

    fn on_reset(&mut self, by: &str) {
        let detail = format!("the shift totaliser was reset by {by}");
        self.log.info(&detail);
        self.record(&detail);
        self.publish_event("totalizer_reset", true, &detail);
    }

    fn on_speed(&mut self, topic: &str, payload: &[u8]) {
        let Some(cell) = &self.speed else {
            return;
        };
        match cell.set_from_payload(payload) {
            Ok(_) => {
                self.state.speed_told = false;
                self.state.last_speed = Instant::now();
            }
            Err(e) if !self.state.speed_told => {
                self.state.speed_told = true;
                self.log
                    .warn(format_args!("{topic}: {e}; the last speed holds"));
            }
            Err(_) => {}
        }
    }

    /// Writes the totals off the task (the file is fsynced); a slow disk delays no period. A
    /// failure is logged when it begins and ends (the `totals_not_saved` alarm carries it between).
    fn save_in_background(&self) {
        let totaliser = self.totaliser.clone();
        let log = self.log.clone();
        let error = self.state.save_error.clone();
        tokio::task::spawn_blocking(move || {
            let result = totaliser.save().map_err(|e| e.to_string());
            let mut last = error.lock().unwrap_or_else(|e| e.into_inner());
            match (&result, last.is_some()) {
                (Err(e), false) => log.warn(format_args!("the totals were not saved: {e}")),
                (Ok(()), true) => log.info("the totals are saved again"),
                _ => {}
            }
            *last = result.err();
        });
    }

    /// A line for the twin's log, named by the conveyor.
    fn record(&self, line: &str) {
        if let Some(tx) = &self.to_record {
            // A pipeline thread that ended takes no more lines.
            let _ = tx.send(format!("{}: {line}", self.name));
        }
    }

    fn publish(&self, topic: impl Fn(&Topics) -> &String, payload: String, retain: bool) {
        if let Some((link, topics)) = &self.link {
            link.publish(topic(topics).clone(), payload, retain);
        }
    }

    fn publish_event(&self, name: &str, raised: bool, detail: &str) {
        self.publish(
            |t| &t.events,
            measurement::event(Utc::now(), name, raised, detail),
            false,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{AlarmSettings, Limits};
    use crate::period::{FrameFigures, Section};
    use crate::totals::TotalsStore;

    fn frame(volume_m3: f64) -> PipelineEvent {
        PipelineEvent::Frame(FrameFigures {
            volume_m3,
            belt_speed_m_s: 2.0,
            section: Some(Section {
                area_mm2: 50_000.0,
                ..Section::default()
            }),
            ..FrameFigures::default()
        })
    }

    fn period(mono_s: f64) -> Command {
        Command::Close(PeriodEnd {
            end: Utc::now(),
            len_s: 0.5,
            mono_s,
            clock_step_s: None,
        })
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_period_holds_its_frames_and_a_lost_camera_says_why_the_source_is_down() {
        let dir = tempfile::tempdir().expect("tmp");
        let (store, _) = TotalsStore::open(dir.path(), "c1", &[]).expect("totals");
        let totaliser = Totaliser::new(store);
        let mut board = Board::new();
        let (index, resets) = board.add("c1", totaliser.clone());
        let board = Arc::new(board);
        let (record_tx, recorded) = std_mpsc::channel();
        let conveyor = Conveyor {
            name: "c1".into(),
            index,
            log: Log::site().of("c1"),
            density_t_m3: Some(2.0),
            alarms: AlarmBoard::new(
                Limits::default(),
                AlarmSettings {
                    min_duration_s: 0.0,
                    camera_timeout_s: 0.1,
                    ..AlarmSettings::default()
                },
            ),
            totaliser: totaliser.clone(),
            board: board.clone(),
            link: None,
            speed: None,
            to_record: Some(record_tx),
            set_aside: false,
            state: State::default(),
        };
        let (commands, commands_rx) = mpsc::unbounded_channel();
        let (frames, pipeline) = mpsc::channel(8);
        let (_speeds, incoming) = mpsc::channel(1);
        let task = tokio::spawn(conveyor.run(Inbox {
            commands: commands_rx,
            pipeline,
            resets,
            incoming,
        }));
        let mut posted = board.watch(index).expect("c1");
        frames.send(frame(0.01)).await.expect("frame");
        frames.send(frame(0.02)).await.expect("frame");
        commands.send(period(0.5)).expect("close");
        posted.changed().await.expect("a period");
        let first = board.latest(index).expect("posted");
        assert_eq!((first.period, first.measurement.frames), (1, 2));
        assert!((first.measurement.total_m3 - 0.03).abs() < 1e-12);
        assert!((first.measurement.total_t - 0.06).abs() < 1e-12);
        // 0.03 m³ in half a second.
        assert!((first.measurement.volume_flow_m3_h - 216.0).abs() < 1e-9);
        assert_eq!(first.measurement.state, "ok");

        frames
            .send(PipelineEvent::Down("connection refused".into()))
            .await
            .expect("down");
        tokio::time::sleep(Duration::from_millis(150)).await;
        commands.send(period(1.0)).expect("close");
        posted.changed().await.expect("a period");
        let second = board.latest(index).expect("posted");
        assert!(second.alarms.contains(&Alarm::CameraLost), "{second:?}");
        assert_eq!(second.measurement.state, "fault");
        let lines: Vec<String> = recorded.try_iter().collect();
        assert!(
            lines.contains(&"c1: alarm camera_lost raised: connection refused".to_owned()),
            "{lines:?}"
        );

        board.reset_totalizer(index, "a test").expect("reset");
        drop(frames);
        tokio::time::sleep(Duration::from_millis(20)).await;
        commands.send(Command::Stop).expect("stop");
        let stopped = task.await.expect("the task ends");
        assert_eq!(stopped.frames, 2);
        assert_eq!(totaliser.totals().shift_total_m3, 0.0);
        let lines: Vec<String> = recorded.try_iter().collect();
        assert!(
            lines.contains(&"c1: the shift totaliser was reset by a test".to_owned()),
            "{lines:?}"
        );
    }
}
