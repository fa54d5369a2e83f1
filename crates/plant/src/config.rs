//! The site file (`flowtwin serve --config site.toml`): the site, its broker, its shifts and its
//! conveyors. Every key is known (a misspelt one is an error naming its line), every value checked
//! before anything starts; the layout is in docs/formats.md, "The plant service".

use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

/// A site file that cannot be used: the file, the line (when known), the key and why.
#[derive(Debug, thiserror::Error)]
#[error("{}{}: {key}: {reason}", path.display(), line.map_or(String::new(), |l| format!(":{l}")))]
pub struct ConfigError {
    pub path: PathBuf,
    pub line: Option<usize>,
    pub key: String,
    pub reason: String,
}

/// The whole site file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteConfig {
    pub site: SiteSection,
    #[serde(default)]
    pub mqtt: MqttSection,
    pub opcua: Option<OpcUaSection>,
    pub modbus: Option<ModbusSection>,
    pub rerun: Option<RerunSection>,
    #[serde(default)]
    pub alarms: AlarmSettings,
    #[serde(default)]
    pub shift: Vec<ShiftSection>,
    #[serde(default)]
    pub conveyor: Vec<ConveyorSection>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteSection {
    /// Part of every topic and recording name.
    pub name: Spanned<String>,
    /// Totals are persisted here (one file per conveyor) and resumed after a restart.
    #[serde(default = "default_state_dir")]
    pub state_dir: PathBuf,
}

fn default_state_dir() -> PathBuf {
    PathBuf::from("state")
}

/// `[mqtt]`: the broker the numbers go to.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MqttSection {
    /// An existing broker (`mqtt://host:1883`, `mqtts://host:8883` for TLS); none: the embedded broker.
    pub url: Option<Spanned<String>>,
    /// `false`: no MQTT at all.
    #[serde(default = "yes")]
    pub enabled: bool,
    #[serde(default = "default_prefix")]
    pub topic_prefix: String,
    /// The measurement period (s).
    #[serde(default = "default_period")]
    pub publish_every_s: f64,
    pub username: Option<String>,
    pub password: Option<String>,
    /// PEM file of the certificate authority that signed the broker's certificate (`mqtts://`);
    /// none: the system's roots.
    pub ca_file: Option<PathBuf>,
    /// Where the embedded broker listens (without `url`).
    #[serde(default = "default_listen")]
    pub listen: String,
    /// Messages held for the broker while it is away (store and forward); beyond it the oldest go.
    #[serde(default = "default_queue")]
    pub queue_messages: usize,
}

impl Default for MqttSection {
    fn default() -> Self {
        MqttSection {
            url: None,
            enabled: true,
            topic_prefix: default_prefix(),
            publish_every_s: default_period(),
            username: None,
            password: None,
            ca_file: None,
            listen: default_listen(),
            queue_messages: default_queue(),
        }
    }
}

fn yes() -> bool {
    true
}
fn default_prefix() -> String {
    "flowtwin".into()
}
fn default_period() -> f64 {
    1.0
}
fn default_listen() -> String {
    "127.0.0.1:1883".into()
}
fn default_queue() -> usize {
    100_000
}

/// `[opcua]`: the OPC UA server (docs/formats.md, "OPC UA").
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpcUaSection {
    /// `opc.tcp://HOST:PORT`: where the server listens and what its endpoint URLs say.
    #[serde(default = "default_opcua_endpoint")]
    pub endpoint: Spanned<String>,
    /// `[[opcua.user]]`: who may call `ResetTotalizer` (over the Basic256Sha256 endpoint).
    #[serde(default)]
    pub user: Vec<OpcUaUser>,
    /// Accept every client certificate on the secure endpoint; otherwise a new client's
    /// certificate is put in `pki_dir/rejected` until it is moved to `pki_dir/trusted`.
    #[serde(default)]
    pub trust_client_certs: bool,
    /// The server's certificate and key (made on first start) and the client certificates;
    /// default `STATE_DIR/opcua-pki`.
    pub pki_dir: Option<PathBuf>,
    /// Sessions at a time.
    #[serde(default = "default_sessions")]
    pub max_sessions: usize,
}

/// `[[opcua.user]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpcUaUser {
    pub name: Spanned<String>,
    pub password: String,
}

