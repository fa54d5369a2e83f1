//! The site file (`flowtwin serve --config site.toml`): the site, its broker, its shifts and its
//! conveyors. Every key is known (a misspelt one is an error naming its line), every value checked
//! before anything starts ([`check`]); the layout is in docs/formats.md, "The plant service".

mod check;
#[cfg(test)]
mod tests;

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
    /// What the check let pass but the user should hear (`PATH:LINE: KEY: REASON`, one line each):
    /// the caller logs them before starting.
    #[serde(skip)]
    pub warnings: Vec<String>,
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
    /// Anonymous sessions and the `None` endpoint; `false`: every session logs in on the secure
    /// endpoint as a configured user.
    #[serde(default = "yes")]
    pub anonymous: bool,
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
    /// How a float's bytes lie in its two registers: `ABCD` (big-endian, high word first), `CDAB`,
    /// `BADC` or `DCBA`.
    #[serde(default = "default_word_order")]
    pub word_order: Spanned<String>,
    /// Connections at a time; past it a new one is closed at once, the others go on.
    #[serde(default = "default_modbus_connections")]
    pub max_connections: usize,
    /// A connection that sends no request for this long (s) is closed (idle or half-open).
    #[serde(default = "default_modbus_idle")]
    pub idle_timeout_s: f64,
}

fn default_word_order() -> Spanned<String> {
    Spanned::new(0..0, "ABCD".into())
}
fn default_modbus_connections() -> usize {
    crate::modbus::DEFAULT_MAX_CONNECTIONS
}
fn default_modbus_idle() -> f64 {
    crate::modbus::DEFAULT_IDLE_TIMEOUT.as_secs_f64()
}

fn default_modbus_listen() -> Spanned<String> {
    Spanned::new(0..0, "127.0.0.1:5020".into())
}

/// A `HOST:PORT` a server cannot listen on.
#[derive(Debug, thiserror::Error)]
pub enum ListenError {
    #[error("not an address to listen on ({0})")]
    Resolve(std::io::Error),
    #[error("the host has no address")]
    NoAddress,
}

/// An `[opcua] endpoint` that is not `opc.tcp://HOST:PORT`.
#[derive(Debug, thiserror::Error)]
pub enum EndpointError {
    #[error("`{0}`: opc.tcp://HOST:PORT")]
    Scheme(String),
    #[error("`{0}`: opc.tcp://HOST:PORT (the port is missing)")]
    NoPort(String),
    #[error("`{0}`: the port must be a number up to 65535")]
    Port(String),
    #[error("`{endpoint}`: {reason}")]
    Listen {
        endpoint: String,
        reason: ListenError,
    },
}

/// `opc.tcp://HOST:PORT[/]`: the host the URLs carry and the address to listen on.
pub fn parse_opcua_endpoint(s: &str) -> Result<(String, std::net::SocketAddr), EndpointError> {
    let rest = s
        .strip_prefix("opc.tcp://")
        .ok_or_else(|| EndpointError::Scheme(cut(s)))?;
    let rest = rest.strip_suffix('/').unwrap_or(rest);
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| EndpointError::NoPort(cut(s)))?;
    port.parse::<u16>()
        .map_err(|_| EndpointError::Port(cut(s)))?;
    let addr = listen_addr(rest).map_err(|reason| EndpointError::Listen {
        endpoint: cut(s),
        reason,
    })?;
    Ok((host.trim_matches(['[', ']']).to_owned(), addr))
}

/// `HOST:PORT` resolved to the address a server binds.
pub fn listen_addr(s: &str) -> Result<std::net::SocketAddr, ListenError> {
    use std::net::ToSocketAddrs;
    s.to_socket_addrs()
        .map_err(ListenError::Resolve)?
        .next()
        .ok_or(ListenError::NoAddress)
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
    /// A conveyor with a `speed_topic` and no valid speed on it for this long (s): `speed_missing`.
    #[serde(default = "default_speed_timeout")]
    pub speed_timeout_s: f64,
}

impl Default for AlarmSettings {
    fn default() -> Self {
        AlarmSettings {
            min_duration_s: default_min_duration(),
            hysteresis: default_hysteresis(),
            camera_timeout_s: default_camera_timeout(),
            speed_timeout_s: default_speed_timeout(),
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
fn default_speed_timeout() -> f64 {
    5.0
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
    /// Bulk density (t/m³) for mass flow, 0.05–20; after [`SiteConfig::parse`] also what
    /// `density_kg_m3` gave.
    pub density_t_m3: Option<f64>,
    /// The same in kg/m³ (50–20000, the unit of `flowtwin run --density`), instead of
    /// `density_t_m3`: the parse folds it into `density_t_m3` and leaves it `None`.
    density_kg_m3: Option<f64>,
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

/// A source string that names nothing.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SourceSpecError {
    #[error("`{0}`: the seed after @ must be an integer")]
    Seed(String),
    #[error("`{0}`: name a preset after sim:")]
    NoPreset(String),
    #[error("empty")]
    Empty,
}

impl SourceSpec {
    pub fn parse(s: &str) -> Result<SourceSpec, SourceSpecError> {
        if let Some(rest) = s.strip_prefix("sim:") {
            let (preset, seed) = match rest.split_once('@') {
                Some((p, seed)) => (
                    p,
                    seed.parse::<u64>()
                        .map_err(|_| SourceSpecError::Seed(cut(s)))?,
                ),
                None => (rest, 1),
            };
            if preset.is_empty() {
                return Err(SourceSpecError::NoPreset(cut(s)));
            }
            return Ok(SourceSpec::Sim {
                preset: preset.to_owned(),
                seed,
            });
        }
        if s.trim().is_empty() {
            return Err(SourceSpecError::Empty);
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

/// A name that may be a topic level: letters, digits, `-` and `_`.
fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// `HH:MM` as (hour, minute): exactly two ASCII digits, a colon and two ASCII digits (no sign, no
/// spaces).
pub fn parse_hhmm(s: &str) -> Option<(u32, u32)> {
    let &[h1, h2, b':', m1, m2] = s.as_bytes() else {
        return None;
    };
    let digit = |b: u8| b.is_ascii_digit().then(|| u32::from(b - b'0'));
    let (h, m) = (digit(h1)? * 10 + digit(h2)?, digit(m1)? * 10 + digit(m2)?);
    (h < 24 && m < 60).then_some((h, m))
}

/// The most characters of a value a message echoes.
const CUT_CHARS: usize = 60;

/// A value as a message echoes it: at most [`CUT_CHARS`] characters (the rest an ellipsis), control
/// characters escaped, so that any value gives a short one-line message.
pub fn cut(s: &str) -> String {
    cut_to(s, CUT_CHARS)
}

/// [`cut`] to at most `n` characters.
fn cut_to(s: &str, n: usize) -> String {
    let long = s.chars().nth(n).is_some();
    let mut out = String::new();
    for c in s.chars().take(if long { n.saturating_sub(1) } else { n }) {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    if long {
        out.push('…');
    }
    out
}
