//! The site file's checks: every value judged before anything starts, each refusal naming the file,
//! the line (when the value has one) and the key; then the relative paths taken from the file's
//! directory.

use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::Spanned;

use super::{
    ConfigError, ConveyorSection, MqttSection, OpcUaSection, SiteConfig, SourceCheck, SourceSpec,
    listen_addr, parse_hhmm, parse_opcua_endpoint, valid_name,
};

/// The file being checked, for its refusals.
struct File<'a> {
    text: &'a str,
    path: &'a Path,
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

    /// The line of a value's span.
    fn line(&self, span: &Range<usize>) -> Option<usize> {
        Some(line_of(self.text, span.start))
    }

    /// The line of a value that may be a default (an empty span: no line).
    fn line_if_written<T>(&self, value: &Spanned<T>) -> Option<usize> {
        self.line(&value.span())
            .filter(|_| !value.span().is_empty())
    }
}

impl SiteConfig {
    /// Parses and checks a site file's text (`path` for messages; relative paths in it are taken
    /// from its directory).
    pub fn parse(
        text: &str,
        path: &Path,
        check_source: &SourceCheck,
    ) -> Result<SiteConfig, ConfigError> {
        let file = File { text, path };
        let mut cfg: SiteConfig = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            let reason = e.message().to_owned();
            let key = unknown_key(&reason).unwrap_or_else(|| "syntax".into());
            file.err(line, &key, reason)
        })?;
        let name = cfg.site.name.get_ref();
        if !valid_name(name) {
            return Err(file.err(
                file.line(&cfg.site.name.span()),
                "site.name",
                format!("`{name}`: letters, digits, `-` and `_` only (it is part of MQTT topics)"),
            ));
        }
        check_mqtt(&file, &cfg.mqtt)?;
        if let Some(o) = &cfg.opcua {
            check_opcua(&file, o)?;
        }
        check_modbus(&file, &cfg)?;
        check_alarms(&file, &cfg)?;
        for s in &cfg.shift {
            if parse_hhmm(s.start.get_ref()).is_none() {
                return Err(file.err(
                    file.line(&s.start.span()),
                    "shift.start",
                    format!("`{}`: a time of day as HH:MM", s.start.get_ref()),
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
        let mut seen: Vec<&str> = Vec::new();
        for c in &cfg.conveyor {
            let name = c.name.get_ref().as_str();
            if !valid_name(name) {
                return Err(file.err(
                    file.line(&c.name.span()),
                    "conveyor.name",
                    format!("`{name}`: letters, digits, `-` and `_` only"),
                ));
            }
            if seen.contains(&name) {
                return Err(file.err(
                    file.line(&c.name.span()),
                    "conveyor.name",
                    format!("`{name}` names two conveyors"),
                ));
            }
            check_conveyor(&file, c, check_source)?;
            seen.push(name);
        }
        resolve_paths(&mut cfg, path.parent().unwrap_or(Path::new("")));
        Ok(cfg)
    }
}

fn check_mqtt(file: &File<'_>, m: &MqttSection) -> Result<(), ConfigError> {
    if !(m.publish_every_s.is_finite() && (0.05..=3600.0).contains(&m.publish_every_s)) {
        return Err(file.err(
            None,
            "mqtt.publish_every_s",
            format!("{}: between 0.05 and 3600 s", m.publish_every_s),
        ));
    }
    if m.topic_prefix.contains(['#', '+']) || m.topic_prefix.is_empty() {
        return Err(file.err(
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
            return Err(file.err(
                file.line(&url.span()),
                "mqtt.url",
                format!("`{u}`: mqtt://HOST:PORT or mqtts://HOST:PORT"),
            ));
        }
    }
    if m.username.is_some() != m.password.is_some() {
        return Err(file.err(
            None,
            "mqtt.username",
            "username and password go together".into(),
        ));
    }
    if m.queue_messages == 0 {
        return Err(file.err(None, "mqtt.queue_messages", "at least 1".into()));
    }
    Ok(())
}

fn check_opcua(file: &File<'_>, o: &OpcUaSection) -> Result<(), ConfigError> {
    parse_opcua_endpoint(o.endpoint.get_ref()).map_err(|r| {
        file.err(
            file.line_if_written(&o.endpoint),
            "opcua.endpoint",
            r.to_string(),
        )
    })?;
    let mut names: Vec<&str> = Vec::new();
    for u in &o.user {
        let n = u.name.get_ref().as_str();
        let at = file.line(&u.name.span());
        if n.is_empty() || n.chars().any(char::is_control) {
            return Err(file.err(at, "opcua.user.name", format!("`{n}`: a name")));
        }
        if names.contains(&n) {
            return Err(file.err(at, "opcua.user.name", format!("`{n}` is named twice")));
        }
        names.push(n);
        if u.password.chars().count() < 8 {
            return Err(file.err(
                at,
                "opcua.user.password",
                format!("`{n}`'s password: at least 8 characters"),
            ));
        }
    }
    if !(1..=10_000).contains(&o.max_sessions) {
        return Err(file.err(
            None,
            "opcua.max_sessions",
            format!("{}: 1 to 10000", o.max_sessions),
        ));
    }
    Ok(())
}

fn check_modbus(file: &File<'_>, cfg: &SiteConfig) -> Result<(), ConfigError> {
    let Some(m) = &cfg.modbus else {
        return Ok(());
    };
    listen_addr(m.listen.get_ref()).map_err(|r| {
        file.err(
            file.line_if_written(&m.listen),
            "modbus.listen",
            format!("`{}`: {r}", m.listen.get_ref()),
        )
    })?;
    if cfg.conveyor.len() > crate::modbus::MAX_CONVEYORS {
        return Err(file.err(
            None,
            "modbus",
            format!(
                "{} conveyors: the register map holds {} at most",
                cfg.conveyor.len(),
                crate::modbus::MAX_CONVEYORS
            ),
        ));
    }
    Ok(())
}

fn check_alarms(file: &File<'_>, cfg: &SiteConfig) -> Result<(), ConfigError> {
    let a = &cfg.alarms;
    for (key, v, lo, hi) in [
        ("alarms.min_duration_s", a.min_duration_s, 0.0, 3600.0),
        ("alarms.hysteresis", a.hysteresis, 0.0, 0.5),
        ("alarms.camera_timeout_s", a.camera_timeout_s, 0.1, 3600.0),
    ] {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(file.err(None, key, format!("{v}: between {lo} and {hi}")));
        }
    }
    Ok(())
}

/// One `[[conveyor]]` (its name already judged): its source, its speed and its numbers.
fn check_conveyor(
    file: &File<'_>,
    c: &ConveyorSection,
    check_source: &SourceCheck,
) -> Result<(), ConfigError> {
    let name = c.name.get_ref().as_str();
    let at = file.line(&c.name.span());
    let key = |k: &str| format!("conveyor `{name}`: {k}");
    let source_at = file.line(&c.source.span());
    let spec = SourceSpec::parse(c.source.get_ref())
        .map_err(|r| file.err(source_at, &key("source"), r.to_string()))?;
    check_source(&spec).map_err(|r| file.err(source_at, &key("source"), r))?;
    if !matches!(spec, SourceSpec::Sim { .. }) && c.calibration.is_none() {
        return Err(file.err(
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
        return Err(file.err(
            at,
            &key("speed_m_s"),
            "give one of speed_m_s, speed_csv, speed_topic".into(),
        ));
    }
    if let Some(t) = &c.speed_topic
        && (t.is_empty() || t.contains(['#', '+']))
    {
        return Err(file.err(
            at,
            &key("speed_topic"),
            format!("`{t}`: one topic, no wildcards"),
        ));
    }
    check_numbers(c).map_err(|(k, reason)| file.err(at, &key(k), reason))
}

/// A conveyor's numbers: positive where they must be, the limits in their order. A refusal is the
/// key and why.
fn check_numbers(c: &ConveyorSection) -> Result<(), (&'static str, String)> {
    positive(&[
        ("density_t_m3", c.density_t_m3),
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
            format!("{}: between 0 and 1", l.line_coverage_low),
        ));
    }
    if let (Some(lo), Some(hi)) = (l.volume_flow_low_m3_h, l.volume_flow_high_m3_h)
        && lo >= hi
    {
        return Err((
            "limits.volume_flow_low_m3_h",
            format!("{lo} is not below volume_flow_high_m3_h = {hi}"),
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
            return Err((k, format!("{x}: must be a positive number")));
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