fn default_opcua_endpoint() -> Spanned<String> {
    Spanned::new(0..0, "opc.tcp://127.0.0.1:4840".into())
}
fn default_sessions() -> usize {
    100
}

/// `[modbus]`: the Modbus TCP server (docs/formats.md, "Modbus TCP").
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModbusSection {
    /// `HOST:PORT` it listens on (502 is Modbus's own port, which needs privileges).
    #[serde(default = "default_modbus_listen")]
    pub listen: Spanned<String>,
}

fn default_modbus_listen() -> Spanned<String> {
    Spanned::new(0..0, "127.0.0.1:5020".into())
}

/// `opc.tcp://HOST:PORT[/]`: the host the URLs carry and the address to listen on.
pub fn parse_opcua_endpoint(s: &str) -> Result<(String, std::net::SocketAddr), String> {
    let rest = s
        .strip_prefix("opc.tcp://")
        .ok_or_else(|| format!("`{s}`: opc.tcp://HOST:PORT"))?;
    let rest = rest.strip_suffix('/').unwrap_or(rest);
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| format!("`{s}`: opc.tcp://HOST:PORT (the port is missing)"))?;
    port.parse::<u16>()
        .map_err(|_| format!("`{s}`: the port must be a number up to 65535"))?;
    let addr = listen_addr(rest).map_err(|e| format!("`{s}`: {e}"))?;
    Ok((host.trim_matches(['[', ']']).to_owned(), addr))
}

/// `HOST:PORT` resolved to the address a server binds.
pub fn listen_addr(s: &str) -> Result<std::net::SocketAddr, String> {
    use std::net::ToSocketAddrs;
    s.to_socket_addrs()
        .map_err(|e| format!("not an address to listen on ({e})"))?
        .next()
        .ok_or_else(|| "the host has no address".to_owned())
}

/// `[rerun]`: stream each conveyor's twin to a Rerun viewer or gRPC server.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RerunSection {
    pub connect: String,
}

/// `[alarms]`: how alarms are debounced (every limit is per conveyor).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlarmSettings {
    /// A condition must hold this long (s) before its alarm is raised, and its opposite as long
    /// before it is cleared.
    #[serde(default = "default_min_duration")]
    pub min_duration_s: f64,
    /// A limit alarm clears only this fraction inside its limit (0.05: 5 % below a high limit).
    #[serde(default = "default_hysteresis")]
    pub hysteresis: f64,
    /// No frame for this long (s): `camera_lost`.
    #[serde(default = "default_camera_timeout")]
    pub camera_timeout_s: f64,
}

impl Default for AlarmSettings {
    fn default() -> Self {
        AlarmSettings {
            min_duration_s: default_min_duration(),
            hysteresis: default_hysteresis(),
            camera_timeout_s: default_camera_timeout(),
        }
    }
}

fn default_min_duration() -> f64 {
    2.0
}
fn default_hysteresis() -> f64 {
    0.05
}
fn default_camera_timeout() -> f64 {
    2.0
}

/// `[[shift]]`: a shift starts at this local time; the shift totaliser resets then.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShiftSection {
    pub start: Spanned<String>,
}

/// One `[[conveyor]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConveyorSection {
    pub name: Spanned<String>,
    /// `sim:PRESET[@SEED]`, a frames directory, a video file, a stream URL or a camera device.
    pub source: Spanned<String>,
    pub calibration: Option<PathBuf>,
    pub belt: Option<PathBuf>,
    /// Bulk density (t/m³) for mass flow.
    pub density_t_m3: Option<f64>,
    pub speed_m_s: Option<f64>,
    pub speed_csv: Option<PathBuf>,
    /// An MQTT topic whose payload is the belt speed in m/s (a number, or JSON with `speed_m_s`).
    pub speed_topic: Option<String>,
    /// Frames per second of a video or camera that does not time its frames.
    pub fps: Option<f64>,
    /// The conveyor's length from the scanner to the discharge (m), for the twin's window.
    #[serde(default = "default_conveyor_m")]
    pub conveyor_m: f64,
    /// Image-stage worker threads for this conveyor.
    #[serde(default = "one")]
    pub workers: usize,
    /// Play a simulated or replayed source at its capture rate (`false`: as fast as it goes, to
    /// measure the throughput; a live camera always comes at its own rate).
    #[serde(default = "yes")]
    pub realtime: bool,
    #[serde(default)]
    pub limits: Limits,
}

