//! A conveyor's pipeline, on a thread of its own for the life of the service: open the source, run
//! it, and when it ends or fails open it again (a live source after a back-off that doubles up to a
//! ceiling, saying so; a replay at once). Each frame is reduced to its figures for the conveyor's
//! task, then drawn into the conveyor's twin with the lines the task asked for in the twin's log.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc as std_mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;

use flowtwin_pipeline::{Flow, FrameOutput, PipelineConfig};
use flowtwin_viz::{Recorder, RecorderOptions, SceneInfo};

use crate::backoff::Backoff;
use crate::log::Log;
use crate::period::{FrameFigures, FrameReducer};
use crate::plan::{OpenedSource, SourceOpener};

/// The waits before a live source is tried again: 1 s, doubling up to 30 s (a camera rebooting takes
/// tens of seconds; one unplugged should not be hammered).
const REOPEN: Backoff = Backoff::new(Duration::from_secs(1), Duration::from_secs(30));
/// How often a wait looks at the service's stop.
const NAP_STEP: Duration = Duration::from_millis(50);

/// What the pipeline tells its conveyor's task.
#[derive(Debug)]
pub(crate) enum PipelineEvent {
    /// The source cannot be opened, or failed: why.
    Down(String),
    /// The source is open again.
    Up,
    Frame(FrameFigures),
}

/// A conveyor's pipeline thread, before it starts.
pub(crate) struct Pipeline {
    pub log: Log,
    pub live: bool,
    pub opener: Box<dyn SourceOpener>,
    pub twin: Option<RecorderOptions>,
    /// Set when the service stops.
    pub halt: Arc<AtomicBool>,
    pub events: mpsc::Sender<PipelineEvent>,
    /// Lines for the twin's log (the alarms), from the conveyor's task.
    pub to_record: std_mpsc::Receiver<String>,
}

impl Pipeline {
    pub fn spawn(self, conveyor: &str) -> std::io::Result<JoinHandle<()>> {
        std::thread::Builder::new()
            .name(format!("conveyor-{conveyor}"))
            .spawn(move || self.run())
    }

    fn halted(&self) -> bool {
        self.halt.load(Ordering::Relaxed)
    }

    /// Tells the task (blocking while it is busy); false once the task is gone.
    fn tell(&self, event: PipelineEvent) -> bool {
        self.events.blocking_send(event).is_ok()
    }

    fn run(mut self) {
        let mut twin = Twin::new(self.twin.take());
        let mut backoff = REOPEN;
        // One frame timeline across reconnects and replays.
        let mut frame_base = 0u64;
        // Why the source is down, while it is.
        let mut down: Option<String> = None;
        while !self.halted() {
            let opened = match self.opener.open(&self.halt) {
                Ok(o) => o,
                Err(e) => {
                    let e = e.to_string();
                    if down.as_deref() != Some(e.as_str()) {
                        self.log.warn(format_args!(
                            "cannot open the source: {e}; retrying every {} s at most",
                            backoff.ceiling().as_secs()
                        ));
                    }
                    if !self.tell(PipelineEvent::Down(e.clone())) {
                        break;
                    }
                    down = Some(e);
                    self.nap(backoff.next_wait());
                    continue;
                }
            };
            if down.take().is_some() {
                self.log.info("the source is open again");
                if !self.tell(PipelineEvent::Up) {
                    break;
                }
            }
            for w in &opened.warnings {
                self.log.warn(w);
            }
            twin.open(&opened.config, &self.log);
            let (ran, frames_seen) = self.run_source(&opened, &mut twin, frame_base);
            frame_base += frames_seen;
            match ran {
                _ if self.halted() => break,
                Ran::Gone => break,
                Ran::Ended(frames) if self.live => {
                    self.log.warn(format_args!(
                        "the stream ended after {frames} frames; reconnecting in {} s",
                        backoff.peek().as_secs()
                    ));
                    self.nap(backoff.next_wait());
                }
                Ran::Ended(frames) => {
                    self.log.info(format_args!(
                        "the replay ended after {frames} frames; again from the start"
                    ));
                    backoff.reset();
                }
                Ran::Failed(e) => {
                    self.log.warn(format_args!(
                        "{e}; retrying in {} s",
                        backoff.peek().as_secs()
                    ));
                    if !self.tell(PipelineEvent::Down(e.clone())) {
                        break;
                    }
                    down = Some(e);
                    self.nap(backoff.next_wait());
                }
            }
        }
        twin.finish(&self.log);
    }

