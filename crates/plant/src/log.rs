//! The service's log: every line a `tracing` event, written to stderr by [`install`] as a line a person
//! reads (`flowtwin serve: c1: warning: …`, the default) or as one JSON object per line for journald
//! and log shippers (`--log-format json`). A [`Log`] is the scope a line belongs to: the site, or one
//! conveyor, whose name each of its lines carries in the `conveyor` field.

use std::fmt::{self, Display};
use std::io::Write as _;
use std::sync::{Arc, Mutex};

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// How the log is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogFormat {
    #[default]
    Human,
    Json,
}

flowtwin_core::choice!(LogFormat {
    Human => "human", "one line per event: `flowtwin serve: CONVEYOR: MESSAGE`, warnings and errors marked";
    Json => "json", "one JSON object per line (timestamp, level, target, conveyor, message), for journald and log shippers";
});

/// The events written without `RUST_LOG`: flowtwin's own from `info` up, the libraries' errors.
pub const DEFAULT_FILTER: &str = "error,flowtwin=info,flowtwin_plant=info,flowtwin_pipeline=info";

/// The target of the lines a [`Log`] writes.
const TARGET: &str = "flowtwin_plant";

/// Why the log could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("RUST_LOG: {0}")]
    Filter(String),
    #[error("a log is already set up: {0}")]
    Installed(String),
}

/// Writes the process's `tracing` events to stderr in `format`, as `program: …` lines for a person;
/// which events is `RUST_LOG`'s choice (`tracing_subscriber`'s filter syntax), else
/// [`DEFAULT_FILTER`]. Once per process.
pub fn install(program: &'static str, format: LogFormat) -> Result<(), LogError> {
    let filter = match std::env::var("RUST_LOG") {
        Ok(f) if !f.trim().is_empty() => {
            EnvFilter::try_new(&f).map_err(|e| LogError::Filter(e.to_string()))?
        }
        _ => EnvFilter::new(DEFAULT_FILTER),
    };
    tracing_subscriber::registry()
        .with(filter)
        .with(Lines {
            program,
            format,
            to: To::Stderr,
        })
        .try_init()
        .map_err(|e| LogError::Installed(e.to_string()))
}

/// Where a line belongs: the site, or a conveyor. Cheap to clone into tasks and threads.
#[derive(Debug, Clone, Default)]
pub struct Log {
    conveyor: Option<Arc<str>>,
}

macro_rules! emit {
    ($level:expr, $log:expr, $message:expr) => {
        match &$log.conveyor {
            Some(c) => tracing::event!(target: TARGET, $level, conveyor = &**c, "{}", $message),
            None => tracing::event!(target: TARGET, $level, "{}", $message),
        }
    };
}

impl Log {
    /// The site's own lines.
    pub fn site() -> Log {
        Log::default()
    }

    /// A conveyor's lines.
    pub fn of(&self, conveyor: &str) -> Log {
        Log {
            conveyor: Some(Arc::from(conveyor)),
        }
    }

    pub fn info(&self, message: impl Display) {
        emit!(Level::INFO, self, message);
    }

    /// Something an operator should look at; the service goes on.
    pub fn warn(&self, message: impl Display) {
        emit!(Level::WARN, self, message);
    }

    /// Something failed that the service cannot make up for (the totals not saved).
    pub fn error(&self, message: impl Display) {
        emit!(Level::ERROR, self, message);
    }
}

/// The layer that writes each event as a line.
struct Lines {
    program: &'static str,
    format: LogFormat,
    to: To,
}

enum To {
    Stderr,
    /// The lines in memory, for tests.
    #[cfg_attr(not(test), allow(dead_code))]
    Memory(Arc<Mutex<Vec<String>>>),
}