fn default_conveyor_m() -> f64 {
    10.0
}
fn one() -> usize {
    1
}

/// `[conveyor.limits]`: alarm limits; each one absent is not checked.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    pub volume_flow_high_m3_h: Option<f64>,
    pub volume_flow_low_m3_h: Option<f64>,
    pub peak_height_high_mm: Option<f64>,
    pub load_offset_abs_mm: Option<f64>,
    /// A lump standing this high (mm) above the material around it.
    pub lump_height_mm: Option<f64>,
    /// Cross-sections below this (mm²) are an empty belt.
    #[serde(default = "default_empty_area")]
    pub empty_area_mm2: f64,
    /// A belt slower than this (m/s) has stopped.
    #[serde(default = "default_stopped_speed")]
    pub stopped_speed_m_s: f64,
    /// The laser line covering less of the belt's width than this (0–1): dusty optics.
    #[serde(default = "default_coverage")]
    pub line_coverage_low: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            volume_flow_high_m3_h: None,
            volume_flow_low_m3_h: None,
            peak_height_high_mm: None,
            load_offset_abs_mm: None,
            lump_height_mm: None,
            empty_area_mm2: default_empty_area(),
            stopped_speed_m_s: default_stopped_speed(),
            line_coverage_low: default_coverage(),
        }
    }
}

fn default_empty_area() -> f64 {
    1000.0
}
fn default_stopped_speed() -> f64 {
    0.05
}
fn default_coverage() -> f64 {
    0.6
}

/// Judges a conveyor's source beyond its form (the caller knows the simulator's presets).
pub type SourceCheck = dyn Fn(&SourceSpec) -> Result<(), String>;

/// What a conveyor's source string names.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    /// `sim:PRESET[@SEED]`: an endless simulated conveyor in real time.
    Sim { preset: String, seed: u64 },
    /// A frame-sequence directory, replayed in real time over and over.
    Frames(PathBuf),
    /// A video file (replayed), a stream URL or a camera device (reconnected when lost).
    Video(String),
}

impl SourceSpec {
    pub fn parse(s: &str) -> Result<SourceSpec, String> {
        if let Some(rest) = s.strip_prefix("sim:") {
            let (preset, seed) = match rest.split_once('@') {
                Some((p, seed)) => (
                    p,
                    seed.parse::<u64>()
                        .map_err(|_| format!("`{s}`: the seed after @ must be an integer"))?,
                ),
                None => (rest, 1),
            };
            if preset.is_empty() {
                return Err(format!("`{s}`: name a preset after sim:"));
            }
            return Ok(SourceSpec::Sim {
                preset: preset.to_owned(),
                seed,
            });
        }
        if s.trim().is_empty() {
            return Err("empty".into());
        }
        if Path::new(s).is_dir() {
            return Ok(SourceSpec::Frames(PathBuf::from(s)));
        }
        Ok(SourceSpec::Video(s.to_owned()))
    }

    /// Whether the source is live (a stream or a camera): its end is a lost camera, not a replay's end.
    pub fn is_live(&self) -> bool {
        match self {
            SourceSpec::Video(v) => v.contains("://") || v.starts_with("/dev/"),
            _ => false,
        }
    }
}

/// The line (1-based) of byte `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

impl SiteConfig {
    /// The default site: one simulated conveyor and the embedded broker.
    pub fn demo() -> SiteConfig {
        let text = "[site]\nname = \"demo\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n\
                    density_t_m3 = 1.6\n";
        // The demo is a constant; its parse is checked by a test.
        toml::from_str(text).unwrap_or_else(|e| panic!("the demo site: {e}"))
    }

