//! The site file turned into the service's plan ([`ServicePlan::from_site`]): the OPC UA and Modbus
//! servers it names, and each conveyor with its source, its MQTT link and its twin.

mod opener;

use std::path::PathBuf;
use std::sync::Mutex;

use flowtwin_viz::RecorderOptions;

use crate::config::{
    ConveyorSection, EndpointError, ListenError, SiteConfig, SourceSpec, SourceSpecError,
    listen_addr, parse_opcua_endpoint,
};
use crate::measurement::will_status;
use crate::modbus::ModbusPlan;
use crate::mqtt::MqttSettings;
use crate::opcua::OpcUaPlan;
use crate::plan::{ConveyorMqtt, ConveyorPlan, ServicePlan, Topics};
use crate::speed::SpeedCell;
use opener::Opener;

/// A site file that names something the service cannot use; each names the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum SiteError {
    #[error("{file}: opcua.endpoint: {source}")]
    OpcUaEndpoint { file: String, source: EndpointError },
    #[error("{file}: modbus.listen: `{listen}`: {source}")]
    ModbusListen {
        file: String,
        listen: String,
        source: ListenError,
    },
    #[error("{}: [mqtt] ca_file: cannot read: {source}", path.display())]
    CaFile {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}: conveyor {conveyor}: source {source}")]
    Source {
        file: String,
        conveyor: String,
        source: SourceSpecError,
    },
}

/// Where the service's messages and twins go, decided by the caller (which may start the embedded
/// broker or a viewer server of its own first).
#[derive(Debug, Clone, Default)]
pub struct Links {
    /// The broker every conveyor's link connects to (none: no MQTT).
    pub broker_url: Option<String>,
    /// The gRPC URL the twins stream to (none: no twins).
    pub twins_url: Option<String>,
}

impl ServicePlan {
    /// The service a site file describes; `file` names it in messages (its path, or "the site").
    pub fn from_site(config: &SiteConfig, file: &str, links: Links) -> Result<Self, SiteError> {
        let site = Site { config, file };
        let broker = links.broker_url.map(|u| site.broker(u)).transpose()?;
        let twins = links.twins_url.map(|url| Twins::new(config, url));
        let conveyors = config
            .conveyor
            .iter()
            .map(|c| site.conveyor(c, broker.as_ref(), twins.as_ref()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ServicePlan {
            conveyors,
            state_dir: config.site.state_dir.clone(),
            shifts: config.shift_starts(),
            publish_every_s: config.mqtt.publish_every_s,
            alarms: config.alarms,
            opcua: site.opcua()?,
            modbus: site.modbus()?,
        })
    }
}

/// The site file and how messages name it.
struct Site<'a> {
    config: &'a SiteConfig,
    file: &'a str,
}