impl<S: Subscriber> Layer<S> for Lines {
    fn on_event(&self, event: &Event<'_>, _: Context<'_, S>) {
        let mut fields = Fields::default();
        event.record(&mut fields);
        let meta = event.metadata();
        let line = match self.format {
            LogFormat::Human => fields.human(self.program, *meta.level()),
            LogFormat::Json => fields.json(*meta.level(), meta.target()),
        };
        match &self.to {
            To::Stderr => {
                // One write per line, so that lines from threads do not interleave.
                let _ = std::io::stderr()
                    .lock()
                    .write_all(format!("{line}\n").as_bytes());
            }
            To::Memory(lines) => {
                if let Ok(mut l) = lines.lock() {
                    l.push(line);
                }
            }
        }
    }
}

/// An event's fields: the message, the conveyor, and any others in the order given.
#[derive(Default)]
struct Fields {
    message: String,
    conveyor: Option<String>,
    other: Vec<(&'static str, String)>,
}

impl Visit for Fields {
    fn record_str(&mut self, field: &Field, value: &str) {
        self.put(field, value.to_owned());
    }

    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        self.put(field, format!("{value:?}"));
    }
}

impl Fields {
    fn put(&mut self, field: &Field, value: String) {
        match field.name() {
            "message" => self.message = value,
            "conveyor" => self.conveyor = Some(value),
            name => self.other.push((name, value)),
        }
    }

    fn human(&self, program: &str, level: Level) -> String {
        let mut line = format!("{program}: ");
        if let Some(c) = &self.conveyor {
            line.push_str(c);
            line.push_str(": ");
        }
        line.push_str(match level {
            Level::ERROR => "error: ",
            Level::WARN => "warning: ",
            _ => "",
        });
        line.push_str(&self.message);
        for (k, v) in &self.other {
            line.push_str(&format!(" {k}={v}"));
        }
        line
    }

    fn json(&self, level: Level, target: &str) -> String {
        let mut o = serde_json::Map::new();
        let now = chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
        o.insert("timestamp".into(), now.into());
        o.insert("level".into(), level.as_str().into());
        o.insert("target".into(), target.into());
        if let Some(c) = &self.conveyor {
            o.insert("conveyor".into(), c.as_str().into());
        }
        o.insert("message".into(), self.message.as_str().into());
        for (k, v) in &self.other {
            o.insert((*k).into(), v.as_str().into());
        }
        serde_json::Value::Object(o).to_string()
    }
}

/// The lines logged on this thread while the guard lives, as the human format writes them (program
/// `serve`): for tests of what a part tells the operator.
#[cfg(test)]
pub(crate) fn capture() -> (tracing::subscriber::DefaultGuard, Arc<Mutex<Vec<String>>>) {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let guard = tracing_subscriber::registry()
        .with(Lines {
            program: "serve",
            format: LogFormat::Human,
            to: To::Memory(lines.clone()),
        })
        .set_default();
    (guard, lines)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_conveyors_lines_carry_its_name_and_warnings_are_marked() {
        let (_guard, lines) = capture();
        let site = Log::site();
        site.info("site up");
        site.of("c1").warn(format_args!("{} frames lost", 3));
        site.of("c1").error("the totals were not saved");
        assert_eq!(
            *lines.lock().expect("lines"),
            [
                "serve: site up",
                "serve: c1: warning: 3 frames lost",
                "serve: c1: error: the totals were not saved"
            ]
        );
    }

    #[test]
    fn a_json_line_names_level_target_conveyor_and_message() {
        let fields = Fields {
            message: "MQTT: connected \"again\"".into(),
            conveyor: Some("c1".into()),
            ..Fields::default()
        };
        let line = fields.json(Level::WARN, TARGET);
        let v: serde_json::Value = serde_json::from_str(&line).expect("one JSON object");
        assert_eq!(v["level"], "WARN");
        assert_eq!(v["target"], TARGET);
        assert_eq!(v["conveyor"], "c1");
        assert_eq!(v["message"], "MQTT: connected \"again\"");
        let t = v["timestamp"].as_str().expect("a timestamp");
        assert!(chrono::DateTime::parse_from_rfc3339(t).is_ok(), "{t}");
        assert!(!line.contains('\n'));
    }
}
