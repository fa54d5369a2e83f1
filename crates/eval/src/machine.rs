//! The machine a report ran on: CPU, cores, memory, compiler, build profile, date, and the load average
//! before and after (the machine may be shared: the load says how much else was running).

use serde::Serialize;

/// What `flowtwin eval` states about where it ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Machine {
    pub cpu: String,
    /// Logical cores the process may use.
    pub cores: usize,
    pub ram_gib: Option<f64>,
    pub os: String,
    /// The compiler that built this binary.
    pub rustc: String,
    /// `release` or `debug`, and the optimisation level.
    pub profile: String,
    /// UTC, `YYYY-MM-DD HH:MM`.
    pub date_utc: String,
    /// 1-minute load average when the run started (`/proc/loadavg`).
    pub load_before: Option<f64>,
    /// And when it ended.
    pub load_after: Option<f64>,
}

impl Machine {
    /// Reads what the system tells (Linux `/proc`; elsewhere the fields it cannot read say so).
    pub fn detect() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| format!("unknown {} CPU", std::env::consts::ARCH));
        let ram_gib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
            let line = t.lines().find(|l| l.starts_with("MemTotal:"))?;
            let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kib / (1024.0 * 1024.0))
        });
        let os = std::fs::read_to_string("/etc/os-release")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find_map(|l| l.strip_prefix("PRETTY_NAME="))
                    .map(|v| v.trim_matches('"').to_string())
            })
            .unwrap_or_else(|| std::env::consts::OS.to_string());
        Machine {
            cpu,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            ram_gib,
            os,
            rustc: env!("FLOWTWIN_RUSTC_VERSION").to_string(),
            profile: format!(
                "{} (opt-level {})",
                env!("FLOWTWIN_BUILD_PROFILE"),
                env!("FLOWTWIN_OPT_LEVEL")
            ),
            date_utc: utc_now(),
            load_before: load_average(),
            load_after: None,
        }
    }

    /// One line for the report.
    pub fn describe(&self) -> String {
        let ram = self
            .ram_gib
            .map_or_else(|| "RAM unknown".into(), |g| format!("{g:.0} GiB RAM"));
        let load = match (self.load_before, self.load_after) {
            (Some(a), Some(b)) => format!("; load average {a:.2} before, {b:.2} after"),
            (Some(a), None) => format!("; load average {a:.2} before"),
            _ => String::new(),
        };
        format!(
            "{}, {} logical cores, {ram}, {}; {}, {} build; {} UTC{load}",
            self.cpu, self.cores, self.os, self.rustc, self.profile, self.date_utc
        )
    }
}

/// The 1-minute load average, where `/proc/loadavg` exists.
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// The current time, UTC, `YYYY-MM-DD HH:MM`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc_from_unix(secs)
}

/// `YYYY-MM-DD HH:MM` of a Unix time (the proleptic Gregorian calendar; H. Hinnant's days-to-civil).
pub fn utc_from_unix(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}",
        rem / 3600,
        (rem % 3600) / 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unix_times_to_dates() {
        assert_eq!(utc_from_unix(0), "1970-01-01 00:00");
        // 2000-02-29 12:34 UTC (a leap day of a year divisible by 400).
        assert_eq!(utc_from_unix(951_827_640), "2000-02-29 12:34");
        // 2026-12-13 05:00 UTC.
        assert_eq!(utc_from_unix(1_797_138_000), "2026-12-13 05:00");
    }

    #[test]
    fn the_machine_line_names_what_it_found() {
        let m = Machine::detect();
        assert!(m.cores >= 1);
        assert!(m.rustc.starts_with("rustc "), "{}", m.rustc);
        let line = m.describe();
        assert!(line.contains(&m.cpu) && line.contains(" UTC"), "{line}");
    }
}
