//! The site file's checks: every value judged before anything starts, each refusal naming the file,
//! the line of the value (when the file gives it) and its key; then the relative paths taken from the
//! file's directory.

use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::Spanned;
use toml::de::{DeTable, DeValue};

mod servers;
use servers::{check_modbus, check_opcua};

use super::{
    ConfigError, ConveyorSection, MqttSection, SiteConfig, SourceCheck, SourceSpec, cut, cut_to,
    parse_hhmm, valid_name,
};

/// The file being checked, for its refusals.
struct File<'a> {
    text: &'a str,
    path: &'a Path,
    /// The document with the place of every value in it, for the line of a key.
    doc: Option<Spanned<DeTable<'a>>>,
}

impl File<'_> {
    fn err(&self, line: Option<usize>, key: &str, reason: String) -> ConfigError {
        ConfigError {
            path: self.path.to_owned(),
            line,
            key: key.to_owned(),
            reason,
        }
    }

    /// The refusal of the value of `key` (a dotted key of the file, e.g. `mqtt.publish_every_s`), on
    /// its line when the file gives it.
    fn err_at(&self, key: &str, reason: String) -> ConfigError {
        self.err(self.line_at(key), key, reason)
    }

    /// The line of a value's span.
    fn line(&self, span: &Range<usize>) -> Option<usize> {
        Some(line_of(self.text, span.start))
    }

    /// The line of a value that may be a default (an empty span: no line).
    fn line_if_written<T>(&self, value: &Spanned<T>) -> Option<usize> {
        self.line(&value.span())
            .filter(|_| !value.span().is_empty())
    }

    /// The line of the value at the dotted `key`, where a number indexes an array of tables
    /// (`conveyor.1.limits.empty_area_mm2`); none when the file does not give it (a default).
    fn line_at(&self, key: &str) -> Option<usize> {
        let doc = self.doc.as_ref()?;
        let mut parts = key.split('.');
        let mut value = doc.get_ref().get(parts.next()?)?;
        for p in parts {
            value = match p.parse::<usize>() {
                Ok(i) => value.get_ref().get(i)?,
                Err(_) => value.get_ref().get(p)?,
            };
        }
        Some(line_of(self.text, value.span().start))
    }
}

/// One `[[conveyor]]` of the file (the `index`th), for its refusals: its keys are
/// ``conveyor `NAME`: KEY``, on the line of the value, or of its name when the file does not give the
/// value.
struct Conveyor<'f, 'a> {
    file: &'f File<'a>,
    index: usize,
    name: &'f str,
    name_line: Option<usize>,
}

impl Conveyor<'_, '_> {
    fn key(&self, k: &str) -> String {
        format!("conveyor `{}`: {k}", self.name)
    }

    fn line(&self, k: &str) -> Option<usize> {
        self.file
            .line_at(&format!("conveyor.{}.{k}", self.index))
            .or(self.name_line)
    }

    fn err(&self, k: &str, reason: String) -> ConfigError {
        self.file.err(self.line(k), &self.key(k), reason)
    }
}