    /// Reads and checks `path`; `check_source` judges each conveyor's source (e.g. that a `sim:`
    /// preset exists), its error becomes the file's.
    pub fn load(path: &Path, check_source: &SourceCheck) -> Result<SiteConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            path: path.to_owned(),
            line: None,
            key: "file".into(),
            reason: format!("cannot read: {e}"),
        })?;
        SiteConfig::parse(&text, path, check_source)
    }

    /// Parses and checks a site file's text (`path` for messages; relative paths in it are taken
    /// from its directory).
    pub fn parse(
        text: &str,
        path: &Path,
        check_source: &SourceCheck,
    ) -> Result<SiteConfig, ConfigError> {
        let err = |line: Option<usize>, key: &str, reason: String| ConfigError {
            path: path.to_owned(),
            line,
            key: key.to_owned(),
            reason,
        };
        let mut cfg: SiteConfig = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            let reason = e.message().to_owned();
            let key = unknown_key(&reason).unwrap_or_else(|| "syntax".into());
            err(line, &key, reason)
        })?;
        let line = |s: &std::ops::Range<usize>| Some(line_of(text, s.start));
        let name = cfg.site.name.get_ref();
        if !valid_name(name) {
            return Err(err(
                line(&cfg.site.name.span()),
                "site.name",
                format!("`{name}`: letters, digits, `-` and `_` only (it is part of MQTT topics)"),
            ));
        }
        let m = &cfg.mqtt;
        if !(m.publish_every_s.is_finite() && (0.05..=3600.0).contains(&m.publish_every_s)) {
            return Err(err(
                None,
                "mqtt.publish_every_s",
                format!("{}: between 0.05 and 3600 s", m.publish_every_s),
            ));
        }
        if m.topic_prefix.contains(['#', '+']) || m.topic_prefix.is_empty() {
            return Err(err(
                None,
                "mqtt.topic_prefix",
                format!(
                    "`{}`: a topic level without # or +, not empty",
                    m.topic_prefix
                ),
            ));
        }
        if let Some(url) = &m.url {
            let u = url.get_ref();
            if !["mqtt://", "mqtts://", "tcp://", "ssl://"]
                .iter()
                .any(|p| u.starts_with(p))
            {
                return Err(err(
                    line(&url.span()),
                    "mqtt.url",
                    format!("`{u}`: mqtt://HOST:PORT or mqtts://HOST:PORT"),
                ));
            }
        }
        if m.username.is_some() != m.password.is_some() {
            return Err(err(
                None,
                "mqtt.username",
                "username and password go together".into(),
            ));
        }
        if m.queue_messages == 0 {
            return Err(err(None, "mqtt.queue_messages", "at least 1".into()));
        }
        if let Some(o) = &cfg.opcua {
            let at = line(&o.endpoint.span()).filter(|_| !o.endpoint.span().is_empty());
            parse_opcua_endpoint(o.endpoint.get_ref()).map_err(|r| err(at, "opcua.endpoint", r))?;
            let mut names: Vec<&str> = Vec::new();
            for u in &o.user {
                let n = u.name.get_ref().as_str();
                let at = line(&u.name.span());
                if n.is_empty() || n.chars().any(char::is_control) {
                    return Err(err(at, "opcua.user.name", format!("`{n}`: a name")));
                }
                if names.contains(&n) {
                    return Err(err(at, "opcua.user.name", format!("`{n}` is named twice")));
                }
                names.push(n);
                if u.password.chars().count() < 8 {
                    return Err(err(
                        at,
                        "opcua.user.password",
                        format!("`{n}`'s password: at least 8 characters"),
                    ));
                }
            }
            if !(1..=10_000).contains(&o.max_sessions) {
                return Err(err(
                    None,
                    "opcua.max_sessions",
                    format!("{}: 1 to 10000", o.max_sessions),
                ));
            }
        }
        if let Some(m) = &cfg.modbus {
            let at = line(&m.listen.span()).filter(|_| !m.listen.span().is_empty());
            listen_addr(m.listen.get_ref()).map_err(|r| {
                err(
                    at,
                    "modbus.listen",
                    format!("`{}`: {r}", m.listen.get_ref()),
                )
            })?;
            if cfg.conveyor.len() > crate::modbus::MAX_CONVEYORS {
                return Err(err(
                    None,
                    "modbus",
                    format!(
                        "{} conveyors: the register map holds {} at most",
                        cfg.conveyor.len(),
                        crate::modbus::MAX_CONVEYORS
                    ),
                ));
            }
        }
        let a = &cfg.alarms;
        for (key, v, lo, hi) in [
            ("alarms.min_duration_s", a.min_duration_s, 0.0, 3600.0),
            ("alarms.hysteresis", a.hysteresis, 0.0, 0.5),
            ("alarms.camera_timeout_s", a.camera_timeout_s, 0.1, 3600.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(err(None, key, format!("{v}: between {lo} and {hi}")));
            }
        }
        for s in &cfg.shift {
            if parse_hhmm(s.start.get_ref()).is_none() {
                return Err(err(
                    line(&s.start.span()),
                    "shift.start",
                    format!("`{}`: a time of day as HH:MM", s.start.get_ref()),
                ));
            }
        }
        if cfg.conveyor.is_empty() {
            return Err(err(
                None,
                "conveyor",
                "no [[conveyor]]: name at least one".into(),
            ));
        }
        let base = path.parent().unwrap_or(Path::new(""));
        let mut seen: Vec<&str> = Vec::new();
        for c in &cfg.conveyor {
            let name = c.name.get_ref().as_str();
            let at = line(&c.name.span());
            if !valid_name(name) {
                return Err(err(
                    at,
                    "conveyor.name",
                    format!("`{name}`: letters, digits, `-` and `_` only"),
                ));
            }
            if seen.contains(&name) {
                return Err(err(
                    at,
                    "conveyor.name",
                    format!("`{name}` names two conveyors"),
                ));
            }
            seen.push(name);
            let key = |k: &str| format!("conveyor `{name}`: {k}");
            let spec = SourceSpec::parse(c.source.get_ref())
                .map_err(|r| err(line(&c.source.span()), &key("source"), r))?;
            check_source(&spec).map_err(|r| err(line(&c.source.span()), &key("source"), r))?;
            if !matches!(spec, SourceSpec::Sim { .. }) && c.calibration.is_none() {
                return Err(err(
                    at,
                    &key("calibration"),
                    "a recorded or live source needs its calibration file".into(),
                ));
            }
            let speeds = [
                c.speed_m_s.is_some(),
                c.speed_csv.is_some(),
                c.speed_topic.is_some(),
            ];
            if speeds.iter().filter(|s| **s).count() > 1 {
                return Err(err(
                    at,
                    &key("speed_m_s"),
                    "give one of speed_m_s, speed_csv, speed_topic".into(),
                ));
            }
            if let Some(t) = &c.speed_topic
                && (t.is_empty() || t.contains(['#', '+']))
            {
                return Err(err(
                    at,
                    &key("speed_topic"),
                    format!("`{t}`: one topic, no wildcards"),
                ));
            }
            let positive = |k: &str, v: Option<f64>| -> Result<(), ConfigError> {
                match v {
                    Some(x) if !(x.is_finite() && x > 0.0) => {
                        Err(err(at, &key(k), format!("{x}: must be a positive number")))
                    }
                    _ => Ok(()),
                }
            };
            positive("density_t_m3", c.density_t_m3)?;
            positive("speed_m_s", c.speed_m_s)?;
            positive("fps", c.fps)?;
            positive("conveyor_m", Some(c.conveyor_m))?;
            if c.workers == 0 || c.workers > 64 {
                return Err(err(at, &key("workers"), format!("{}: 1 to 64", c.workers)));
            }
            let l = &c.limits;
            for (k, v) in [
                ("limits.volume_flow_high_m3_h", l.volume_flow_high_m3_h),
                ("limits.volume_flow_low_m3_h", l.volume_flow_low_m3_h),
                ("limits.peak_height_high_mm", l.peak_height_high_mm),
                ("limits.load_offset_abs_mm", l.load_offset_abs_mm),
                ("limits.lump_height_mm", l.lump_height_mm),
                ("limits.empty_area_mm2", Some(l.empty_area_mm2)),
                ("limits.stopped_speed_m_s", Some(l.stopped_speed_m_s)),
            ] {
                positive(k, v)?;
            }
            if !(l.line_coverage_low.is_finite() && (0.0..=1.0).contains(&l.line_coverage_low)) {
                return Err(err(
                    at,
                    &key("limits.line_coverage_low"),
                    format!("{}: between 0 and 1", l.line_coverage_low),
                ));
            }
            if let (Some(lo), Some(hi)) = (l.volume_flow_low_m3_h, l.volume_flow_high_m3_h)
                && lo >= hi
            {
                return Err(err(
                    at,
                    &key("limits.volume_flow_low_m3_h"),
                    format!("{lo} is not below volume_flow_high_m3_h = {hi}"),
                ));
            }
        }
        // Paths in the file are taken from its directory, as a user reading it would.
        let resolve = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        resolve(&mut cfg.site.state_dir);
        if let Some(ca) = cfg.mqtt.ca_file.as_mut() {
            resolve(ca);
        }
        if let Some(pki) = cfg.opcua.as_mut().and_then(|o| o.pki_dir.as_mut()) {
            resolve(pki);
        }
        for c in &mut cfg.conveyor {
            for p in [&mut c.calibration, &mut c.belt, &mut c.speed_csv]
                .into_iter()
                .flatten()
            {
                resolve(p);
            }
            let src = c.source.get_ref();
            if !src.starts_with("sim:") && !src.contains("://") && Path::new(src).is_relative() {
                let span = c.source.span();
                c.source = Spanned::new(span, base.join(src).display().to_string());
            }
        }
        Ok(cfg)
    }

    /// The MQTT topic of a conveyor's `what` (`measurements`, `status`, `events`).
    pub fn topic(&self, conveyor: &str, what: &str) -> String {
        format!(
            "{}/{}/{conveyor}/{what}",
            self.mqtt.topic_prefix,
            self.site.name.get_ref()
        )
    }

    /// The shift starts as (hour, minute), sorted.
    pub fn shift_starts(&self) -> Vec<(u32, u32)> {
        let mut s: Vec<(u32, u32)> = self
            .shift
            .iter()
            .filter_map(|s| parse_hhmm(s.start.get_ref()))
            .collect();
        s.sort_unstable();
        s.dedup();
        s
    }
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// `HH:MM` as (hour, minute).
pub fn parse_hhmm(s: &str) -> Option<(u32, u32)> {
    let (h, m) = s.split_once(':')?;
    let (h, m) = (h.parse::<u32>().ok()?, m.parse::<u32>().ok()?);
    (h < 24 && m < 60 && s.len() == 5).then_some((h, m))
}

