//! The service's life: start every part in the order a failure is cheapest (the totals, the servers
//! that bind ports, the links, the conveyors), run the clock until the shutdown signal, then stop in
//! the order that loses nothing (the last period, the pipelines, the servers, the totals, the links'
//! `offline`).

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use chrono::Utc;
use serde::Serialize;
use tokio::sync::mpsc;
use tokio::task::{JoinHandle, JoinSet};
use tokio_util::sync::CancellationToken;

use crate::alarms::AlarmBoard;
use crate::board::Board;
use crate::clock::Clock;
use crate::config::AlarmSettings;
use crate::conveyor::{Command, Conveyor, Inbox, State, Stopped};
use crate::log::Log;
use crate::measurement::offline_status;
use crate::modbus::ModbusError;
use crate::mqtt::{Message, MqttError, MqttLink};
use crate::opcua::OpcUaError;
use crate::pipeline::Pipeline;
use crate::plan::{ConveyorPlan, ServicePlan};
use crate::totals::{Resumed, Totaliser, TotalsError, TotalsStore};
use crate::{modbus, opcua};

/// Frames waiting for their conveyor's task at most; beyond it the pipeline waits.
const FRAMES_QUEUED: usize = 256;
/// Speed messages waiting at most; beyond it the oldest value is lost, the next one follows.
const SPEEDS_QUEUED: usize = 64;
/// How long the servers' sessions get to close at the stop.
const SERVERS_CLOSE: Duration = Duration::from_secs(2);
/// How long each link gets to have its last messages acknowledged at the stop.
const LINK_CLOSE: Duration = Duration::from_secs(3);
/// How often the stop flag is looked at: a signal handler sets it, and nothing can wake a task
/// from there.
const FLAG_POLL: Duration = Duration::from_millis(50);

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Totals(#[from] TotalsError),
    #[error(transparent)]
    OpcUa(#[from] OpcUaError),
    #[error(transparent)]
    Modbus(#[from] ModbusError),
    #[error(transparent)]
    Mqtt(#[from] MqttError),
    #[error("{conveyor}: cannot start its thread: {source}")]
    Thread {
        conveyor: String,
        source: std::io::Error,
    },
    #[error("cannot start the service's runtime: {0}")]
    Runtime(std::io::Error),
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

/// Runs the service on a runtime of its own until `stop` is set (Ctrl-C, SIGTERM) or `duration` has
/// passed since the call. `log` gets every line for the console.
pub fn serve(
    plan: ServicePlan,
    log: Log,
    stop: &AtomicBool,
    duration: Option<Duration>,
) -> Result<ServiceSummary, ServiceError> {
    let deadline = duration.map(|d| Instant::now() + d);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("flowtwin-serve")
        .enable_all()
        .build()
        .map_err(ServiceError::Runtime)?;
    let summary = runtime.block_on(run(plan, log, stopped(stop, deadline)));
    // A client that holds a session open past the servers' stop is left behind.
    runtime.shutdown_timeout(SERVERS_CLOSE);
    summary
}

/// Resolves once `flag` is set or `deadline` has passed.
async fn stopped(flag: &AtomicBool, deadline: Option<Instant>) {
    loop {
        let left = deadline.map(|d| d.saturating_duration_since(Instant::now()));
        if flag.load(Ordering::Relaxed) || left.is_some_and(|l| l.is_zero()) {
            return;
        }
        tokio::time::sleep(left.map_or(FLAG_POLL, |l| l.min(FLAG_POLL))).await;
    }
}

/// Runs the service until `shutdown` resolves.
pub async fn run(
    plan: ServicePlan,
    log: Log,
    shutdown: impl Future<Output = ()>,
) -> Result<ServiceSummary, ServiceError> {
    let ServicePlan {
        conveyors,
        state_dir,
        shifts,
        publish_every_s,
        alarms,
        opcua: opcua_plan,
        modbus: modbus_plan,
    } = plan;
    let mut board = Board::new();
    let mut opened = Vec::new();
    for c in &conveyors {
        let (totaliser, set_aside) = open_totals(&state_dir, &c.name, &shifts, &log)?;
        let (index, resets) = board.add(&c.name, totaliser.clone());
        opened.push(Start {
            index,
            totaliser,
            set_aside,
            resets,
        });
    }
    let board = Arc::new(board);
    // OPC UA and Modbus listen before the first frame: a port in use stops the start.
    let servers = Servers::start(opcua_plan.as_ref(), modbus_plan.as_ref(), &board, &log).await?;
    let shared = Shared {
        board,
        alarms,
        halt: Arc::new(AtomicBool::new(false)),
        log,
    };
    let mut running = Vec::new();
    for (c, start) in conveyors.into_iter().zip(opened) {
        match start_conveyor(c, start, &shared) {
            Ok(r) => running.push(r),
            Err(e) => {
                // The conveyors already started end before the error is told.
                shared.halt.store(true, Ordering::Relaxed);
                stop_conveyors(running).await;
                servers.stop().await;
                return Err(e);
            }
        }
    }
    let period = Duration::from_secs_f64(publish_every_s);
    let periods = run_clock(period, &running, shutdown).await;
    // The pipelines' own stop: the clock has closed the last period.
    shared.halt.store(true, Ordering::Relaxed);
    let stopped = stop_conveyors(running).await;
    // The OPC UA and Modbus servers stop before the totals are written for the last time.
    servers.stop().await;
    Ok(ServiceSummary {
        periods,
        conveyors: finish_all(stopped).await,
    })
}

/// A conveyor's totals, resumed from its file; whether the file was set aside.
fn open_totals(
    state_dir: &std::path::Path,
    conveyor: &str,
    shifts: &[(u32, u32)],
    log: &Log,
) -> Result<(Totaliser, bool), TotalsError> {
    let log = log.of(conveyor);
    let (store, resumed) = TotalsStore::open(state_dir, conveyor, shifts)?;
    let path = store.path().display().to_string();
    match &resumed {
        Resumed::New => log.info(format_args!("new totals in {path}")),
        Resumed::From(when) => log.info(format_args!(
            "totals resumed from {path} (written {when}): {:.3} m³, {:.3} t",
            store.totals.total_m3, store.totals.total_t
        )),
        Resumed::SetAside { path: kept, reason } => log.warn(format_args!(
            "{path}: {reason}; kept as {} and the totals start again from 0",
            kept.display()
        )),
    }
    let set_aside = matches!(resumed, Resumed::SetAside { .. });
    Ok((Totaliser::new(store), set_aside))
}

/// The OPC UA and Modbus servers: their tasks and their stop.
struct Servers {
    stop: CancellationToken,
    tasks: JoinSet<()>,
}

impl Servers {
    /// Binds and starts the servers the site names; on an error, those already started stop.
    async fn start(
        opcua_plan: Option<&opcua::OpcUaPlan>,
        modbus_plan: Option<&modbus::ModbusPlan>,
        board: &Arc<Board>,
        log: &Log,
    ) -> Result<Servers, ServiceError> {
        let mut servers = Servers {
            stop: CancellationToken::new(),
            tasks: JoinSet::new(),
        };
        match servers.bind(opcua_plan, modbus_plan, board, log).await {
            Ok(()) => Ok(servers),
            Err(e) => {
                servers.stop().await;
                Err(e)
            }
        }
    }

    async fn bind(
        &mut self,
        opcua_plan: Option<&opcua::OpcUaPlan>,
        modbus_plan: Option<&modbus::ModbusPlan>,
        board: &Arc<Board>,
        log: &Log,
    ) -> Result<(), ServiceError> {
        let (stop, tasks) = (&self.stop, &mut self.tasks);
        if let Some(p) = opcua_plan {
            let url = opcua::start(p, board.clone(), log.clone(), stop.clone(), tasks).await?;
            log.info(format_args!("OPC UA server at {url}"));
        }
        if let Some(p) = modbus_plan {
            let addr = modbus::start(p, board.clone(), log.clone(), stop.clone(), tasks).await?;
            log.info(format_args!("Modbus TCP server on {addr}"));
        }
        Ok(())
    }

    async fn stop(self) {
        self.stop.cancel();
        // Sessions get a moment to close; a client that does not answer is left behind.
        let _ = tokio::time::timeout(SERVERS_CLOSE, self.tasks.join_all()).await;
    }
}

/// What every conveyor's start takes from the service.
struct Shared {
    board: Arc<Board>,
    alarms: AlarmSettings,
    /// The pipelines' stop.
    halt: Arc<AtomicBool>,
    log: Log,
}

/// A conveyor's place on the board and its totals, opened before anything starts.
struct Start {
    index: usize,
    totaliser: Totaliser,
    set_aside: bool,
    /// Who reset its totaliser.
    resets: mpsc::UnboundedReceiver<String>,
}

/// A running conveyor: its task and its thread.
struct Running {
    commands: mpsc::UnboundedSender<Command>,
    task: JoinHandle<Stopped>,
    thread: std::thread::JoinHandle<()>,
}

/// Starts a conveyor's link, pipeline thread and task.
fn start_conveyor(c: ConveyorPlan, s: Start, shared: &Shared) -> Result<Running, ServiceError> {
    let log = shared.log.of(&c.name);
    let (speeds_tx, incoming) = mpsc::channel(SPEEDS_QUEUED);
    let link = match c.mqtt {
        Some(m) => {
            let speeds = c.speed.is_some().then_some(speeds_tx);
            let link = MqttLink::start(m.settings, log.clone(), speeds)?;
            Some((link, m.topics))
        }
        None => None,
    };
    let (events, pipeline) = mpsc::channel(FRAMES_QUEUED);
    let (to_record, record_rx) = std::sync::mpsc::channel();
    let to_record = c.recorder.is_some().then_some(to_record);
    let thread = Pipeline {
        log: log.clone(),
        live: c.live,
        opener: c.opener,
        twin: c.recorder,
        halt: shared.halt.clone(),
        events,
        to_record: record_rx,
    }
    .spawn(&c.name)
    .map_err(|source| ServiceError::Thread {
        conveyor: c.name.clone(),
        source,
    })?;
    let (commands, commands_rx) = mpsc::unbounded_channel();
    let conveyor = Conveyor {
        name: c.name,
        index: s.index,
        log,
        density_t_m3: c.density_t_m3,
        alarms: AlarmBoard::new(c.limits, shared.alarms),
        totaliser: s.totaliser,
        board: shared.board.clone(),
        link,
        speed: c.speed,
        to_record,
        set_aside: s.set_aside,
        state: State::default(),
    };
    let inbox = Inbox {
        commands: commands_rx,
        pipeline,
        resets: s.resets,
        incoming,
    };
    Ok(Running {
        commands,
        task: tokio::spawn(conveyor.run(inbox)),
        thread,
    })
}

/// The clock: closes a period on every boundary, and the last one when `shutdown` resolves.
/// Returns the periods closed.
async fn run_clock(
    period: Duration,
    conveyors: &[Running],
    shutdown: impl Future<Output = ()>,
) -> u64 {
    let mut clock = Clock::start(period);
    let close = |p| {
        for c in conveyors {
            // A conveyor whose task ended has nothing to close.
            let _ = c.commands.send(Command::Close(p));
        }
    };
    tokio::pin!(shutdown);
    let mut periods = 0u64;
    loop {
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            p = clock.tick() => {
                if let Some(step) = p.clock_step_s {
                    crate::log::Log::site().warn(format_args!(
                        "the wall clock stepped by {step:+.3} s: periods keep their length, their times follow the new clock"
                    ));
                }
                close(p);
                periods += 1;
            }
        }
    }
    if let Some(p) = clock.stop() {
        close(p);
        periods += 1;
    }
    periods
}

/// Tells every conveyor to stop (after what the clock already told it) and waits for its task and
/// its pipeline's thread (the twin's recording is finished there).
async fn stop_conveyors(running: Vec<Running>) -> Vec<Stopped> {
    for r in &running {
        let _ = r.commands.send(Command::Stop);
    }
    let mut stopped = Vec::new();
    for r in running {
        if let Ok(s) = r.task.await {
            stopped.push(s);
        }
        // A thread that panicked has already said why on stderr.
        let _ = tokio::task::spawn_blocking(move || r.thread.join()).await;
    }
    stopped
}

/// Finishes every stopped conveyor at once (each link gets its own time to close).
async fn finish_all(stopped: Vec<Stopped>) -> Vec<ConveyorSummary> {
    let finishing: Vec<JoinHandle<ConveyorSummary>> = stopped
        .into_iter()
        .map(|s| tokio::spawn(finish(s)))
        .collect();
    let mut summaries = Vec::new();
    for f in finishing {
        // A task that panicked has already said why on stderr.
        if let Ok(c) = f.await {
            summaries.push(c);
        }
    }
    summaries
}

/// Writes a stopped conveyor's totals and closes its link with `offline`.
async fn finish(s: Stopped) -> ConveyorSummary {
    let totaliser = s.totaliser.clone();
    let saved = tokio::task::spawn_blocking(move || totaliser.save()).await;
    if let Ok(Err(e)) = saved {
        s.log.error(format_args!("the totals were not saved: {e}"));
    }
    let unsent = match s.link {
        Some((link, topics)) => {
            let offline = Message {
                topic: topics.status,
                payload: offline_status(Utc::now()),
                retain: true,
            };
            link.close(vec![offline], LINK_CLOSE).await
        }
        None => 0,
    };
    let totals = s.totaliser.totals();
    ConveyorSummary {
        name: s.name,
        frames: s.frames,
        total_m3: totals.total_m3,
        total_t: totals.total_t,
        unsent,
    }
}