impl SiteConfig {
    /// Parses and checks a site file's text (`path` for messages; relative paths in it are taken
    /// from its directory). What passes but deserves a word is in [`SiteConfig::warnings`].
    pub fn parse(
        text: &str,
        path: &Path,
        check_source: &SourceCheck,
    ) -> Result<SiteConfig, ConfigError> {
        let mut file = File {
            text,
            path,
            doc: None,
        };
        file.doc = DeTable::parse(text).ok();
        let mut cfg: SiteConfig = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            let mut reason = e.message().to_owned();
            let key = match unknown_key(&reason) {
                Some(k) => {
                    // A long misspelt key is named short, in the key and in the reason.
                    let short = cut(&k);
                    reason = reason.replacen(&k, &short, 1);
                    short
                }
                // A value of the wrong type, or a table without a key it needs: the key of the
                // value or of the table.
                None => e
                    .span()
                    .zip(file.doc.as_ref())
                    .and_then(|(span, doc)| key_at(doc.get_ref(), &span))
                    .unwrap_or_else(|| "syntax".into()),
            };
            file.err(line, &key, cut_words(&reason))
        })?;
        let base = path.parent().unwrap_or(Path::new(""));
        check_site(&file, &cfg)?;
        check_mqtt(&file, &cfg.mqtt, base)?;
        if let Some(o) = &cfg.opcua {
            check_opcua(&file, o)?;
        }
        check_modbus(&file, &cfg)?;
        check_rerun(&file, &cfg)?;
        check_alarms(&file, &cfg)?;
        for s in &cfg.shift {
            if parse_hhmm(s.start.get_ref()).is_none() {
                return Err(file.err(
                    file.line(&s.start.span()),
                    "shift.start",
                    format!(
                        "`{}`: a time of day as HH:MM (two digits, a colon, two digits: 00:00 to 23:59)",
                        cut(s.start.get_ref())
                    ),
                ));
            }
        }
        if cfg.conveyor.is_empty() {
            return Err(file.err(
                None,
                "conveyor",
                "no [[conveyor]]: name at least one".into(),
            ));
        }
        let mut warnings = Vec::new();
        let mut seen: Vec<&str> = Vec::new();
        for (index, c) in cfg.conveyor.iter().enumerate() {
            let name = c.name.get_ref().as_str();
            let name_line = file.line(&c.name.span());
            if !valid_name(name) {
                return Err(file.err(
                    name_line,
                    "conveyor.name",
                    format!("`{}`: letters, digits, `-` and `_` only", cut(name)),
                ));
            }
            if let Some(other) = seen.iter().find(|s| s.eq_ignore_ascii_case(name)) {
                let reason = if *other == name {
                    format!("`{name}` names two conveyors")
                } else {
                    format!(
                        "`{name}` and `{other}` differ only in case: their topics and totals files \
                         would collide on a case-insensitive system (and confuse whoever reads \
                         them); name them apart"
                    )
                };
                return Err(file.err(name_line, "conveyor.name", reason));
            }
            let conveyor = Conveyor {
                file: &file,
                index,
                name,
                name_line,
            };
            check_conveyor(&conveyor, c, check_source, &mut warnings)?;
            seen.push(name);
        }
        for c in &mut cfg.conveyor {
            if let Some(kg) = c.density_kg_m3.take() {
                c.density_t_m3 = Some(kg / 1000.0);
            }
        }
        resolve_paths(&mut cfg, base);
        cfg.warnings = warnings;
        Ok(cfg)
    }
}

/// The most characters of a reason in someone else's words (the TOML parser's, the source check's).
const MAX_REASON_CHARS: usize = 400;

/// A reason in someone else's words, with the values it quotes: each word [`cut`], the whole to
/// [`MAX_REASON_CHARS`].
fn cut_words(reason: &str) -> String {
    let words: Vec<String> = reason.split(' ').map(cut).collect();
    cut_to(&words.join(" "), MAX_REASON_CHARS)
}

/// The key of the value or table of the file at `span`, as the checks name it (`mqtt.url`,
/// `shift.start`, ``conveyor `c1`: limits.empty_area_mm2``); none when no value is there.
fn key_at(doc: &DeTable<'_>, span: &Range<usize>) -> Option<String> {
    fn walk(
        key: &str,
        value: &Spanned<DeValue<'_>>,
        span: &Range<usize>,
        path: &mut Vec<String>,
    ) -> bool {
        path.push(key.to_owned());
        let found = value.span() == *span
            || match value.get_ref() {
                DeValue::Table(t) => t.iter().any(|(k, v)| walk(k.get_ref(), v, span, path)),
                DeValue::Array(a) => a
                    .iter()
                    .enumerate()
                    .any(|(i, v)| walk(&i.to_string(), v, span, path)),
                _ => false,
            };
        if !found {
            path.pop();
        }
        found
    }
    let mut path = Vec::new();
    doc.iter()
        .find(|(k, v)| walk(k.get_ref(), v, span, &mut path))?;
    // A conveyor's keys carry its name; the other arrays' indices go.
    if let [first, index, rest @ ..] = &path[..]
        && first == "conveyor"
        && let Some(name) = index
            .parse::<usize>()
            .ok()
            .and_then(|i| doc.get("conveyor")?.get_ref().get(i)?.get_ref().get("name"))
            .and_then(|n| n.get_ref().as_str())
            .filter(|n| valid_name(n))
    {
        return Some(if rest.is_empty() {
            format!("conveyor `{name}`")
        } else {
            format!("conveyor `{name}`: {}", rest.join("."))
        });
    }
    path.retain(|p| p.parse::<usize>().is_err());
    Some(path.join("."))
}

