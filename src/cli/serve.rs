//! `flowtwin serve`: the plant service. One process for one or several conveyors (a pipeline thread
//! each), their measurements, totals and alarms over MQTT, OPC UA and Modbus TCP, their twins streamed
//! to Rerun. Here: the command line, the embedded broker and the viewer server when asked; the site
//! file becomes the plan and the plan the service in `flowtwin_plant`.

use std::path::PathBuf;
use std::time::Duration;

use flowtwin_plant::capacity;
use flowtwin_plant::config::{SiteConfig, SourceSpec};
use flowtwin_plant::lock::StateLock;
use flowtwin_plant::log::LogFormat;
use flowtwin_plant::{Links, Log, ServicePlan, ServiceSummary};

use super::interrupt::Interrupt;
use super::options::ServerArgs;
use super::values;

const EXAMPLES: &str = "\
Examples:
  flowtwin serve                                  a simulated conveyor, an embedded broker on 127.0.0.1:1883
  mosquitto_sub -t 'flowtwin/#' -v                watch what it publishes
  flowtwin serve --config site.toml               the conveyors and broker of a site file (docs/formats.md)
  flowtwin serve --config site.toml --duration 60
  flowtwin serve --config site.toml --check       check a site file; start nothing
  (site.toml with [opcua] / [modbus]: OPC UA on opc.tcp://127.0.0.1:4840, Modbus TCP on 127.0.0.1:5020)";

/// The embedded broker ends with the process: the moment it gets to hand the last messages (each
/// conveyor's `offline`) to its subscribers.
const BROKER_FLUSH: Duration = Duration::from_millis(500);

#[derive(Debug, clap::Args)]
#[command(after_long_help = EXAMPLES)]
pub struct ServeArgs {
    /// The site file: site name, state directory, broker, OPC UA and Modbus servers, shifts,
    /// conveyors (docs/formats.md).
    ///
    /// Without it: one simulated conveyor (sim:high-speed, real time) and an embedded MQTT broker on
    /// 127.0.0.1:1883.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Stop cleanly after this many seconds (default: run until Ctrl-C or SIGTERM).
    #[arg(long, value_name = "S", value_parser = values::seconds)]
    pub duration: Option<f64>,
    /// Keep the totals here instead of the site file's state_dir.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Where the embedded broker listens when the site names none (default: the site file's
    /// [mqtt] listen, 127.0.0.1:1883).
    #[arg(long, value_name = "HOST:PORT")]
    pub mqtt_listen: Option<String>,
    /// Check the site file (every value, the CA file, the endpoints) and say what it would run;
    /// start nothing, hold no lock. Exit 0 when it can be used.
    #[arg(long)]
    pub check: bool,
    /// Print the summary at the stop as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// How the log on stderr is written: `human` lines, or `json`, one object per line (timestamp,
    /// level, target, conveyor, message) for journald and log shippers. `RUST_LOG` picks the events.
    #[arg(long, value_name = "FORMAT", default_value_t = LogFormat::Human, value_parser = values::choice::<LogFormat>())]
    pub log_format: LogFormat,
    /// The gRPC server the conveyors' twins stream into and the web viewer showing them side by side.
    #[command(flatten)]
    pub server: ServerArgs,
}

pub fn run(args: ServeArgs) -> anyhow::Result<std::process::ExitCode> {
    flowtwin_plant::log::install("flowtwin serve", args.log_format)?;
    let log = Log::site();
    // The stop writes the totals: a second Ctrl-C does not cut it short.
    let interrupt = Interrupt::install_patient().unwrap_or_else(|e| {
        log.warn(format_args!(
            "Ctrl-C will not stop the service cleanly: {e}"
        ));
        Interrupt::never()
    });
    let config = load_site(&args)?;
    let file = args
        .config
        .as_ref()
        .map_or_else(|| "the site".into(), |p| p.display().to_string());
    // A site this machine cannot run is refused before anything starts.
    let need = capacity::check(&config, capacity::Machine::this(), &file)?;
    if args.check {
        return check(&config, &file, need);
    }
    // One service per state directory, held before any port is bound or message sent.
    let _lock = StateLock::acquire(&config.site.state_dir)?;
    raise_open_files_limit(&log);
    // The twins: streamed to the site file's viewer, or into a gRPC server of our own (with the web
    // viewer) when asked.
    let hub = host_twins(&args.server, &config, &file, &log)?;
    let twins_url = hub
        .as_ref()
        .map(|h| h.grpc_url.clone())
        .or_else(|| config.rerun.as_ref().map(|r| r.connect.clone()));
    // Without a broker named, the embedded one.
    let embedded = config.mqtt.enabled && config.mqtt.url.is_none();
    let broker_url = broker_url(&config, &log)?;
    let links = Links {
        broker_url: broker_url.clone(),
        twins_url,
    };
    let plan = ServicePlan::from_site(&config, &file, links)?;
    let site_name = config.site.name.get_ref();
    log.info(format_args!(
        "site {site_name}: {} conveyor(s), a measurement every {} s{}, totals in {}",
        plan.conveyors.len(),
        config.mqtt.publish_every_s,
        broker_url.as_ref().map_or_else(
            || ", no MQTT".to_string(),
            |u| format!(" to {u} under {}/{site_name}/", config.mqtt.topic_prefix)
        ),
        config.site.state_dir.display()
    ));
    let duration = args.duration.map(Duration::from_secs_f64);
    let (watched, watch) = tell_a_repeated_signal(interrupt.clone(), log.clone());
    let summary = flowtwin_plant::serve(plan, log, interrupt.flag(), duration);
    watched.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = watch.join();
    let summary = summary?;
    drop(hub);
    if embedded {
        std::thread::sleep(BROKER_FLUSH);
    }
    print_summary(&summary, args.json)?;
    Ok(interrupt.exit_status().map_or(
        std::process::ExitCode::SUCCESS,
        std::process::ExitCode::from,
    ))
}

/// Says once, on a thread of its own, that a second signal came while the service stops (or, for
/// a stop quicker than the look, once it is over). Setting the flag returned ends the thread.
fn tell_a_repeated_signal(
    interrupt: Interrupt,
    log: Log,
) -> (
    std::sync::Arc<std::sync::atomic::AtomicBool>,
    std::thread::JoinHandle<()>,
) {
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let d = done.clone();
    let thread = std::thread::spawn(move || {
        loop {
            let finished = d.load(std::sync::atomic::Ordering::Relaxed);
            if interrupt.repeated() {
                log.warn(
                    "stopping already: the last period and the totals are written first (a third signal ends the process at once)",
                );
                return;
            }
            if finished {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    (done, thread)
}

/// The site file (or the default site) with the command line's overrides.
fn load_site(args: &ServeArgs) -> anyhow::Result<SiteConfig> {
    let presets = |s: &SourceSpec| match s {
        SourceSpec::Sim { preset, .. } => flowtwin_sim::SceneConfig::preset(preset)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        _ => Ok(()),
    };
    let mut config = match &args.config {
        Some(p) => SiteConfig::load(p, &presets)?,
        None => SiteConfig::demo(),
    };
    for w in &config.warnings {
        Log::site().warn(w);
    }
    if let Some(d) = &args.state_dir {
        config.site.state_dir = d.clone();
    }
    if let Some(l) = &args.mqtt_listen {
        config.mqtt.listen = l.clone();
    }
    Ok(config)
}

/// The broker the links connect to: the site's, or the embedded one started here (none without
/// MQTT).
fn broker_url(config: &SiteConfig, log: &Log) -> anyhow::Result<Option<String>> {
    Ok(match (&config.mqtt.url, config.mqtt.enabled) {
        (_, false) => None,
        (Some(u), true) => Some(u.get_ref().clone()),
        (None, true) => {
            let user = config
                .mqtt
                .username
                .as_deref()
                .zip(config.mqtt.password.as_deref());
            let addr =
                flowtwin_plant::broker::start_embedded(&config.mqtt.listen, user, log.clone())?;
            log.info(format_args!("embedded MQTT broker on {addr}"));
            Some(format!("mqtt://{addr}"))
        }
    })
}

/// A gRPC server of our own (and the web viewer) for the twins, when asked: one viewer for the whole
/// site, so not beside the site file's `[rerun] connect`.
fn host_twins(
    server: &ServerArgs,
    config: &SiteConfig,
    file: &str,
    log: &Log,
) -> anyhow::Result<Option<flowtwin_viz::ViewerHub>> {
    if !server.any() {
        return Ok(None);
    }
    if config.rerun.is_some() {
        anyhow::bail!(
            "{file}: [rerun] connect and --serve-web/--serve-grpc: the twins go to one viewer; \
             drop one (a viewer of the served gRPC stream opens it with `rerun --connect`)"
        );
    }
    let hub = flowtwin_viz::ViewerHub::host(
        server.bind,
        server.grpc_port,
        server.web(),
        &server.grpc_history,
    )?;
    log.info(format_args!("twins served at {}", hub.grpc_url));
    if let Some(u) = &hub.web_url {
        log.info(format_args!("web viewer at {u}"));
    }
    Ok(Some(hub))
}

/// Every MQTT link, OPC UA session, Modbus connection, camera and file is a file descriptor: the
/// soft limit (often 1024) is raised to the hard one, so that a busy site reaches its own connection
/// limits (which refuse one client) long before the process's (which would fail them all).
#[cfg(unix)]
fn raise_open_files_limit(log: &Log) {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit and setrlimit get a valid pointer to a struct of the kind they take.
    let raised = unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit) != 0 || limit.rlim_cur >= limit.rlim_max
        {
            return;
        }
        // An unlimited hard limit still caps the soft one at the kernel's nr_open (1 << 20 by default).
        let wanted = libc::rlimit {
            rlim_cur: if limit.rlim_max == libc::RLIM_INFINITY {
                1 << 20
            } else {
                limit.rlim_max
            },
            rlim_max: limit.rlim_max,
        };
        libc::setrlimit(libc::RLIMIT_NOFILE, &wanted) == 0
    };
    if !raised {
        log.warn(format_args!(
            "the open-files limit stays at {}: {}",
            limit.rlim_cur,
            std::io::Error::last_os_error()
        ));
    }
}

#[cfg(not(unix))]
fn raise_open_files_limit(_log: &Log) {}

/// `serve --check`: the plan the site file makes, said on stdout; nothing started.
fn check(
    config: &SiteConfig,
    file: &str,
    need: capacity::Footprint,
) -> anyhow::Result<std::process::ExitCode> {
    let broker = match (&config.mqtt.url, config.mqtt.enabled) {
        (_, false) => None,
        (Some(u), true) => Some(u.get_ref().clone()),
        (None, true) => Some(format!("mqtt://{}", config.mqtt.listen)),
    };
    let links = Links {
        broker_url: broker.clone(),
        twins_url: config.rerun.as_ref().map(|r| r.connect.clone()),
    };
    let plan = ServicePlan::from_site(config, file, links)?;
    out!("{file}: can be used");
    out!("  site {}", config.site.name.get_ref());
    for (c, section) in plan.conveyors.iter().zip(&config.conveyor) {
        out!("  conveyor {}: {}", c.name, section.source.get_ref());
    }
    out!(
        "  MQTT: {}",
        match (&broker, config.mqtt.url.is_none()) {
            (None, _) => "none".to_string(),
            (Some(u), true) => format!("embedded broker on {u}"),
            (Some(u), false) => u.clone(),
        }
    );
    if let Some(o) = &plan.opcua {
        out!("  OPC UA on {}", o.listen);
    }
    if let Some(m) = &plan.modbus {
        out!("  Modbus TCP on {}", m.listen);
    }
    out!(
        "  needs about {:.2} cores and {:.0} MB (at most {} conveyors per service)",
        need.cores,
        need.memory_mb,
        capacity::MAX_CONVEYORS
    );
    let dir = &config.site.state_dir;
    match StateLock::holder_of(dir) {
        Some(holder) => out!(
            "  state_dir {}: in use by a running flowtwin serve ({holder}): a second one would be refused",
            dir.display()
        ),
        None => out!("  state_dir {}", dir.display()),
    }
    Ok(std::process::ExitCode::SUCCESS)
}

fn print_summary(summary: &ServiceSummary, json: bool) -> anyhow::Result<()> {
    if json {
        out!("{}", serde_json::to_string_pretty(summary)?);
        return Ok(());
    }
    for c in &summary.conveyors {
        out!(
            "{}: {} frames, total {:.3} m³ / {:.3} t{}",
            c.name,
            c.frames,
            c.total_m3,
            c.total_t,
            if c.unsent > 0 {
                format!(", {} messages the broker did not acknowledge", c.unsent)
            } else {
                String::new()
            }
        );
    }
    Ok(())
}
