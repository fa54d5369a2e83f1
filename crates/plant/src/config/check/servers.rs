//! The servers' sections of the site file: `[opcua]` and `[modbus]`.

use super::super::{OpcUaSection, listen_addr, parse_opcua_endpoint};
use super::{ConfigError, File, SiteConfig, cut, num};

pub(super) fn check_opcua(file: &File<'_>, o: &OpcUaSection) -> Result<(), ConfigError> {
    parse_opcua_endpoint(o.endpoint.get_ref()).map_err(|r| {
        file.err(
            file.line_if_written(&o.endpoint),
            "opcua.endpoint",
            r.to_string(),
        )
    })?;
    let mut names: Vec<&str> = Vec::new();
    for (j, u) in o.user.iter().enumerate() {
        let n = u.name.get_ref().as_str();
        let at = file.line(&u.name.span());
        if n.is_empty() || n.chars().any(char::is_control) {
            return Err(file.err(at, "opcua.user.name", format!("`{}`: a name", cut(n))));
        }
        if names.contains(&n) {
            return Err(file.err(
                at,
                "opcua.user.name",
                format!("`{}` is named twice", cut(n)),
            ));
        }
        names.push(n);
        if u.password.chars().count() < 8 {
            return Err(file.err(
                file.line_at(&format!("opcua.user.{j}.password")).or(at),
                "opcua.user.password",
                format!("`{}`'s password: at least 8 characters", cut(n)),
            ));
        }
    }
    if !(1..=10_000).contains(&o.max_sessions) {
        return Err(file.err_at(
            "opcua.max_sessions",
            format!("{}: 1 to 10000", o.max_sessions),
        ));
    }
    if !o.anonymous && o.user.is_empty() {
        return Err(file.err_at(
            "opcua.anonymous",
            "false with no [[opcua.user]]: no one could open a session".into(),
        ));
    }
    Ok(())
}

pub(super) fn check_modbus(file: &File<'_>, cfg: &SiteConfig) -> Result<(), ConfigError> {
    let Some(m) = &cfg.modbus else {
        return Ok(());
    };
    listen_addr(m.listen.get_ref()).map_err(|r| {
        file.err(
            file.line_if_written(&m.listen),
            "modbus.listen",
            format!("`{}`: {r}", cut(m.listen.get_ref())),
        )
    })?;
    if crate::modbus::WordOrder::parse(m.word_order.get_ref()).is_none() {
        return Err(file.err(
            file.line_if_written(&m.word_order),
            "modbus.word_order",
            format!(
                "`{}`: one of {}",
                cut(m.word_order.get_ref()),
                crate::modbus::WordOrder::NAMES.join(", ")
            ),
        ));
    }
    if !(1..=10_000).contains(&m.max_connections) {
        return Err(file.err_at(
            "modbus.max_connections",
            format!("{}: between 1 and 10000", m.max_connections),
        ));
    }
    if !(m.idle_timeout_s.is_finite() && (0.5..=86_400.0).contains(&m.idle_timeout_s)) {
        return Err(file.err_at(
            "modbus.idle_timeout_s",
            format!("{}: between 0.5 and 86400 s", num(m.idle_timeout_s)),
        ));
    }
    if cfg.conveyor.len() > crate::modbus::MAX_CONVEYORS {
        return Err(file.err_at(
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