/// `[site]`: its name and its state directory.
fn check_site(file: &File<'_>, cfg: &SiteConfig) -> Result<(), ConfigError> {
    let name = cfg.site.name.get_ref();
    if !valid_name(name) {
        return Err(file.err(
            file.line(&cfg.site.name.span()),
            "site.name",
            format!(
                "`{}`: letters, digits, `-` and `_` only (it is part of MQTT topics)",
                cut(name)
            ),
        ));
    }
    if cfg
        .site
        .state_dir
        .as_os_str()
        .to_string_lossy()
        .trim()
        .is_empty()
    {
        return Err(file.err_at(
            "site.state_dir",
            "empty: name the directory the totals are kept in (default `state`, beside the site file)"
                .into(),
        ));
    }
    Ok(())
}

/// The longest `mqtt.topic_prefix` and `speed_topic` (characters): with the site's and the
/// conveyor's names after the prefix, far inside MQTT's limit of 65535 bytes for a topic.
const MAX_TOPIC_CHARS: usize = 200;

/// Why a broker would refuse `t` as a topic we publish under or subscribe to, or why it is not one
/// topic; none when it is fine.
fn topic_problem(t: &str) -> Option<String> {
    let why = if t.is_empty() {
        "empty".to_string()
    } else if t.starts_with('$') {
        "starts with `$`, which brokers keep for their own topics ($SYS/…)".into()
    } else if t.contains(['+', '#']) {
        "`+` and `#` are wildcards, not part of a topic".into()
    } else if t.chars().any(char::is_control) {
        "NUL or another control character".into()
    } else if t.chars().count() > MAX_TOPIC_CHARS {
        format!("{} characters", t.chars().count())
    } else if t.split('/').any(str::is_empty) {
        "an empty level (`/x`, `x/`, `x//y`)".into()
    } else {
        return None;
    };
    Some(format!(
        "`{}`: {why}; a topic here is 1 to {MAX_TOPIC_CHARS} characters of levels joined by `/`, \
         none empty, without `+`, `#`, control characters or a leading `$`",
        cut(t)
    ))
}

fn check_mqtt(file: &File<'_>, m: &MqttSection, base: &Path) -> Result<(), ConfigError> {
    if !(m.publish_every_s.is_finite() && (0.05..=3600.0).contains(&m.publish_every_s)) {
        return Err(file.err_at(
            "mqtt.publish_every_s",
            format!("{}: between 0.05 and 3600 s", num(m.publish_every_s)),
        ));
    }
    if let Some(why) = topic_problem(&m.topic_prefix) {
        return Err(file.err_at("mqtt.topic_prefix", why));
    }
    let mut tls = false;
    if let Some(url) = &m.url {
        let u = url.get_ref();
        let address = crate::mqtt::BrokerAddress::parse(u).map_err(|why| {
            file.err(
                file.line(&url.span()),
                "mqtt.url",
                format!("`{}`: {why}", cut(u)),
            )
        })?;
        tls = address.tls;
    }
    match (&m.username, &m.password) {
        (Some(_), None) => {
            return Err(file.err_at(
                "mqtt.username",
                "without mqtt.password: username and password go together".into(),
            ));
        }
        (None, Some(_)) => {
            return Err(file.err_at(
                "mqtt.password",
                "without mqtt.username: username and password go together".into(),
            ));
        }
        _ => {}
    }
    if m.queue_messages == 0 {
        return Err(file.err_at("mqtt.queue_messages", "at least 1".into()));
    }
    if let Some(ca) = &m.ca_file {
        check_ca_file(file, m, tls, &base.join(ca))?;
    }
    Ok(())
}

