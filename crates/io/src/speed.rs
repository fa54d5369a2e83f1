//! Belt speed: a constant (`--speed`) or a log of `timestamp_s,belt_speed_m_s` samples (`--speed-csv`)
//! linearly interpolated to the frame times.

use std::path::{Path, PathBuf};

use flowtwin_core::table::{Column, Header, Row, Rules, Table};

#[derive(Debug, thiserror::Error)]
pub enum SpeedError {
    #[error("{path}: cannot read the speed log: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error("--speed {0}: must be a finite belt speed in m/s")]
    BadConstant(f64),
}

/// A belt speed log: samples in increasing time.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedLog {
    path: PathBuf,
    /// (timestamp s, speed m/s), strictly increasing in time, at least one.
    samples: Vec<(f64, f64)>,
}

/// Where a time fell relative to the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coverage {
    /// Between two samples (or on one).
    Inside,
    /// Before the first sample: its speed is used.
    Before,
    /// After the last sample: its speed is used.
    After,
}

impl SpeedLog {
    /// A log from samples (sorted by the caller, strictly increasing times, finite values).
    pub fn from_samples(
        path: impl Into<PathBuf>,
        samples: Vec<(f64, f64)>,
    ) -> Result<SpeedLog, SpeedError> {
        let path = path.into();
        if samples.is_empty() {
            return Err(SpeedError::Format {
                path,
                reason: "no speed samples".into(),
            });
        }
        if let Some(w) = samples
            .windows(2)
            .find(|w| w[1].0.partial_cmp(&w[0].0) != Some(std::cmp::Ordering::Greater))
        {
            return Err(SpeedError::Format {
                path,
                reason: format!("timestamps must increase: {} s after {} s", w[1].0, w[0].0),
            });
        }
        if samples.iter().any(|s| !s.0.is_finite() || !s.1.is_finite()) {
            return Err(SpeedError::Format {
                path,
                reason: "a sample is not finite".into(),
            });
        }
        Ok(SpeedLog { path, samples })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn samples(&self) -> &[(f64, f64)] {
        &self.samples
    }

    /// The speed at `t` (linear between the neighbouring samples; the end samples' speeds outside).
    pub fn at(&self, t: f64) -> (f64, Coverage) {
        let s = &self.samples;
        let (first, last) = (s[0], s[s.len() - 1]);
        if t < first.0 {
            return (first.1, Coverage::Before);
        }
        if t > last.0 {
            return (last.1, Coverage::After);
        }
        // The first sample later than t (exists: t ≤ last.0, unless t == last.0).
        let i = s.partition_point(|p| p.0 <= t);
        if i == 0 {
            return (first.1, Coverage::Inside);
        }
        if i >= s.len() {
            return (last.1, Coverage::Inside);
        }
        let (a, b) = (s[i - 1], s[i]);
        let f = (t - a.0) / (b.0 - a.0);
        (a.1 + f * (b.1 - a.1), Coverage::Inside)
    }
}

/// Reads a speed log. Rows with a missing or non-numeric field, or whose timestamp does not increase,
/// are skipped with a warning naming the file and line; no usable row at all is an error.
pub fn read_speed_csv(path: &Path) -> Result<(SpeedLog, Vec<String>), SpeedError> {
    let bytes =
        crate::frames::read_regular(path, crate::frames::MAX_INDEX_BYTES).map_err(|e| match e {
            crate::frames::FramesError::Read { source, .. } => SpeedError::Read {
                path: path.to_owned(),
                source,
            },
            other => SpeedError::Format {
                path: path.to_owned(),
                reason: other.to_string(),
            },
        })?;
    let text = String::from_utf8(bytes).map_err(|_| SpeedError::Format {
        path: path.to_owned(),
        reason: "not UTF-8 text".into(),
    })?;
    parse_speed_csv(path, &text)
}

/// Parses a speed log's text; `path` names it in warnings and errors.
pub fn parse_speed_csv(path: &Path, text: &str) -> Result<(SpeedLog, Vec<String>), SpeedError> {
    let rules = Rules {
        header: Header::Required,
        comments: true,
    };
    let table = Table::<SpeedRow>::new(text, rules).map_err(|e| SpeedError::Format {
        path: path.to_owned(),
        reason: e.to_string(),
    })?;
    let mut samples: Vec<(f64, f64)> = Vec::new();
    let mut warnings = Vec::new();
    for (line, row) in table {
        let row = row.and_then(|r| match samples.last() {
            Some(&(prev, _)) if r.timestamp_s <= prev => Err(format!(
                "timestamp {} s does not come after the previous row's {prev} s",
                r.timestamp_s
            )),
            _ => Ok((r.timestamp_s, r.belt_speed_m_s)),
        });
        match row {
            Ok(s) => samples.push(s),
            Err(reason) => {
                warnings.push(format!("{}:{line}: row skipped: {reason}", path.display()))
            }
        }
    }
    if samples.is_empty() {
        return Err(SpeedError::Format {
            path: path.to_owned(),
            reason: format!(
                "no usable speed sample{}",
                warnings
                    .first()
                    .map(|w| format!(" (first problem: {w})"))
                    .unwrap_or_default()
            ),
        });
    }
    Ok((SpeedLog::from_samples(path, samples)?, warnings))
}

/// A row of a speed log.
#[derive(serde::Deserialize)]
struct SpeedRow {
    timestamp_s: f64,
    belt_speed_m_s: f64,
}

impl Row for SpeedRow {
    const COLUMNS: &'static [Column] = &[
        Column::number("timestamp_s"),
        Column::number("belt_speed_m_s"),
    ];
}

/// Where a frame's belt speed comes from.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum SpeedModel {
    Constant(f64),
    Log(SpeedLog),
}

