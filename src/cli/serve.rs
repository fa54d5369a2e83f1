//! `flowtwin serve`: the plant service. One process for one or several conveyors (a pipeline thread
//! each), their measurements, totals and alarms over MQTT, OPC UA and Modbus TCP, their twins streamed
//! to Rerun.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use clap::Parser;

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_pipeline::PipelineConfig;
use flowtwin_plant::config::{
    ConveyorSection, SiteConfig, SourceSpec, listen_addr, parse_opcua_endpoint,
};
use flowtwin_plant::modbus::ModbusPlan;
use flowtwin_plant::mqtt::{MqttLink, MqttSettings};
use flowtwin_plant::opcua::OpcUaPlan;
use flowtwin_plant::speed::{SpeedCell, SpeedFromTopic};
use flowtwin_plant::{ConveyorPlan, OpenedSource, ServicePlan, SourceOpener};
use flowtwin_sim::endless::EndlessSim;
use flowtwin_viz::RecorderOptions;

use super::interrupt::Interrupt;

use super::options::{DetectorArgs, GeometryArgs, ServerArgs};
use super::values;
use flowtwin_io::recorded::{RecordedInput, Recording};

const EXAMPLES: &str = "\
Examples:
  flowtwin serve                                  a simulated conveyor, an embedded broker on 127.0.0.1:1883
  mosquitto_sub -t 'flowtwin/#' -v                watch what it publishes
  flowtwin serve --config site.toml               the conveyors and broker of a site file (docs/formats.md)
  flowtwin serve --config site.toml --duration 60
  (site.toml with [opcua] / [modbus]: OPC UA on opc.tcp://127.0.0.1:4840, Modbus TCP on 127.0.0.1:5020)";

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
    /// Print the summary at the stop as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// The gRPC server the conveyors' twins stream into and the web viewer showing them side by side.
    #[command(flatten)]
    pub server: ServerArgs,
}

/// The run command's detector and geometry defaults, as `flowtwin run` has them.
#[derive(Debug, Parser)]
struct Defaults {
    #[command(flatten)]
    detector: DetectorArgs,
    #[command(flatten)]
    geometry: GeometryArgs,
}

/// A conveyor's opened source, its pipeline settings and the remarks on it.
type Opened = (
    Arc<dyn flowtwin_io::FrameSource>,
    PipelineConfig,
    Vec<String>,
);

/// Opens one conveyor's source as its site file says.
struct Opener {
    name: String,
    spec: SourceSpec,
    conveyor: ConveyorSection,
    speed: Option<SpeedCell>,
    /// The belt tared on a simulated conveyor's empty belt, once.
    tared: Mutex<Option<BeltProfile>>,
}

impl Opener {
    fn base_config(&self, calibration: Calibration) -> PipelineConfig {
        let d = Defaults::parse_from(["serve"]);
        let mut geometry = d.geometry.params();
        geometry.surface.keep_mm = Some(self.conveyor.conveyor_m * 1000.0);
        let mut config = PipelineConfig::new(d.detector.params(), geometry, calibration);
        config.bulk_density_kg_m3 = self.conveyor.density_t_m3.map(|d| d * 1000.0);
        config.workers = self.conveyor.workers;
        config.realtime = self.conveyor.realtime;
        config
    }

    fn belt(&self) -> Result<Option<BeltProfile>, String> {
        self.conveyor
            .belt
            .as_deref()
            .map(|p| BeltProfile::load(p).map_err(|e| e.to_string()))
            .transpose()
    }
}

impl SourceOpener for Opener {
    fn open(&self, stop: &AtomicBool) -> Result<OpenedSource, String> {
        let (source, mut config, warnings): (Arc<dyn flowtwin_io::FrameSource>, _, _) =
            match &self.spec {
                SourceSpec::Sim { preset, seed } => {
                    let sim = EndlessSim::new(preset, *seed).map_err(|e| e.to_string())?;
                    let mut config = self.base_config(sim.calibration().clone());
                    config.belt = self.belt()?;
                    if config.belt.is_none() {
                        let mut tared = self.tared.lock().unwrap_or_else(|p| p.into_inner());
                        if tared.is_none() {
                            let first = sim.first_chunk().map_err(|e| e.to_string())?;
                            let t = flowtwin_sim::tare::tare_simulated(
                                &first,
                                &config,
                                flowtwin_pipeline::tare::DEFAULT_STEP_MM,
                                stop,
                            )
                            .map_err(|e| format!("cannot tare the simulated empty belt: {e}"))?;
                            *tared = Some(t.belt);
                        }
                        config.belt = tared.clone();
                    }
                    (Arc::new(sim), config, Vec::new())
                }
                SourceSpec::Frames(dir) => self.open_recorded(Recording::Frames(dir.clone()))?,
                SourceSpec::Video(url) => self.open_recorded(Recording::Video(url.clone()))?,
            };
        let source = match &self.speed {
            Some(cell) => Arc::new(SpeedFromTopic::new(source, cell.clone())) as Arc<_>,
            None => source,
        };
        config.limit = None;
        Ok(OpenedSource {
            source,
            config,
            warnings,
        })
    }
}