/// `mqtt.ca_file`: only with a TLS broker (anything else would send in plain text while the file
/// says TLS), and a PEM certificate that is there (`path`: from the file's directory).
fn check_ca_file(
    file: &File<'_>,
    m: &MqttSection,
    tls: bool,
    path: &Path,
) -> Result<(), ConfigError> {
    let key = "mqtt.ca_file";
    match &m.url {
        None => {
            return Err(file.err_at(
                key,
                "without mqtt.url the embedded broker speaks plain MQTT: ca_file is for an \
                 mqtts://HOST:PORT broker"
                    .into(),
            ));
        }
        Some(u) if !tls => {
            return Err(file.err_at(
                key,
                format!(
                    "mqtt.url `{}` is plain MQTT (nothing encrypted): ca_file is for TLS, \
                     mqtts://HOST:PORT; use that or drop ca_file",
                    cut(u.get_ref())
                ),
            ));
        }
        Some(_) => {}
    }
    let shown = cut(&path.display().to_string());
    let pem = std::fs::read(path)
        .map_err(|e| file.err_at(key, format!("`{shown}`: cannot read: {e}")))?;
    const BEGIN: &[u8] = b"-----BEGIN CERTIFICATE-----";
    if !pem.windows(BEGIN.len()).any(|w| w == BEGIN) {
        return Err(file.err_at(
            key,
            format!(
                "`{shown}`: not a PEM certificate (no -----BEGIN CERTIFICATE-----): the CA's \
                 certificate in PEM"
            ),
        ));
    }
    Ok(())
}

/// `[rerun] connect`: what the recorder connects to, as `flowtwin run --connect` takes it.
fn check_rerun(file: &File<'_>, cfg: &SiteConfig) -> Result<(), ConfigError> {
    let Some(r) = &cfg.rerun else {
        return Ok(());
    };
    if let Some(why) = rerun_url_problem(&r.connect) {
        return Err(file.err_at(
            "rerun.connect",
            format!(
                "`{}`: {why}; a viewer's or gRPC server's URL, rerun+http://HOST:PORT/proxy \
                 (rerun+https:// with TLS), or HOST:PORT",
                cut(&r.connect)
            ),
        ));
    }
    Ok(())
}

/// Why `s` names no Rerun proxy: a `rerun+http://`, `rerun+https://` (or `rerun://`) URL of the
/// `/proxy` endpoint, or `HOST:PORT` (taken as `rerun+http://HOST:PORT/proxy`, as
/// `flowtwin_viz::normalize_url` does).
fn rerun_url_problem(s: &str) -> Option<&'static str> {
    let s = s.trim();
    let (address, port_needed) = match s.split_once("://") {
        Some((scheme, rest)) => {
            if !["rerun+http", "rerun+https", "rerun"].contains(&scheme) {
                return Some("not a rerun URL");
            }
            let Some((address, path)) = rest.split_once('/') else {
                return Some("the URL names no /proxy");
            };
            if path != "proxy" {
                return Some("the URL's path must be /proxy");
            }
            (address, false)
        }
        None => (s, true),
    };
    let (host, port) = match address.rsplit_once(':') {
        // `[v6]` alone has its colons inside the brackets.
        Some((h, p)) if !p.ends_with(']') => (h, Some(p)),
        _ => (address, None),
    };
    if host.is_empty() || host.contains(['/', ' ', '@', '?', '#']) {
        Some("no host")
    } else if port.is_none() && port_needed {
        Some("no port")
    } else if port.is_some_and(|p| p.parse::<u16>().is_err()) {
        Some("the port must be a number up to 65535")
    } else {
        None
    }
}