impl SpeedModel {
    pub fn constant(v: f64) -> Result<SpeedModel, SpeedError> {
        if !v.is_finite() {
            return Err(SpeedError::BadConstant(v));
        }
        Ok(SpeedModel::Constant(v))
    }

    /// The speed at time `t` and where `t` fell in the log.
    pub fn at(&self, t: f64) -> (f64, Coverage) {
        match self {
            SpeedModel::Constant(v) => (*v, Coverage::Inside),
            SpeedModel::Log(l) => l.at(t),
        }
    }
}

/// Tells once when frame times leave the speed log's range (the end speeds are held there).
#[derive(Debug, Clone, Default)]
pub(crate) struct CoverageWarner {
    before: bool,
    after: bool,
}

impl CoverageWarner {
    /// A warning the first time a frame falls before, and the first time one falls after, the log.
    pub fn check(&mut self, model: &SpeedModel, frame: usize, t: f64) -> (f64, Option<String>) {
        let (v, cov) = model.at(t);
        let SpeedModel::Log(log) = model else {
            return (v, None);
        };
        let s = log.samples();
        let warn = match cov {
            Coverage::Before if !self.before => {
                self.before = true;
                Some(format!(
                    "frame {frame}: time {t:.6} s is before the first sample of {} ({} s): its speed {} m/s is used",
                    log.path().display(),
                    s[0].0,
                    s[0].1
                ))
            }
            Coverage::After if !self.after => {
                self.after = true;
                let last = s[s.len() - 1];
                Some(format!(
                    "frame {frame}: time {t:.6} s is after the last sample of {} ({} s): its speed {} m/s is held",
                    log.path().display(),
                    last.0,
                    last.1
                ))
            }
            _ => None,
        };
        (v, warn)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(text: &str) -> (SpeedLog, Vec<String>) {
        parse_speed_csv(Path::new("speed.csv"), text).expect("parses")
    }

    #[test]
    fn interpolates_linearly_between_samples_and_holds_the_ends() {
        let (l, w) = log("timestamp_s,belt_speed_m_s\n0,1.0\n2,3.0\n4,3.0\n");
        assert!(w.is_empty());
        assert_eq!(l.at(0.5), (1.5, Coverage::Inside));
        assert_eq!(l.at(2.0), (3.0, Coverage::Inside));
        assert_eq!(l.at(3.0), (3.0, Coverage::Inside));
        assert_eq!(l.at(4.0), (3.0, Coverage::Inside));
        assert_eq!(l.at(-1.0), (1.0, Coverage::Before));
        assert_eq!(l.at(9.0), (3.0, Coverage::After));
    }

    #[test]
    fn bad_rows_are_skipped_with_the_line_and_reason() {
        let (l, w) = log(
            "belt_speed_m_s,timestamp_s,note\n1.0,0.0,a\n,0.5\nfast,1.0\n2.0,1.0\n2.5,0.9\n3.0,2.0\n",
        );
        assert_eq!(l.samples(), &[(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)]);
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w[0].contains("speed.csv:3") && w[0].contains("belt_speed_m_s"));
        assert!(w[1].contains("speed.csv:4") && w[1].contains("`fast`"));
        assert!(w[2].contains("speed.csv:6") && w[2].contains("0.9"));
    }

    #[test]
    fn no_usable_row_or_header_is_an_error() {
        for (text, reason) in [
            (
                "",
                "empty file, expected the header timestamp_s,belt_speed_m_s",
            ),
            (
                "# log\nt,v\n0,1\n",
                "header must name the columns timestamp_s,belt_speed_m_s, found `t,v`",
            ),
            (
                "timestamp_s,belt_speed_m_s\nx,1\n",
                "no usable speed sample (first problem: s.csv:2: row skipped: `timestamp_s` = `x` is not a finite number)",
            ),
        ] {
            let e = parse_speed_csv(Path::new("s.csv"), text);
            assert!(
                matches!(&e, Err(SpeedError::Format { reason: r, .. }) if r == reason),
                "{e:?}"
            );
        }
    }

    #[test]
    fn coverage_is_told_once_per_side() {
        let (l, _) = log("timestamp_s,belt_speed_m_s\n1,1.0\n2,2.0\n");
        let m = SpeedModel::Log(l);
        let mut c = CoverageWarner::default();
        assert!(c.check(&m, 0, 0.0).1.is_some());
        assert!(c.check(&m, 1, 0.5).1.is_none());
        assert_eq!(c.check(&m, 2, 1.5), (1.5, None));
        let (v, w) = c.check(&m, 3, 2.5);
        assert_eq!(v, 2.0);
        assert!(w.expect("warned").contains("frame 3"));
        assert!(c.check(&m, 4, 3.0).1.is_none());
    }

    proptest::proptest! {
        /// Interpolated speeds lie between the neighbouring samples' speeds.
        #[test]
        fn interpolation_stays_between_neighbours(
            speeds in proptest::collection::vec(-5.0f64..5.0, 2..20),
            q in 0.0f64..1.0,
        ) {
            let samples: Vec<(f64, f64)> =
                speeds.iter().enumerate().map(|(i, v)| (i as f64 * 0.5, *v)).collect();
            let l = SpeedLog::from_samples("p.csv", samples.clone()).unwrap();
            let t = q * samples[samples.len() - 1].0;
            let i = ((t / 0.5).floor() as usize).min(samples.len() - 2);
            let (lo, hi) = (samples[i].1.min(samples[i + 1].1), samples[i].1.max(samples[i + 1].1));
            let (v, cov) = l.at(t);
            proptest::prop_assert_eq!(cov, Coverage::Inside);
            proptest::prop_assert!(v >= lo - 1e-12 && v <= hi + 1e-12, "{} not in [{}, {}]", v, lo, hi);
        }
    }
}