impl Opener {
    /// Opens the conveyor's frames directory or video, with its pipeline settings and remarks.
    fn open_recorded(&self, recording: Recording) -> Result<Opened, String> {
        let input = self.recorded(recording).open().map_err(|e| e.to_string())?;
        let mut config = self.base_config(input.calibration.clone());
        config.belt = self.belt()?;
        let mut warnings = input.warnings;
        if config.belt.is_none() {
            warnings.push(format!(
                "no belt profile (belt = \"belt.toml\" from `flowtwin tare`): {} measures no cross-section",
                self.name
            ));
        }
        Ok((input.source, config, warnings))
    }

    /// The conveyor's frames directory or video, as its site file names them.
    fn recorded(&self, recording: Recording) -> RecordedInput {
        let c = &self.conveyor;
        let mut input = RecordedInput::new(recording);
        input.calibration = c.calibration.clone();
        input.fps = c.fps;
        input.speed_m_s = c.speed_m_s;
        input.speed_csv = c.speed_csv.clone();
        // A speed from a topic replaces the frames' own: any valid one opens the input.
        if self.speed.is_some() {
            input.speed_m_s = Some(1.0);
        }
        if let Recording::Video(v) = &input.recording
            && v.starts_with("/dev/video")
        {
            input.video_format = Some("v4l2".into());
        }
        input
    }
}

