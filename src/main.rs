//! The `flowtwin` command line: a thin layer over the library; each subcommand lives in `cli/`.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    flowtwin_pipeline::runtime::limit_malloc_arenas();
    let args = match cli::Cli::try_parse() {
        Ok(a) => a,
        Err(e) => match value_error(&e) {
            // A bad value is one line naming the flag, the value and why.
            Some(line) => {
                eprintln!("flowtwin: error: {line}");
                return std::process::ExitCode::from(2);
            }
            None => e.exit(),
        },
    };
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("flowtwin: error: {}", describe(&err));
            std::process::ExitCode::FAILURE
        }
    }
}

/// `--zd -3: must be a positive number of mm` for a value clap refused (a value parser's reason, or
/// the values it accepts); `None` for the other parse errors, which clap prints itself.
fn value_error(e: &clap::Error) -> Option<String> {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    let text = |kind| match e.get(kind) {
        Some(ContextValue::String(s)) => Some(s.clone()),
        _ => None,
    };
    // "--zd <ZD>" → "--zd".
    let arg = text(ContextKind::InvalidArg)?;
    let flag = arg.split_whitespace().next().unwrap_or(&arg).to_owned();
    let value = text(ContextKind::InvalidValue)?;
    let reason = match e.kind() {
        ErrorKind::ValueValidation => std::error::Error::source(e)
            .map_or_else(|| "invalid value".to_owned(), |s| s.to_string()),
        ErrorKind::InvalidValue => match e.get(ContextKind::ValidValue) {
            Some(ContextValue::Strings(v)) => format!("not one of {}", v.join(", ")),
            _ => "invalid value".to_owned(),
        },
        _ => return None,
    };
    Some(format!("{flag} {value}: {reason}"))
}

/// The error and its causes on one line, leaving out a cause whose text the message already holds
/// (the library's errors name their source in their own message).
fn describe(err: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
    }
    line
}