impl Site<'_> {
    fn name(&self) -> &str {
        self.config.site.name.get_ref()
    }

    /// `[opcua]`, checked: where it listens, the host its URLs carry, its users and certificates.
    fn opcua(&self) -> Result<Option<OpcUaPlan>, SiteError> {
        let Some(o) = &self.config.opcua else {
            return Ok(None);
        };
        let (mut host, listen) = parse_opcua_endpoint(o.endpoint.get_ref()).map_err(|source| {
            SiteError::OpcUaEndpoint {
                file: self.file.to_owned(),
                source,
            }
        })?;
        if listen.ip().is_unspecified() {
            // Listening everywhere: the URLs name this machine.
            host = crate::opcua::this_host();
        }
        Ok(Some(OpcUaPlan {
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
                .unwrap_or_else(|| self.config.site.state_dir.join("opcua-pki")),
            max_sessions: o.max_sessions,
            anonymous: o.anonymous,
            site: self.name().to_owned(),
        }))
    }

    /// `[modbus]`, checked.
    fn modbus(&self) -> Result<Option<ModbusPlan>, SiteError> {
        let Some(m) = &self.config.modbus else {
            return Ok(None);
        };
        let listen = listen_addr(m.listen.get_ref()).map_err(|source| SiteError::ModbusListen {
            file: self.file.to_owned(),
            listen: m.listen.get_ref().clone(),
            source,
        })?;
        Ok(Some(ModbusPlan {
            // Checked with the file.
            word_order: crate::modbus::WordOrder::parse(m.word_order.get_ref()).unwrap_or_default(),
            max_connections: m.max_connections,
            idle_timeout: std::time::Duration::from_secs_f64(m.idle_timeout_s),
            ..ModbusPlan::on(listen)
        }))
    }

    /// What every conveyor's link shares: the broker's URL and its certificate authority.
    fn broker(&self, url: String) -> Result<Broker, SiteError> {
        let ca_pem = match &self.config.mqtt.ca_file {
            Some(p) => Some(std::fs::read(p).map_err(|source| SiteError::CaFile {
                path: p.clone(),
                source,
            })?),
            None => None,
        };
        Ok(Broker { url, ca_pem })
    }

    /// One conveyor as the service runs it.
    fn conveyor(
        &self,
        c: &ConveyorSection,
        broker: Option<&Broker>,
        twins: Option<&Twins>,
    ) -> Result<ConveyorPlan, SiteError> {
        let name = c.name.get_ref().clone();
        let spec = SourceSpec::parse(c.source.get_ref()).map_err(|source| SiteError::Source {
            file: self.file.to_owned(),
            conveyor: name.clone(),
            source,
        })?;
        let speed = c.speed_topic.as_ref().map(|_| SpeedCell::default());
        let topics = Topics {
            measurements: self.config.topic(&name, "measurements"),
            status: self.config.topic(&name, "status"),
            events: self.config.topic(&name, "events"),
        };
        let mqtt = broker.map(|b| ConveyorMqtt {
            settings: self.mqtt_settings(b, &name, &topics, c),
            topics,
        });
        Ok(ConveyorPlan {
            name: name.clone(),
            live: spec.is_live(),
            density_t_m3: c.density_t_m3,
            limits: c.limits,
            recorder: twins.map(|t| t.recorder(self.name(), c)),
            opener: Box::new(Opener {
                name,
                spec,
                conveyor: c.clone(),
                speed: speed.clone(),
                tared: Mutex::new(None),
            }),
            mqtt,
            speed,
        })
    }

    fn mqtt_settings(
        &self,
        b: &Broker,
        name: &str,
        topics: &Topics,
        c: &ConveyorSection,
    ) -> MqttSettings {
        let m = &self.config.mqtt;
        MqttSettings {
            url: b.url.clone(),
            client_id: format!("flowtwin-{}-{name}-{}", self.name(), std::process::id()),
            username: m.username.clone(),
            password: m.password.clone(),
            ca_pem: b.ca_pem.clone(),
            will: Some((topics.status.clone(), will_status())),
            queue_limit: m.queue_messages,
            subscribe: c.speed_topic.iter().cloned().collect(),
        }
    }
}

/// The broker every conveyor's link connects to.
struct Broker {
    url: String,
    ca_pem: Option<Vec<u8>>,
}

/// Where the twins go: one recording for the site, each conveyor under its prefix.
struct Twins {
    url: String,
    recording_id: String,
    /// `site/conveyor` of every conveyor.
    prefixes: Vec<String>,
}

impl Twins {
    fn new(site: &SiteConfig, url: String) -> Twins {
        let name = site.site.name.get_ref();
        Twins {
            url,
            recording_id: format!(
                "{name}-{:x}",
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs())
            ),
            prefixes: site
                .conveyor
                .iter()
                .map(|c| format!("{name}/{}", c.name.get_ref()))
                .collect(),
        }
    }

    fn recorder(&self, site: &str, c: &ConveyorSection) -> RecorderOptions {
        let mut o = RecorderOptions::new(site.to_owned());
        o.connect = Some(self.url.clone());
        o.part_minutes = None;
        o.entity_prefix = format!("{site}/{}", c.name.get_ref());
        o.conveyor_length_mm = c.conveyor_m * 1000.0;
        // One recording for the site: its conveyors side by side in one viewer.
        o.recording_id = Some(self.recording_id.clone());
        if self.prefixes.len() > 1 {
            o.plant = self.prefixes.clone();
        }
        o.properties.extend([
            ("site".into(), site.to_owned()),
            ("conveyors".into(), self.prefixes.join(", ")),
        ]);
        o
    }
}