fn check_alarms(file: &File<'_>, cfg: &SiteConfig) -> Result<(), ConfigError> {
    let a = &cfg.alarms;
    for (key, v, lo, hi) in [
        ("alarms.min_duration_s", a.min_duration_s, 0.0, 3600.0),
        ("alarms.hysteresis", a.hysteresis, 0.0, 0.5),
        ("alarms.camera_timeout_s", a.camera_timeout_s, 0.1, 3600.0),
        ("alarms.speed_timeout_s", a.speed_timeout_s, 0.1, 3600.0),
    ] {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(file.err_at(key, format!("{}: between {lo} and {hi}", num(v))));
        }
    }
    Ok(())
}

/// One `[[conveyor]]` (its name already judged): its source, its speed and its numbers; what
/// passes but deserves a word goes to `warnings`.
fn check_conveyor(
    cv: &Conveyor<'_, '_>,
    c: &ConveyorSection,
    check_source: &SourceCheck,
    warnings: &mut Vec<String>,
) -> Result<(), ConfigError> {
    let spec =
        SourceSpec::parse(c.source.get_ref()).map_err(|r| cv.err("source", r.to_string()))?;
    check_source(&spec).map_err(|r| cv.err("source", cut_words(&r)))?;
    let sim = matches!(spec, SourceSpec::Sim { .. });
    if !sim && c.calibration.is_none() {
        return Err(cv.err(
            "calibration",
            "a recorded or live source needs its calibration file".into(),
        ));
    }
    let speeds: Vec<&str> = [
        ("speed_m_s", c.speed_m_s.is_some()),
        ("speed_csv", c.speed_csv.is_some()),
        ("speed_topic", c.speed_topic.is_some()),
    ]
    .into_iter()
    .filter_map(|(k, given)| given.then_some(k))
    .collect();
    if let [first, second, ..] = speeds[..] {
        return Err(cv.err(
            second,
            format!("give one of speed_m_s, speed_csv, speed_topic (`{first}` is given too)"),
        ));
    }
    if sim
        && let Some(&k) = speeds.first()
        && k != "speed_topic"
    {
        // Taken (the site file of docs/formats.md carries one), but it changes nothing: said.
        warnings.push(
            cv.err(
                k,
                "a sim: source carries its own belt speed (the simulated belt's), which this does \
                 not change"
                    .into(),
            )
            .to_string(),
        );
    }
    if let Some(t) = &c.speed_topic {
        if let Some(why) = topic_problem(t) {
            return Err(cv.err("speed_topic", why));
        }
        if sim {
            let w = cv.err(
                "speed_topic",
                "a sim: source carries its own belt speed; the topic's replaces it, so the flow \
                 follows the topic, not the simulated belt"
                    .into(),
            );
            warnings.push(w.to_string());
        }
    }
    check_numbers(c).map_err(|(k, reason)| cv.err(k, reason))
}

/// The bulk densities a site file takes (t/m³): from a light coal to beyond the densest ore.
const DENSITY_T_M3: (f64, f64) = (0.05, 20.0);

/// A unit converted for a message: rounded to 6 decimals (1.6 × 1000 is 1600, not
/// 1600.0000000000002).
fn rounded(x: f64) -> String {
    format!("{}", (x * 1e6).round() / 1e6)
}

/// A number of the file as a message echoes it: short (`1e308`, not its 309 digits).
fn num(x: f64) -> String {
    let s = x.to_string();
    if s.len() > 24 { format!("{x:e}") } else { s }
}