    /// Runs one opened source to its end; returns how it ended and the frame numbers it used.
    fn run_source(&self, opened: &OpenedSource, twin: &mut Twin, frame_base: u64) -> (Ran, u64) {
        let mut reducer = FrameReducer::new(opened.config.belt.clone());
        let mut last_index = 0u64;
        let mut gone = false;
        let ran =
            flowtwin_pipeline::run(opened.source.as_ref(), &opened.config, &self.halt, |out| {
                if !self.tell(PipelineEvent::Frame(reducer.reduce(&out))) {
                    gone = true;
                    return Flow::Stop;
                }
                last_index = out.index;
                twin.draw(out, frame_base, &self.to_record, &self.log);
                Flow::Continue
            });
        let ran = match ran {
            _ if gone => Ran::Gone,
            Ok((summary, _)) => Ran::Ended(summary.frames),
            Err(e) => Ran::Failed(e.to_string()),
        };
        (ran, last_index + 1)
    }

    /// Waits `wait`, waking early when the service stops.
    fn nap(&self, wait: Duration) {
        let until = Instant::now() + wait;
        while !self.halted() {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            std::thread::sleep(NAP_STEP.min(left));
        }
    }
}

/// How a run of a source ended.
enum Ran {
    /// At the source's end, after this many frames.
    Ended(usize),
    Failed(String),
    /// The conveyor's task is gone (the service stops).
    Gone,
}

/// The conveyor's twin: a recording made when its first source opens (its scene is the source's
/// calibration), made again after it failed.
struct Twin {
    options: Option<RecorderOptions>,
    recorder: Option<Recorder>,
    /// It could not be made: no twin for this service.
    refused: bool,
}

impl Twin {
    fn new(options: Option<RecorderOptions>) -> Twin {
        Twin {
            options,
            recorder: None,
            refused: false,
        }
    }

    fn open(&mut self, config: &PipelineConfig, log: &Log) {
        if self.recorder.is_some() || self.refused {
            return;
        }
        let Some(opts) = &self.options else {
            return;
        };
        let scene =
            SceneInfo::from_calibration(&config.calibration).with_colors(&config.geometry.surface);
        match Recorder::new(opts, &scene) {
            Ok(r) => {
                for url in r.live_urls() {
                    log.info(format_args!("twin live at {url}"));
                }
                self.recorder = Some(r);
            }
            Err(e) => {
                self.refused = true;
                log.warn(format_args!("no twin: {e}"));
            }
        }
    }

    /// Draws a frame, numbered on from `base`, and the lines waiting for the twin's log.
    fn draw(
        &mut self,
        mut out: FrameOutput,
        base: u64,
        lines: &std_mpsc::Receiver<String>,
        log: &Log,
    ) {
        let lines: Vec<String> = lines.try_iter().collect();
        let Some(rec) = self.recorder.as_mut() else {
            return;
        };
        out.index += base;
        out.metrics.frame = out.index;
        let mut failed = rec.log_frame(&out).err();
        for l in &lines {
            if failed.is_none() {
                failed = rec.log_warning(out.index, l).err();
            }
        }
        if let Some(e) = failed {
            log.warn(format_args!("the twin stops: {e}"));
            self.recorder = None;
        }
    }

    fn finish(self, log: &Log) {
        if let Some(rec) = self.recorder
            && let Err(e) = rec.finish()
        {
            log.warn(format_args!("the twin's recording: {e}"));
        }
    }
}
