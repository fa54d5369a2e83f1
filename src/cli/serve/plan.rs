//! The site file turned into the service's plan: the OPC UA and Modbus servers it names, and each
//! conveyor with its source, its MQTT link and its twin.

use std::sync::Mutex;

use flowtwin_plant::config::{
    ConveyorSection, SiteConfig, SourceSpec, listen_addr, parse_opcua_endpoint,
};
use flowtwin_plant::modbus::ModbusPlan;
use flowtwin_plant::mqtt::MqttSettings;
use flowtwin_plant::opcua::OpcUaPlan;
use flowtwin_plant::speed::SpeedCell;
use flowtwin_plant::{ConveyorMqtt, ConveyorPlan, Topics};
use flowtwin_viz::RecorderOptions;

use super::opener::Opener;

/// The site file and how messages name it.
pub(super) struct Site<'a> {
    pub config: &'a SiteConfig,
    /// The file's path, or "the site" for the default one.
    pub file: String,
}

impl Site<'_> {
    fn name(&self) -> &str {
        self.config.site.name.get_ref()
    }

    /// `[opcua]`, checked: where it listens, the host its URLs carry, its users and certificates.
    pub fn opcua(&self) -> anyhow::Result<Option<OpcUaPlan>> {
        let Some(o) = &self.config.opcua else {
            return Ok(None);
        };
        let (mut host, listen) = parse_opcua_endpoint(o.endpoint.get_ref())
            .map_err(|e| anyhow::anyhow!("{}: opcua.endpoint: {e}", self.file))?;
        if listen.ip().is_unspecified() {
            // Listening everywhere: the URLs name this machine.
            host = flowtwin_plant::opcua::this_host();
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
            site: self.name().to_owned(),
        }))
    }

    /// `[modbus]`, checked.
    pub fn modbus(&self) -> anyhow::Result<Option<ModbusPlan>> {
        let Some(m) = &self.config.modbus else {
            return Ok(None);
        };
        let listen = listen_addr(m.listen.get_ref()).map_err(|e| {
            anyhow::anyhow!(
                "{}: modbus.listen: `{}`: {e}",
                self.file,
                m.listen.get_ref()
            )
        })?;
        Ok(Some(ModbusPlan { listen }))
    }

    /// What every conveyor's link shares: the broker's URL and its certificate authority.
    pub fn broker(&self, url: String) -> anyhow::Result<Broker> {
        let ca_pem = match &self.config.mqtt.ca_file {
            Some(p) => Some(std::fs::read(p).map_err(|e| {
                anyhow::anyhow!("{}: [mqtt] ca_file: cannot read: {e}", p.display())
            })?),
            None => None,
        };
        Ok(Broker { url, ca_pem })
    }

    /// One conveyor as the service runs it.
    pub fn conveyor(
        &self,
        c: &ConveyorSection,
        broker: Option<&Broker>,
        twins: Option<&Twins>,
    ) -> anyhow::Result<ConveyorPlan> {
        let name = c.name.get_ref().clone();
        let spec = SourceSpec::parse(c.source.get_ref())?;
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
            will: Some((
                topics.status.clone(),
                flowtwin_plant::offline_status(chrono::Utc::now()),
            )),
            queue_limit: m.queue_messages,
            subscribe: c.speed_topic.iter().cloned().collect(),
        }
    }
}

/// The broker every conveyor's link connects to.
pub(super) struct Broker {
    pub url: String,
    pub ca_pem: Option<Vec<u8>>,
}

/// Where the twins go: one recording for the site, each conveyor under its prefix.
pub(super) struct Twins {
    pub url: String,
    pub recording_id: String,
    /// `site/conveyor` of every conveyor.
    pub prefixes: Vec<String>,
}

impl Twins {
    pub fn new(site: &SiteConfig, url: String) -> Twins {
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