pub fn run(args: ServeArgs) -> anyhow::Result<std::process::ExitCode> {
    let interrupt = Interrupt::install().unwrap_or_else(|e| {
        eprintln!("flowtwin serve: warning: Ctrl-C will not stop the service cleanly: {e}");
        Interrupt::never()
    });
    let presets = |s: &SourceSpec| match s {
        SourceSpec::Sim { preset, .. } => flowtwin_sim::SceneConfig::preset(preset)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        _ => Ok(()),
    };
    let mut site = match &args.config {
        Some(p) => SiteConfig::load(p, &presets)?,
        None => SiteConfig::demo(),
    };
    if let Some(d) = &args.state_dir {
        site.site.state_dir = d.clone();
    }
    if let Some(l) = &args.mqtt_listen {
        site.mqtt.listen = l.clone();
    }
    let log = |line: &str| eprintln!("flowtwin serve: {line}");
    let site_name = site.site.name.get_ref().clone();
    let site_file = || {
        args.config
            .as_ref()
            .map_or_else(|| "the site".into(), |p| p.display().to_string())
    };
    let opcua = match &site.opcua {
        Some(o) => {
            let (mut host, listen) = parse_opcua_endpoint(o.endpoint.get_ref())
                .map_err(|e| anyhow::anyhow!("{}: opcua.endpoint: {e}", site_file()))?;
            if listen.ip().is_unspecified() {
                // Listening everywhere: the URLs name this machine.
                host = opcua::crypto::X509Data::computer_hostnames()
                    .into_iter()
                    .next()
                    .unwrap_or_else(|| "localhost".into());
            }
            Some(OpcUaPlan {
                listen,
                host,
                users: o
                    .user
                    .iter()
                    .map(|u| (u.name.get_ref().clone(), u.password.clone()))
                    .collect(),
                trust_client_certs: o.trust_client_certs,
                pki_dir: o
                    .pki_dir
                    .clone()
                    .unwrap_or_else(|| site.site.state_dir.join("opcua-pki")),
                max_sessions: o.max_sessions,
                site: site_name.clone(),
            })
        }
        None => None,
    };
    let modbus = match &site.modbus {
        Some(m) => Some(ModbusPlan {
            listen: listen_addr(m.listen.get_ref()).map_err(|e| {
                anyhow::anyhow!(
                    "{}: modbus.listen: `{}`: {e}",
                    site_file(),
                    m.listen.get_ref()
                )
            })?,
        }),
        None => None,
    };
    // The twins: streamed to the site file's viewer, or into a gRPC server of our own (with the web
    // viewer) when asked; one recording for the site, each conveyor under its prefix.
    let hub = if args.server.any() {
        if site.rerun.is_some() {
            anyhow::bail!(
                "{}: [rerun] connect and --serve-web/--serve-grpc: the twins go to one viewer; \
                 drop one (a viewer of the served gRPC stream opens it with `rerun --connect`)",
                site_file()
            );
        }
        let hub = flowtwin_viz::ViewerHub::host(
            args.server.bind,
            args.server.grpc_port,
            args.server.web(),
            &args.server.grpc_history,
        )?;
        log(&format!("twins served at {}", hub.grpc_url));
        if let Some(u) = &hub.web_url {
            log(&format!("web viewer at {u}"));
        }
        Some(hub)
    } else {
        None
    };
    let twins_to = hub
        .as_ref()
        .map(|h| h.grpc_url.clone())
        .or_else(|| site.rerun.as_ref().map(|r| r.connect.clone()));
    let recording_id = format!(
        "{site_name}-{:x}",
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs())
    );
    let prefixes: Vec<String> = site
        .conveyor
        .iter()
        .map(|c| format!("{site_name}/{}", c.name.get_ref()))
        .collect();
    // Without a broker named, the embedded one.
    let embedded = site.mqtt.enabled && site.mqtt.url.is_none();
    let url = match (&site.mqtt.url, site.mqtt.enabled) {
        (_, false) => None,
        (Some(u), true) => Some(u.get_ref().clone()),
        (None, true) => {
            let addr = flowtwin_plant::broker::start_embedded(&site.mqtt.listen)?;
            log(&format!("embedded MQTT broker on {addr}"));
            Some(format!("mqtt://{addr}"))
        }
    };
    let ca_pem =
        match &site.mqtt.ca_file {
            Some(p) => Some(std::fs::read(p).map_err(|e| {
                anyhow::anyhow!("{}: [mqtt] ca_file: cannot read: {e}", p.display())
            })?),
            None => None,
        };
    let shifts = site.shift_starts();
    let mut conveyors = Vec::new();
    for c in &site.conveyor {
        let name = c.name.get_ref().clone();
        let spec = SourceSpec::parse(c.source.get_ref()).map_err(|e| anyhow::anyhow!("{e}"))?;
        let speed = c.speed_topic.as_ref().map(|_| SpeedCell::default());
        let status = site.topic(&name, "status");
        let mqtt = match &url {
            Some(url) => {
                let (tx, rx) = crossbeam_channel::bounded::<(String, Vec<u8>)>(64);
                let settings = MqttSettings {
                    url: url.clone(),
                    client_id: format!("flowtwin-{site_name}-{name}-{}", std::process::id()),
                    username: site.mqtt.username.clone(),
                    password: site.mqtt.password.clone(),
                    ca_pem: ca_pem.clone(),
                    will: Some((
                        status.clone(),
                        flowtwin_plant::offline_status(chrono::Utc::now()),
                    )),
                    queue_limit: site.mqtt.queue_messages,
                    subscribe: c.speed_topic.iter().cloned().collect(),
                };
                let who = name.clone();
                let link = MqttLink::start(
                    settings,
                    move |l| eprintln!("flowtwin serve: {who}: {l}"),
                    speed.as_ref().map(|_| tx),
                )?;
                if let (Some(cell), Some(topic)) = (speed.clone(), c.speed_topic.clone()) {
                    let who = name.clone();
                    std::thread::Builder::new()
                        .name(format!("speed-{name}"))
                        .spawn(move || {
                            let mut told = false;
                            for (_, payload) in rx.iter() {
                                match cell.set_from_payload(&payload) {
                                    Ok(_) => told = false,
                                    Err(e) if !told => {
                                        told = true;
                                        eprintln!("flowtwin serve: {who}: warning: {topic}: {e}; the last speed holds");
                                    }
                                    Err(_) => {}
                                }
                            }
                        })?;
                }
                Some(link)
            }
            None => None,
        };
        let recorder = twins_to.as_ref().map(|url| {
            let mut o = RecorderOptions::new(site_name.clone());
            o.connect = Some(url.clone());
            o.part_minutes = None;
            o.entity_prefix = format!("{site_name}/{name}");
            o.conveyor_length_mm = c.conveyor_m * 1000.0;
            // One recording for the site: its conveyors side by side in one viewer.
            o.recording_id = Some(recording_id.clone());
            if prefixes.len() > 1 {
                o.plant = prefixes.clone();
            }
            o.properties.extend([
                ("site".into(), site_name.clone()),
                ("conveyors".into(), prefixes.join(", ")),
            ]);
            o
        });
        conveyors.push(ConveyorPlan {
            name: name.clone(),
            live: spec.is_live(),
            density_t_m3: c.density_t_m3,
            limits: c.limits,
            recorder,
            opener: Box::new(Opener {
                name: name.clone(),
                spec,
                conveyor: c.clone(),
                speed,
                tared: Mutex::new(None),
            }),
            mqtt,
            topic_measurements: site.topic(&name, "measurements"),
            topic_status: status,
            topic_events: site.topic(&name, "events"),
        });
    }
    log(&format!(
        "site {site_name}: {} conveyor(s), a measurement every {} s{}, totals in {}",
        conveyors.len(),
        site.mqtt.publish_every_s,
        url.as_ref().map_or_else(
            || ", no MQTT".to_string(),
            |u| format!(" to {u} under {}/{site_name}/", site.mqtt.topic_prefix)
        ),
        site.site.state_dir.display()
    ));
    let plan = ServicePlan {
        conveyors,
        state_dir: site.site.state_dir.clone(),
        shifts,
        publish_every_s: site.mqtt.publish_every_s,
        alarms: site.alarms,
        duration: args.duration.map(Duration::from_secs_f64),
        opcua,
        modbus,
    };
    let summary = flowtwin_plant::run(plan, interrupt.flag(), &log).map_err(anyhow::Error::msg)?;
    drop(hub);
    if embedded {
        // The embedded broker ends with the process: give it a moment to hand the last messages
        // (each conveyor's `offline`) to its subscribers.
        std::thread::sleep(Duration::from_millis(500));
    }
    if args.json {
        out!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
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
    }
    Ok(interrupt.exit_status().map_or(
        std::process::ExitCode::SUCCESS,
        std::process::ExitCode::from,
    ))
}