/// `density_t_m3` or `density_kg_m3` (not both), each in its range; a value in the other's range is
/// named as the unit mistake it looks like.
fn check_density(c: &ConveyorSection) -> Result<(), (&'static str, String)> {
    let (lo, hi) = DENSITY_T_M3;
    let within = |x: f64, lo: f64, hi: f64| x.is_finite() && (lo..=hi).contains(&x);
    match (c.density_t_m3, c.density_kg_m3) {
        (Some(_), Some(_)) => Err((
            "density_kg_m3",
            "give density_t_m3 or density_kg_m3, not both".into(),
        )),
        (Some(t), None) if !within(t, lo, hi) => Err((
            "density_t_m3",
            if within(t, lo * 1000.0, hi * 1000.0) {
                format!(
                    "`{t}` t/m³ is not a bulk density (rock is 1.2–3): it looks like kg/m³; write \
                     density_t_m3 = {} or density_kg_m3 = {t}",
                    rounded(t / 1000.0)
                )
            } else {
                format!(
                    "`{}`: a bulk density in t/m³ from {lo} to {hi} (rock is 1.2–3)",
                    num(t)
                )
            },
        )),
        (None, Some(kg)) if !within(kg, lo * 1000.0, hi * 1000.0) => Err((
            "density_kg_m3",
            if within(kg, lo, hi) {
                format!(
                    "`{kg}` kg/m³ is not a bulk density (rock is 1200–3000): it looks like t/m³; \
                     write density_kg_m3 = {} or density_t_m3 = {kg}",
                    rounded(kg * 1000.0)
                )
            } else {
                format!(
                    "`{}`: a bulk density in kg/m³ from {} to {} (rock is 1200–3000)",
                    num(kg),
                    lo * 1000.0,
                    hi * 1000.0
                )
            },
        )),
        _ => Ok(()),
    }
}

/// A conveyor's numbers: positive where they must be, the limits in their order. A refusal is the
/// key and why.
fn check_numbers(c: &ConveyorSection) -> Result<(), (&'static str, String)> {
    check_density(c)?;
    positive(&[
        ("speed_m_s", c.speed_m_s),
        ("fps", c.fps),
        ("conveyor_m", Some(c.conveyor_m)),
    ])?;
    if c.workers == 0 || c.workers > 64 {
        return Err(("workers", format!("{}: 1 to 64", c.workers)));
    }
    let l = &c.limits;
    positive(&[
        ("limits.volume_flow_high_m3_h", l.volume_flow_high_m3_h),
        ("limits.volume_flow_low_m3_h", l.volume_flow_low_m3_h),
        ("limits.peak_height_high_mm", l.peak_height_high_mm),
        ("limits.load_offset_abs_mm", l.load_offset_abs_mm),
        ("limits.lump_height_mm", l.lump_height_mm),
        ("limits.empty_area_mm2", Some(l.empty_area_mm2)),
        ("limits.stopped_speed_m_s", Some(l.stopped_speed_m_s)),
    ])?;
    if !(l.line_coverage_low.is_finite() && (0.0..=1.0).contains(&l.line_coverage_low)) {
        return Err((
            "limits.line_coverage_low",
            format!("{}: between 0 and 1", num(l.line_coverage_low)),
        ));
    }
    if let (Some(lo), Some(hi)) = (l.volume_flow_low_m3_h, l.volume_flow_high_m3_h)
        && lo >= hi
    {
        return Err((
            "limits.volume_flow_low_m3_h",
            format!(
                "{} is not below volume_flow_high_m3_h = {}",
                num(lo),
                num(hi)
            ),
        ));
    }
    Ok(())
}

/// The first of `values` given and not a positive number.
fn positive(values: &[(&'static str, Option<f64>)]) -> Result<(), (&'static str, String)> {
    for &(k, v) in values {
        if let Some(x) = v
            && !(x.is_finite() && x > 0.0)
        {
            return Err((k, format!("{}: must be a positive number", num(x))));
        }
    }
    Ok(())
}

/// Paths in the file are taken from its directory `base`, as a user reading it would.
fn resolve_paths(cfg: &mut SiteConfig, base: &Path) {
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
}

/// The line (1-based) of byte `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The key of serde's "unknown field `x`" message.
fn unknown_key(message: &str) -> Option<String> {
    let rest = message.strip_prefix("unknown field `")?;
    Some(rest.split('`').next()?.to_owned())
}