/// The key of serde's "unknown field `x`" message.
fn unknown_key(message: &str) -> Option<String> {
    let rest = message.strip_prefix("unknown field `")?;
    Some(rest.split('`').next()?.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<SiteConfig, ConfigError> {
        let presets = |s: &SourceSpec| match s {
            SourceSpec::Sim { preset, .. } => flowtwin_sim::SceneConfig::preset(preset)
                .map(|_| ())
                .map_err(|e| e.to_string()),
            _ => Ok(()),
        };
        SiteConfig::parse(text, Path::new("/plant/site.toml"), &presets)
    }

    const GOOD: &str = r#"[site]
name = "quarry-a"
state_dir = "state"

[mqtt]
url = "mqtt://127.0.0.1:1883"
publish_every_s = 0.5

[[shift]]
start = "14:00"
[[shift]]
start = "06:00"

[[conveyor]]
name = "c1"
source = "sim:high-speed@7"
density_t_m3 = 1.6
[conveyor.limits]
volume_flow_high_m3_h = 900.0

[[conveyor]]
name = "c2"
source = "sim:low-speed"
"#;

    #[test]
    fn a_good_site_file_is_read_with_its_defaults_and_paths() {
        let c = parse(GOOD).expect("good");
        assert_eq!(c.site.name.get_ref(), "quarry-a");
        assert_eq!(c.site.state_dir, PathBuf::from("/plant/state"));
        assert_eq!(c.conveyor.len(), 2);
        assert_eq!(c.conveyor[0].limits.volume_flow_high_m3_h, Some(900.0));
        let l = c.conveyor[1].limits;
        assert_eq!(
            (l.empty_area_mm2, l.stopped_speed_m_s, l.line_coverage_low),
            (1000.0, 0.05, 0.6)
        );
        assert_eq!(l.volume_flow_high_m3_h, None);
        assert_eq!(
            SourceSpec::parse(c.conveyor[0].source.get_ref()),
            Ok(SourceSpec::Sim {
                preset: "high-speed".into(),
                seed: 7
            })
        );
        assert_eq!(c.shift_starts(), vec![(6, 0), (14, 0)]);
        assert_eq!(c.topic("c1", "status"), "flowtwin/quarry-a/c1/status");
        assert_eq!(c.mqtt.publish_every_s, 0.5);
        assert!(SiteConfig::demo().conveyor.len() == 1);
    }

    #[test]
    fn bad_site_files_name_the_line_and_the_key() {
        let conveyor = "[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n";
        let opcua_port = format!(
            "[site]\nname = \"a\"\n[opcua]\nendpoint = \"opc.tcp://127.0.0.1\"\n{conveyor}"
        );
        let opcua_user = format!(
            "[site]\nname = \"a\"\n[opcua]\n[[opcua.user]]\nname = \"op\"\npassword = \"short\"\n{conveyor}"
        );
        let modbus = format!("[site]\nname = \"a\"\n[modbus]\nlisten = \"127.0.0.1\"\n{conveyor}");
        let cases: [(&str, &str, Option<usize>, &str); 10] = [
            (
                &opcua_port,
                "opcua.endpoint",
                Some(4),
                "the port is missing",
            ),
            (&opcua_user, "opcua.user.password", Some(5), "at least 8"),
            (&modbus, "modbus.listen", Some(4), "not an address"),
            (
                "[site]\nname = \"a\"\nstat_dir = \"x\"\n",
                "stat_dir",
                Some(3),
                "unknown field",
            ),
            (
                "[site]\nname = \"a\"\n",
                "conveyor",
                None,
                "no [[conveyor]]",
            ),
            (
                "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:low-speed\"\n",
                "conveyor.name",
                Some(7),
                "names two conveyors",
            ),
            (
                "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:nowhere\"\n",
                "conveyor `c1`: source",
                Some(5),
                "nowhere",
            ),
            (
                "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"cam.mkv\"\n",
                "conveyor `c1`: calibration",
                Some(4),
                "calibration",
            ),
            (
                "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n[conveyor.limits]\nvolume_flow_high_m3_h = -5\n",
                "conveyor `c1`: limits.volume_flow_high_m3_h",
                Some(4),
                "positive",
            ),
            (
                "[site]\nname = \"a\"\n[[shift]]\nstart = \"25:00\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n",
                "shift.start",
                Some(4),
                "HH:MM",
            ),
        ];
        for (text, key, line, reason) in cases {
            let e = parse(text).expect_err(text);
            assert_eq!(e.key, key, "{e}");
            assert_eq!(e.line, line, "{e}");
            assert!(e.reason.contains(reason), "{e}");
            assert!(e.to_string().starts_with("/plant/site.toml"), "{e}");
        }
    }

    #[test]
    fn opc_ua_endpoints_give_the_url_host_and_the_address_to_bind() {
        let (host, addr) = parse_opcua_endpoint("opc.tcp://127.0.0.1:4841/").expect("endpoint");
        assert_eq!(
            (host.as_str(), addr.to_string().as_str()),
            ("127.0.0.1", "127.0.0.1:4841")
        );
        let (host, addr) = parse_opcua_endpoint("opc.tcp://0.0.0.0:4840").expect("endpoint");
        assert_eq!(host, "0.0.0.0");
        assert!(addr.ip().is_unspecified());
        for bad in [
            "tcp://127.0.0.1:4840",
            "opc.tcp://127.0.0.1",
            "opc.tcp://127.0.0.1:99999",
        ] {
            assert!(parse_opcua_endpoint(bad).is_err(), "{bad}");
        }
        let c = parse(&format!("{GOOD}\n[opcua]\n[modbus]\n")).expect("defaults");
        let o = c.opcua.expect("[opcua]");
        assert_eq!(o.endpoint.get_ref(), "opc.tcp://127.0.0.1:4840");
        assert_eq!(
            (o.trust_client_certs, o.max_sessions, o.user.len()),
            (false, 100, 0)
        );
        assert_eq!(
            c.modbus.expect("[modbus]").listen.get_ref(),
            "127.0.0.1:5020"
        );
    }

    #[test]
    fn shift_times_and_live_sources() {
        assert_eq!(parse_hhmm("06:30"), Some((6, 30)));
        assert_eq!(parse_hhmm("6:30"), None);
        assert_eq!(parse_hhmm("06:60"), None);
        assert!(SourceSpec::parse("rtsp://cam/1").expect("url").is_live());
        assert!(SourceSpec::parse("/dev/video0").expect("dev").is_live());
        assert!(!SourceSpec::parse("belt.mkv").expect("file").is_live());
        assert!(SourceSpec::parse("sim:high-speed@x").is_err());
    }
}
